"""The chain between the platform and the filters, as a rig has it: instrument responses, converters, calibration.

A hardware rig does not hand the controller inertial-equivalent metres.  Each instrument has its own
response in its band, an ADC with an anti-aliasing (AA) filter reads it, the controller undoes the
response with a calibration filter that is never exact, and its commands leave through a DAC, an
anti-imaging (AI) filter and a hold.  This module holds that chain's configuration (the ``chain:`` section
of a configuration file) and its transfer functions, continuous and in zeros, poles and gain (rad/s):

* :func:`channel_response` -- what an instrument outputs (V) per SI unit of what it senses (the
  inertial-equivalent motion plus its self-noise, as the models refer the noise):

  - T360 (x): a velocity seismometer, V = S s V_n(s) x, with V_n(s) = s^2 / (s^2 + 2 zeta w0 s + w0^2)
    times its high-frequency poles and zeros normalised to 1 at DC (Nanometrics' response form);
  - OmniSens x: the reference mass read against its cage, dx/x = s^2 / (s^2 + w_p s / Q + w_p^2),
    w_p^2 = g / p_l (the paper's Appendix A, 1 - x_m/x_t, damped to ``mode_q`` as the noise model is);
  - OmniSens theta: the vertical pair's difference, -2 p_r per rad of platform tilt (Appendix A,
    dy/phi_t; the paper's mass takes no torque from the cage's tilt);
  - BRS (theta): the beam read against the platform, -s^2 / (s^2 + w_b s / Q + w_b^2) times 2 arm,
    its flexure's Q (a torsion pendulum's relative-angle response);
  - HoQI (x, theta): the interferometric readout, times 1 / (1 + s / w_h), the readout's bandwidth;
    theta is the pair's difference over the lever arm.

  Every interferometric readout is ``readout_v_per_m`` volts per metre; the bandwidth w_h applies to each.
* :func:`calibration` -- the inverse of a response, made proper and stable: its zeros at s = 0 become
  poles at ``calibration.low_hz`` (the T360's at its own ``calibration_low_hz``: :func:`channel_calibration`),
  and poles at ``calibration.high_hz`` make it proper.  Times the
  response it is 1 within 0.1 dB over the design band (tested).
* :func:`butterworth` -- the AA and AI filters.

``response: ideal`` (the default) is the graph without any of this: every sensor emits the inertial-
equivalent signal the optimiser assumed and the commands reach the platform exactly.  The instruments'
``actual`` response can differ from the one the calibration assumes (``calibration.gain_error``,
``calibration.corner_error``): every corner frequency of the instrument is off by the one factor, its gain
by the other.

Examples
--------
>>> import numpy as np
>>> chain = ChainParams(response="instrument")
>>> r = t360_response(chain.t360)
>>> f"{abs(r.at([0.1])[0]) / (2 * np.pi * 0.1):.0f}"     # V per m/s at 0.1 Hz, in the flat band
'2000'
>>> c = calibration(r, chain.calibration, low_hz=chain.t360.calibration_low_hz)
>>> bool(abs(20 * np.log10(abs(c.at([0.1])[0] * r.at([0.1])[0]))) < 0.1)     # undone within 0.1 dB
True
"""
from __future__ import annotations

import dataclasses
import typing
from typing import Literal

import numpy as np

from offline_opt.config import ConfigError, Sources, require_positive

#: The controller's four inputs and the instrument each is read from, by sensors.kind.
INSTRUMENTS = {"omnisens": {"x_disp": ("hoqi", "x"), "theta_disp": ("hoqi", "theta"),
                            "x_inertial": ("omnisens", "x"), "theta_inertial": ("omnisens", "theta")},
               "brs_t360": {"x_disp": ("hoqi", "x"), "theta_disp": ("hoqi", "theta"),
                            "x_inertial": ("t360", "x"), "theta_inertial": ("brs", "theta")}}


@dataclasses.dataclass(frozen=True)
class Response:
    """A continuous SISO response in zeros, poles (rad/s) and gain, from ``unit_in`` to ``unit_out``."""

    zeros: tuple
    poles: tuple
    gain: float
    unit_in: str = ""
    unit_out: str = ""

    def at(self, f_hz) -> np.ndarray:
        """The response at s = j 2 pi f."""
        s = 2j * np.pi * np.atleast_1d(np.asarray(f_hz, float))
        num = np.prod(s[:, None] - np.asarray(self.zeros, complex)[None, :], axis=1)
        den = np.prod(s[:, None] - np.asarray(self.poles, complex)[None, :], axis=1)
        return self.gain * num / den

    def times(self, other: "Response") -> "Response":
        return Response(self.zeros + other.zeros, self.poles + other.poles, self.gain * other.gain,
                        other.unit_in, self.unit_out)

    def sos(self, fs: float) -> np.ndarray:
        """Second-order sections at fs by the bilinear transform, no prewarping (as the filters are exported)."""
        import scipy.signal

        zd, pd, kd = scipy.signal.bilinear_zpk(np.asarray(self.zeros, complex), np.asarray(self.poles, complex),
                                               self.gain, fs)
        return scipy.signal.zpk2sos(zd, pd, kd)


def _pairs(pairs) -> tuple:
    """[re, im] entries to roots: im > 0 is a conjugate pair, im = 0 a real root."""
    out = []
    for re, im in pairs:
        out += [complex(re, im), complex(re, -im)] if im else [complex(re, 0.0)]
    return tuple(out)


@dataclasses.dataclass(frozen=True, kw_only=True)
class T360Response:
    """The T360's velocity response (V per m/s): its long-period corner and its high-frequency roots."""

    sensitivity_v_s_m: float = 2000.0
    corner_period_s: float = 360.0
    corner_damping: float = 0.707
    #: the high-frequency zeros and poles (rad/s) as [re, im] (im > 0: a conjugate pair), normalised to 1 at DC
    hf_zeros_rad_s: tuple[tuple[float, float], ...] = ((-91.66, 0.0), (-160.1, 0.0), (-3207.0, 0.0))
    hf_poles_rad_s: tuple[tuple[float, float], ...] = ((-126.7, 0.0), (-192.0, 259.1), (-557.7, 1143.0))
    #: where the T360's calibration stops inverting (its three zeros at s = 0 become poles here), in place of
    #: calibration.low_hz: a velocity sensor's inverse integrates whatever noise it is given three times
    calibration_low_hz: float = 7.0e-4
    sources: Sources = Sources()
    DEFAULT_SOURCES: typing.ClassVar[dict] = {
        "sensitivity_v_s_m": "checked: 2000 V s/m, the Trillium 360's sensitivity in a public Antelope response "
                             "file (geosphere.at, 'Nanometrics Trillium 360 Sec Response', 20.00e-7 V per nm/s)",
        "corner_period_s": "checked: the 360 s long-period corner the Trillium 360 is named for",
        "corner_damping": "assumed: a Butterworth pair at the corner (0.707), as the 360 s STS-1's "
                          "-0.01234 +- 0.01234j rad/s in the IRIS NRL (via the TDD R package's GetPZ)",
        "hf_zeros_rad_s": "assumed: no public T360 high-frequency set was found; the Trillium 240's (generation 2: "
                          "zeros -91.66, -160.1, -3207 rad/s; TDD R package GetPZ, from PASSCAL), the T360 "
                          "stand-in the noise model also uses",
        "hf_poles_rad_s": "assumed: the Trillium 240's (generation 2) poles -126.7, -192 +- 259.1j, "
                          "-557.7 +- 1143j rad/s (TDD R package GetPZ, from PASSCAL), as for the zeros",
        "calibration_low_hz": "assumed: 0.7 mHz, 0.06 dB at 10 mHz: a velocity sensor's inverse need not reach "
                              "below the design band, and stopped there its DC gain is 2 m/V, not the 6e5 m/V of "
                              "the other instruments' 0.01 mHz (the three integrators of the ADC's rounding stay "
                              "bounded); the BRS-T360 design holds behind a T360 calibration that stops anywhere "
                              "below 1 mHz"}

    def validate(self, where: str, prefix: str) -> None:
        require_positive(where, prefix, self, "sensitivity_v_s_m", "corner_period_s", "corner_damping",
                         "calibration_low_hz")
        for key in ("hf_zeros_rad_s", "hf_poles_rad_s"):
            for i, (re, im) in enumerate(getattr(self, key)):
                if not (re < 0 and im >= 0):
                    raise ConfigError(f"{where}: {prefix}.{key}[{i}]: a root must be [re < 0, im >= 0] "
                                      f"(stable; a pair listed once), got [{re}, {im}]")
        if len(_pairs(self.hf_zeros_rad_s)) > len(_pairs(self.hf_poles_rad_s)):
            raise ConfigError(f"{where}: {prefix}.hf_zeros_rad_s: more high-frequency zeros than poles")


def _check_converter(where: str, prefix: str, bits: int, order_key: str, order: int) -> None:
    """A converter's bits (8 to 32) and its filter's order (0, none, to 8)."""
    if not 8 <= bits <= 32:
        raise ConfigError(f"{where}: {prefix}.bits: must be 8 to 32, got {bits}")
    if not 0 <= order <= 8:
        raise ConfigError(f"{where}: {prefix}.{order_key}: must be 0 (none) to 8, got {order}")


@dataclasses.dataclass(frozen=True, kw_only=True)
class AdcParams:
    """The ADC on every sensor channel: AA filter, range, quantisation (``enabled: false``: none)."""

    enabled: bool = True
    bits: int = 24
    range_v: float = 20.0  #: +- range_v: beyond it the reading is clipped (and counted)
    aa_hz: float = 300.0  #: the AA filter's corner (a Butterworth)
    aa_order: int = 2
    sources: Sources = Sources()
    DEFAULT_SOURCES: typing.ClassVar[dict] = {
        "bits": "assumed: a 24-bit digitiser, the class that reads broadband seismometers (a 16-bit front-end "
                "ADC puts its quantisation above the T360's noise near 1 Hz; the budget shows it)",
        "range_v": "assumed: +-20 V, a seismometer's differential output range",
        "aa_hz": "assumed: the AA filter emulated at the node's rate, a corner at 0.3 fs (1024 Hz): a real ADC "
                 "samples faster behind an analogue AA and a decimation filter, whose phase near the loops' "
                 "crossovers this stands for",
        "aa_order": "assumed: second order"}

    def validate(self, where: str, prefix: str) -> None:
        require_positive(where, prefix, self, "range_v", "aa_hz")
        _check_converter(where, prefix, self.bits, "aa_order", self.aa_order)


@dataclasses.dataclass(frozen=True, kw_only=True)
class DacParams:
    """The DAC on the commands: range, quantisation, the actuators' drive, AI filter (then the hold)."""

    enabled: bool = True
    bits: int = 20
    range_v: float = 10.0
    force_n_per_v: float = 1.0  #: the x actuators' force per volt of drive
    torque_nm_per_v: float = 0.1  #: the tilt actuators' torque per volt
    ai_hz: float = 300.0
    ai_order: int = 2
    sources: Sources = Sources()
    DEFAULT_SOURCES: typing.ClassVar[dict] = {
        "bits": "assumed: a 20-bit DAC (LIGO's front ends use 18- and 20-bit DACs, from memory)",
        "range_v": "assumed: +-10 V of drive",
        "force_n_per_v": "assumed: 1 N/V, a range of 10 N: 300x the force the nominal designs command on the model "
                         "ground (0.02-0.03 N RMS, at most 0.11 N); at 100 N/V (the controller's 1000 N limit) a "
                         "20-bit step is 2 mN, the size of the commands, and the loops lose 10-15 dB at 1-20 Hz",
        "torque_nm_per_v": "assumed: 0.1 N m/V, a range of 1 N m: 400x the torque commanded (2e-3 N m RMS)",
        "ai_hz": "assumed: the AI filter at 0.3 fs (1024 Hz), as the AA filter",
        "ai_order": "assumed: second order"}

    def validate(self, where: str, prefix: str) -> None:
        require_positive(where, prefix, self, "range_v", "force_n_per_v", "torque_nm_per_v", "ai_hz")
        _check_converter(where, prefix, self.bits, "ai_order", self.ai_order)


@dataclasses.dataclass(frozen=True, kw_only=True)
class CalibrationParams:
    """How the controller's calibration filters invert the responses, and how far the instruments are off."""

    low_hz: float = 1.0e-5  #: the poles that stand for the response's zeros at s = 0
    high_hz: float = 2000.0  #: the poles that make the inverse proper
    #: the instruments' actual gain and corner frequencies against the calibration's (fractions; 0: exact)
    gain_error: float = 0.0
    corner_error: float = 0.0
    #: the spread a design must hold across (fractions): every corner of +-gain, +-corner is checked
    spread_gain: float = 0.05
    spread_corner: float = 0.10
    sources: Sources = Sources()
    DEFAULT_SOURCES: typing.ClassVar[dict] = {
        "low_hz": "assumed: 0.01 mHz, below the blends' own corners: the optimised OmniSens design's H_x turns to "
                  "the inertial sensor from 0.1 mHz up, and behind a calibration that stops inverting there "
                  "(low_hz 0.1-5 mHz) its closed loop has 2 unstable poles; 0.03 mHz and below it is stable "
                  "(the BRS-T360 design from 1 mHz down)",
        "high_hz": "assumed: 2 kHz, far enough above the 100 Hz band top to cost 0.01 dB there",
        "gain_error": "assumed: none (the instrument as calibrated)",
        "corner_error": "assumed: none (the instrument as calibrated)",
        "spread_gain": "assumed: +-5 % in gain, the spread the issue names",
        "spread_corner": "assumed: +-10 % in every corner frequency, the spread the issue names"}

    def validate(self, where: str, prefix: str) -> None:
        require_positive(where, prefix, self, "low_hz", "high_hz")
        if not self.low_hz < self.high_hz:
            raise ConfigError(f"{where}: {prefix}.low_hz: must be below high_hz")
        for name in ("gain_error", "corner_error", "spread_gain", "spread_corner"):
            if not -0.5 < getattr(self, name) < 0.5:
                raise ConfigError(f"{where}: {prefix}.{name}: a fraction within (-0.5, 0.5), got {getattr(self, name)}")


@dataclasses.dataclass(frozen=True, kw_only=True)
class ChainParams:
    """The ``chain:`` section: ``response: ideal`` (the default: no chain) or ``instrument``."""

    response: Literal["ideal", "instrument"] = "ideal"
    readout_v_per_m: float = 1.0e6  #: every interferometric readout (HoQI, OmniSens, BRS), V per m
    readout_bandwidth_hz: float = 1000.0
    t360: T360Response = T360Response()
    adc: AdcParams = AdcParams()
    dac: DacParams = DacParams()
    calibration: CalibrationParams = CalibrationParams()
    sources: Sources = Sources()
    DEFAULT_SOURCES: typing.ClassVar[dict] = {
        "readout_v_per_m": "assumed: 1 mV/nm, so that +-20 V spans +-20 um, ten times the largest relative motion "
                           "the model's ground gives; at 0.1 mV/nm the 24-bit ADC's rounding matched OmniSens' own "
                           "x noise at 0.1-0.5 Hz and raised the platform's x there by 22 % (the graph model)",
        "readout_bandwidth_hz": "assumed: 1 kHz, a single pole (no public HoQI readout bandwidth was found)",
        "t360": "assumed: the defaults of T360Response, each sourced there",
        "adc": "assumed: the defaults of AdcParams, each sourced there",
        "dac": "assumed: the defaults of DacParams, each sourced there",
        "calibration": "assumed: the defaults of CalibrationParams, each sourced there"}

    def validate(self, where: str, prefix: str) -> None:
        require_positive(where, prefix, self, "readout_v_per_m", "readout_bandwidth_hz")

    @property
    def active(self) -> bool:
        return self.response == "instrument"


def butterworth(order: int, f_hz: float) -> Response:
    """A Butterworth low-pass of unit DC gain (the AA and AI filters); order 0 is 1."""
    if order == 0:
        return Response((), (), 1.0)
    poles = tuple(complex(p) for p in butterworth_poles(order, 2 * np.pi * f_hz))
    return Response((), poles, float(np.real(np.prod(-np.asarray(poles)))))


def butterworth_poles(order: int, w_c: float) -> np.ndarray:
    """The left-half-plane poles of an ``order``-th order Butterworth low-pass with corner ``w_c`` (rad/s):
    w_c exp(j pi (2k + n - 1) / (2n)), k = 1..n (Butterworth 1930; any filter-design text).

    >>> p = butterworth_poles(2, 1.0)
    >>> np.allclose(sorted(p.imag), [-np.sqrt(0.5), np.sqrt(0.5)]), np.allclose(p.real, -np.sqrt(0.5))
    (True, True)
    """
    k = np.arange(1, order + 1)
    p = w_c * np.exp(1j * np.pi * (2 * k + order - 1) / (2 * order))
    return np.where(np.abs(p.imag) < 1e-12 * w_c, p.real + 0j, p)


def _readout(chain: ChainParams, volts_per_unit: float, corner: float) -> Response:
    wh = 2 * np.pi * chain.readout_bandwidth_hz * corner
    return Response((), (complex(-wh),), volts_per_unit * wh)


def _relative(w0: float, q: float, sign: float) -> Response:
    """sign s^2 / (s^2 + w0 s / q + w0^2): a suspended body read against the platform it hangs from."""
    re, im = -w0 / (2 * q), w0 * np.sqrt(1 - 1 / (4 * q * q))
    return Response((0j, 0j), (complex(re, im), complex(re, -im)), sign)


def t360_response(p: T360Response, gain: float = 1.0, corner: float = 1.0) -> Response:
    """V per m of (inertial-equivalent) displacement: S s (velocity) times the velocity response."""
    w0 = 2 * np.pi / p.corner_period_s * corner
    re, im = -p.corner_damping * w0, w0 * np.sqrt(max(1 - p.corner_damping**2, 0.0))
    zeros, poles = _pairs(p.hf_zeros_rad_s), _pairs(p.hf_poles_rad_s)
    zeros = tuple(z * corner for z in zeros)
    poles = tuple(q * corner for q in poles)
    hf_gain = float(np.real(np.prod(-np.asarray(poles)) / np.prod(-np.asarray(zeros)))) if zeros else \
        float(np.real(np.prod(-np.asarray(poles))))
    return Response((0j, 0j, 0j) + zeros, (complex(re, im), complex(re, -im)) + poles,
                    p.sensitivity_v_s_m * hf_gain * gain, "m", "V")


def channel_response(cfg, channel: str, actual: bool = True) -> Response:
    """What the instrument behind controller input ``channel`` outputs (V) per SI unit of what it senses.

    ``actual``: the instrument as it is (the calibration's gain_error and corner_error applied); False: as
    its calibration assumes it.
    """
    chain = cfg.chain
    cal = chain.calibration
    gain, corner = (1.0 + cal.gain_error, 1.0 + cal.corner_error) if actual else (1.0, 1.0)
    return response_of(cfg, channel, gain, corner)


def response_of(cfg, channel: str, gain: float, corner: float) -> Response:
    """The response of ``channel``'s instrument with its gain and every corner frequency scaled."""
    chain, sensors = cfg.chain, cfg.sensors
    instrument, _ = INSTRUMENTS[sensors.kind][channel]
    k = chain.readout_v_per_m * gain
    if channel == "x_disp":
        r = _readout(chain, k, corner)
        return dataclasses.replace(r, unit_in="m", unit_out="V")
    if channel == "theta_disp":  # the pair's difference over the lever arm: volts per rad
        return dataclasses.replace(_readout(chain, k * sensors.displacement_lever_arm_m, corner), unit_in="rad",
                                   unit_out="V")
    if instrument == "t360":
        return t360_response(chain.t360, gain, corner)
    if instrument == "omnisens":
        rm = sensors.reference_mass
        if channel == "x_inertial":
            w_p = np.sqrt(rm.g / rm.p_l) * corner
            return dataclasses.replace(_readout(chain, k, corner).times(_relative(w_p, rm.mode_q, 1.0)),
                                       unit_in="m", unit_out="V")
        from .reference_mass import ReferenceMass

        arm = 2 * ReferenceMass(rm).p_r
        return dataclasses.replace(_readout(chain, -k * arm, corner), unit_in="rad", unit_out="V")
    brs = sensors.brs  # the BRS: the beam against the platform, read at +-arm
    w_b = 2 * np.pi / brs.period_s * corner
    return dataclasses.replace(_readout(chain, k * 2 * brs.arm_m, corner).times(_relative(w_b, brs.q_flexure, -1.0)),
                               unit_in="rad", unit_out="V")


def channel_calibration(cfg, channel: str) -> Response:
    """The calibration filter of controller input ``channel``: the inverse of its instrument's nominal response
    (:func:`calibration`), stopped at the T360's own ``calibration_low_hz`` for the T360, else at
    calibration.low_hz."""
    chain = cfg.chain
    instrument, _ = INSTRUMENTS[cfg.sensors.kind][channel]
    low = chain.t360.calibration_low_hz if instrument == "t360" else None
    return calibration(channel_response(cfg, channel, actual=False), chain.calibration, low_hz=low)


def calibration(response: Response, cal: CalibrationParams, low_hz: float | None = None) -> Response:
    """The inverse of ``response``, made proper and stable (SI per V): zeros at s = 0 become poles at
    ``low_hz`` (default ``cal.low_hz``), and poles at ``cal.high_hz`` make it proper.  Every other root must be
    in the left half-plane."""
    zeros = [z for z in response.zeros if z != 0]
    at_origin = len(response.zeros) - len(zeros)
    if any(np.real(z) >= 0 for z in zeros) or any(np.real(p) >= 0 for p in response.poles):
        raise ValueError("a response with a root in the right half-plane has no stable inverse")
    w_lo, w_hi = 2 * np.pi * (cal.low_hz if low_hz is None else low_hz), 2 * np.pi * cal.high_hz
    poles = zeros + [complex(-w_lo)] * at_origin
    new_zeros = list(response.poles)
    extra = len(new_zeros) - len(poles)
    poles += [complex(-w_hi)] * max(extra, 0)
    # the gain: 1 / response's gain, times w_hi per added high pole (unit gain below it), times w_lo per
    # low pole's s -> (s + w_lo) (unit gain above it)
    gain = (w_hi ** max(extra, 0)) / response.gain
    return Response(tuple(new_zeros), tuple(poles), gain, response.unit_out, response.unit_in)


def quantum(bits: int, range_v: float) -> float:
    """One step of a converter of ``bits`` over +-range_v."""
    return 2.0 * range_v / 2**bits


def quantisation_asd(bits: int, range_v: float, fs: float, dithered: bool = True) -> float:
    """The one-sided ASD of a converter's error, white over 0..fs/2: rounding under the converters' TPDF
    dither of +-1 step has variance q^2/4, q / sqrt(2 fs) (Lipshitz, Wannamaker and Vanderkooy 1992); a bare
    rounding of a busy signal q^2/12, q / sqrt(6 fs) (Widrow)."""
    return quantum(bits, range_v) / np.sqrt((2.0 if dithered else 6.0) * fs)
