"""The node graph as one linear sampled system: what the platform should do, given the noise models.

Every node of the graph is linear at the samples: the ZOH platform, the
HoQI (x - x_g + n), the inertial sensors (x + T theta + n, T by Tustin),
the controller's second-order sections and its one-sample command delay.
Stacking them gives the transfer from each noise source

    [x_g, theta_g, hoqi_x, hoqi_theta, inertial_x, inertial_theta]

to the platform's [x, theta] at z = e^{j w T}, and with the sources' model
ASDs the predicted ASD of the platform motion; the sources are independent,
so their powers add.  The ground enters the HoQI and the platform as the same
signal, so the displacement sensor's ground noise and the platform's ground
disturbance are correlated here (the generalized plant treats them as
independent sources).

Examples
--------
>>> import numpy as np
>>> from offline_opt.models.configuration import load_configuration
>>> unity = np.array([[0.0, 0.0, 0.0, 1.0, 0.0, 0.0]])     # all filters zero: open loop
>>> sim = SampledGraph(load_configuration("omnisens"), {n: unity for n in ("H_theta", "K_theta", "H_x", "K_x")}, 1024.0)
>>> H = sim.response([0.01])   # (2 outputs, 6 sources, 1 frequency)
>>> bool(abs(abs(H[0, 0, 0]) - 1.0) < 1e-3)    # the platform follows the ground below its modes
True
"""
from __future__ import annotations

import numpy as np
import scipy.linalg
import scipy.signal

import dataclasses

from offline_opt.models.configuration import Configuration
from offline_opt.models.instruments import ChainParams
from offline_opt.models.noise_models import NoiseModels
from offline_opt.models.sources import SOURCES, source_asds
from offline_opt.models.tilt import tilt_coupling_sos
from offline_opt.runtime.filter_file import Structure

from .discretise import zoh_platform_matrices
from .genplant import actuation_matrix




@dataclasses.dataclass(frozen=True)
class LoopParts:
    """The sampled loop's pieces on a frequency grid (each array's first axis).

    ``Gg`` ground to platform (nf, 2, 2); ``Gu`` the controller's [u4, u2] to platform, with the hold, the
    command delay, the AI filter and the actuation matrix (nf, 2, 2); ``commands`` the same from a force and
    a torque (no actuation matrix); ``My`` the platform's [x, theta] to [u4, u2]; ``controller`` per
    controller input its rows of [u4, u2] per SI unit at the input, before any chain; with a chain,
    ``factors`` per input C AA R (what the chain makes of its SI signal) and ``calibrations`` C alone.
    """

    Gg: np.ndarray
    Gu: np.ndarray
    commands: np.ndarray
    My: np.ndarray
    controller: dict
    factors: dict | None = None
    calibrations: dict | None = None

    def input_rows(self, channel: str) -> tuple:
        """[u4, u2] per SI unit of what ``channel``'s instrument senses, through its chain if there is one."""
        rows = self.controller[channel]
        return rows if self.factors is None else (rows[0] * self.factors[channel], rows[1] * self.factors[channel])


def design_structure(cfg: Configuration, fs: float) -> Structure:
    """The controller's structure a configuration designs for: the actuation matrix and, with
    synthesis.tilt_subtraction, the tilt coupling's sections at fs (what filters.json carries)."""
    tilt = tilt_coupling_sos(cfg.fit.g_tilt, cfg.fit.tilt_eps_hz, fs) if cfg.synthesis.tilt_subtraction else None
    return Structure(tuple(map(tuple, actuation_matrix(cfg).tolist())), tilt)


class SampledGraph:
    """The closed loop of the graph at fs, from the configuration and the filters' SOS (as loaded by the node).

    ``structure``: the controller's actuation matrix and tilt subtraction (default: the configuration's, as
    :func:`design_structure` gives it; an analysis passes the filter file's own).
    """

    def __init__(self, cfg: Configuration, sos: dict, fs: float, structure: Structure | None = None,
                 calibration: dict | None = None):
        self.cfg, self.fs = cfg, float(fs)
        self.Ap, self.Bp, self.Cp = zoh_platform_matrices(cfg.isi, fs)
        self.tilt_sos = tilt_coupling_sos(cfg.fit.g_tilt, cfg.fit.tilt_eps_hz, fs)
        self.sos = {name: np.asarray(s, float) for name, s in sos.items()}
        self.structure = design_structure(cfg, fs) if structure is None else structure
        self.models = NoiseModels(cfg)
        #: with an instrument chain (cfg.chain.response: instrument), per controller input the sections of the
        #: instrument's actual response, of the AA filter and of the calibration the controller runs
        #: (``calibration``: the filter file's; default the design's own, from cfg); and the AI filter's
        self.chain = chain_sections(cfg, fs, calibration) if cfg.chain.active else None

    def _freqz(self, sos, f):
        return scipy.signal.sosfreqz(sos, worN=f, fs=self.fs)[1]

    def loop(self, f_hz) -> "LoopParts":
        """The loop's pieces at z = e^{j 2 pi f / fs} (:class:`LoopParts`), from which :meth:`response`, the
        converters' shares and the stability count are made."""
        f = np.atleast_1d(np.asarray(f_hz, float))
        z = np.exp(2j * np.pi * f / self.fs)
        n = self.Ap.shape[0]
        # Platform: y = G (B_g g + B_u u z^-1), G = C (zI - A)^-1; u = [F, tau] = -[u4, u2].
        R = np.linalg.solve(z[:, None, None] * np.eye(n) - self.Ap, np.broadcast_to(self.Bp, (f.size,) + self.Bp.shape))
        G = self.Cp @ R  # (nf, 2, 4)
        Gg, Gu = G[:, :, :2], G[:, :, 2:] / z[:, None, None]
        factors = calibrations = None
        if self.chain is not None:
            fz = lambda sos: self._freqz(sos, f) if sos is not None else np.ones(f.size, complex)
            calibrations = {ch: fz(c["calibration"]) for ch, c in self.chain["inputs"].items()}
            factors = {ch: calibrations[ch] * fz(c["aa"]) * fz(c["response"]) for ch, c in self.chain["inputs"].items()}
            Gu = Gu * fz(self.chain["ai"])[:, None, None]  # the DAC's AI filter on both commands
        commands = Gu  # a force and a torque, before the actuation matrix: where the DAC's rounding enters
        M = np.asarray(self.structure.actuation, float)
        if not np.array_equal(M, np.eye(2)):
            Gu = Gu @ M  # [F, tau] = -M [u4, u2]
        Ht, Kt, Hx, Kx = (self._freqz(self.sos[k], f) for k in ("H_theta", "K_theta", "H_x", "K_x"))
        Tz = self._freqz(self.tilt_sos, f)
        # The controller on its inputs: u4 = Kx ((1 - Hx) x_disp + Hx x_inertial), u2 likewise; u = -(My y + Mn n)
        # with y the platform's [x, theta] and n the sources (offline_opt.models.sources).  With tilt
        # subtraction x_inertial enters as x_inertial - Ts theta_inertial (Ts the controller's own T).
        zero = np.zeros(f.size, complex)
        Ts = self._freqz(self.structure.tilt_sos, f) if self.structure.tilt_sos is not None else None
        controller = {"x_disp": (Kx * (1 - Hx), zero), "theta_disp": (zero, Kt * (1 - Ht)),
                      "x_inertial": (Kx * Hx, zero),
                      "theta_inertial": (zero if Ts is None else -Kx * Hx * Ts, Kt * Ht)}
        if factors is None:
            tilt_seen = Tz if Ts is None else Tz - Ts  # what of the platform's tilt reaches the x blend
            My = np.stack([np.stack([Kx, Kx * Hx * tilt_seen], -1), np.stack([zero, Kt], -1)], -2)
        else:  # each input through its own chain: the disp and inertial paths no longer sum to the platform's
            c = factors
            x_seen = Kx * ((1 - Hx) * c["x_disp"] + Hx * c["x_inertial"])
            tilt_seen = Kx * Hx * (c["x_inertial"] * Tz - (0 if Ts is None else Ts * c["theta_inertial"]))
            theta_seen = Kt * ((1 - Ht) * c["theta_disp"] + Ht * c["theta_inertial"])
            My = np.stack([np.stack([x_seen, tilt_seen], -1), np.stack([zero, theta_seen], -1)], -2)
        return LoopParts(Gg, Gu, commands, My, controller, factors, calibrations)

    def response(self, f_hz, parts: "LoopParts | None" = None) -> np.ndarray:
        """H[output, source, frequency]: platform [x, theta] per unit of each source, at z = e^{j 2 pi f / fs}
        (``parts``: :meth:`loop` on these frequencies, if it is at hand)."""
        p = self.loop(f_hz) if parts is None else parts
        nf = p.Gg.shape[0]
        Mn = np.zeros((nf, 2, len(SOURCES)), complex)
        Sg = np.zeros((2, len(SOURCES)))
        for j, src in enumerate(SOURCES):
            for channel, sign in src.sensors:
                rows = p.input_rows(channel)
                for row in range(2):
                    Mn[:, row, j] += rows[row] if sign > 0 else -rows[row]
            if src.platform_input is not None:
                Sg[src.platform_input, j] = 1.0
        # y = Gg Sg n - Gu (My y + Mn n)  =>  (I + Gu My) y = (Gg Sg - Gu Mn) n
        H = np.linalg.solve(np.eye(2) + p.Gu @ p.My, p.Gg @ Sg - p.Gu @ Mn)  # (nf, 2, sources)
        return np.moveaxis(H, 0, -1)

    def encirclements(self, per_decade: int = 2000) -> int:
        """Closed-loop poles outside the unit circle, by the argument principle: every part of the open loop
        is stable (the platform, the validated filters, the chain), so the closed loop has as many
        unstable poles as det(I + Gu My) winds about 0 while z goes once around the unit circle
        (Nyquist's criterion, multivariable form: MacFarlane and Postlethwaite 1977).

        The eigenvalues of the stacked matrix cannot tell: with an instrument chain its slow poles (the
        calibration's at 0.01 mHz, the tilt coupling's at 0.1 mHz, twice over) sit within 1e-6 of z = 1 and come
        out about 3e-6 off, on either side of the circle.  The winding is counted on the upper half circle
        (the lower one is its conjugate), from 1e-9 Hz up, ``per_decade`` points a decade (the ISI's Q = 100
        modes are 10 mHz wide at 1 Hz; 2000 a decade is a step of 1.2 mHz there).
        """
        f = np.concatenate([[0.0], np.logspace(-9, np.log10(self.fs / 2), int(per_decade * (np.log10(self.fs / 2) + 9)))])
        p = self.loop(f)
        d = np.linalg.det(np.eye(2) + p.Gu @ p.My)
        phase = np.unwrap(np.angle(d))
        return int(round(-(phase[-1] - phase[0]) / np.pi))  # clockwise: unstable poles

    def quantisation_psd(self, f_hz, parts: "LoopParts | None" = None) -> dict:
        """With an instrument chain: each converter's rounding, white over 0..fs/2 (under the converters'
        dither: offline_opt.models.instruments.quantisation_asd), as its share of the platform's [x, theta]
        PSD (2, nf): "adc <input>" enters after its instrument's response and AA filter, before the
        calibration; "dac force" and "dac torque" at the commands, before the AI filter.  Empty for an ideal
        chain."""
        from offline_opt.models.instruments import quantisation_asd

        if self.chain is None:
            return {}
        p = self.loop(f_hz) if parts is None else parts
        chain = self.cfg.chain
        out = {}
        # (I + Gu My) y = -Gu (controller path of the noise): the same closed loop as the sources'
        closed = np.linalg.inv(np.eye(2) + p.Gu @ p.My)
        if chain.adc.enabled:
            n_adc = quantisation_asd(chain.adc.bits, chain.adc.range_v, self.fs)
            for ch in self.chain["inputs"]:
                # a volt at the ADC reaches the controller's rows through the calibration alone
                per_volt = np.stack(p.controller[ch], -1) * p.calibrations[ch][:, None]  # (nf, 2)
                H = -(closed @ p.Gu @ per_volt[:, :, None])[:, :, 0]
                out[f"adc {ch}"] = np.abs(H.T) ** 2 * n_adc**2
        if chain.dac.enabled:
            n_dac = quantisation_asd(chain.dac.bits, chain.dac.range_v, self.fs)
            # a rounding error at the DAC is a force or torque error: through AI and the platform, not through M
            for j, (name, per_v) in enumerate((("dac force", chain.dac.force_n_per_v),
                                               ("dac torque", chain.dac.torque_nm_per_v))):
                H = (closed @ p.commands[:, :, j:j + 1])[:, :, 0] * per_v
                out[name] = np.abs(H.T) ** 2 * n_dac**2
        return out

    def source_asd(self, f_hz) -> np.ndarray:
        """ASD of each source (SI/sqrt(Hz)) as the graph's nodes generate it: (len(SOURCES), nf)."""
        return source_asds(self.models, f_hz)

    def source_psd(self, f_hz) -> np.ndarray:
        """Each source's share of the platform's [x, theta] PSD (m^2/Hz, rad^2/Hz): (2, len(SOURCES), nf).

        The sources are independent, so their shares add in power to :meth:`platform_psd` (a noise
        budget, as pygwinc draws one).
        """
        return self._source_psd(f_hz, self.loop(f_hz))

    def _source_psd(self, f_hz, parts) -> np.ndarray:
        S = self.source_asd(f_hz) ** 2
        return np.abs(self.response(f_hz, parts)) ** 2 * S[None, :, :]

    def platform_psd(self, f_hz) -> np.ndarray:
        """Predicted one-sided PSD of the platform's [x, theta] (m^2/Hz, rad^2/Hz): (2, nf); with an
        instrument chain the converters' rounding (:meth:`quantisation_psd`) is in it."""
        parts = self.loop(f_hz)
        total = self._source_psd(f_hz, parts).sum(axis=1)
        if self.chain is not None:
            total = total + sum(self.quantisation_psd(f_hz, parts).values())
        return total

    def open_loop_psd(self, f_hz) -> np.ndarray:
        """The platform without control, same ground: (2, nf)."""
        f = np.atleast_1d(np.asarray(f_hz, float))
        z = np.exp(2j * np.pi * f / self.fs)
        n = self.Ap.shape[0]
        B = np.broadcast_to(self.Bp[:, :2], (f.size, n, 2))
        Gg = self.Cp @ np.linalg.solve(z[:, None, None] * np.eye(n) - self.Ap, B)
        ground = sorted((s.platform_input, j) for j, s in enumerate(SOURCES) if s.platform_input is not None)
        S = self.source_asd(f)[[j for _, j in ground]] ** 2
        return np.einsum("fos,sf->of", np.abs(Gg) ** 2, S)



def chain_sections(cfg: Configuration, fs: float, calibration: dict | None = None) -> dict:
    """The instrument chain's sections at fs: per controller input its actual response, its AA filter and its
    calibration filter (``calibration``: the filter file's sections by input; default the design's own from
    cfg); and the AI filter of the commands (None where a stage is off)."""
    from offline_opt.models import instruments as ins
    from offline_opt.runtime.filter_file import CALIBRATED_INPUTS

    chain = cfg.chain
    aa = ins.butterworth(chain.adc.aa_order, chain.adc.aa_hz).sos(fs) if chain.adc.enabled and chain.adc.aa_order else None
    ai = ins.butterworth(chain.dac.ai_order, chain.dac.ai_hz).sos(fs) if chain.dac.enabled and chain.dac.ai_order else None
    inputs = {}
    for ch in CALIBRATED_INPUTS:
        response = ins.channel_response(cfg, ch, actual=True)
        if calibration is not None:
            cal = calibration.get(ch)
        else:
            cal = ins.channel_calibration(cfg, ch).sos(fs)
        inputs[ch] = {"response": response.sos(fs), "aa": aa, "calibration": cal}
    return {"inputs": inputs, "ai": ai}


def sos_to_ss(sos):
    """(A, B, C, D) of second-order sections in series, section by section (a single polynomial loses
    the slow poles, which crowd near z = 1)."""
    A, B, C, D = np.zeros((0, 0)), np.zeros((0, 1)), np.zeros((1, 0)), 1.0
    for row in np.asarray(sos, float):
        a, b, c, d = scipy.signal.tf2ss(row[:3], row[3:])
        a, b, c, d = np.atleast_2d(a), np.atleast_2d(b).reshape(-1, 1), np.atleast_2d(c).reshape(1, -1), float(np.squeeze(d))
        n, m = A.shape[0], a.shape[0]
        # series: this section after the previous ones (input of the section = output of the cascade so far)
        A = np.block([[A, np.zeros((n, m))], [b @ C, a]])
        B = np.vstack([B, b * D])
        C = np.hstack([d * C, c])
        D = d * D
    return A, B, C, D


def sampled_graph_poles(cfg: Configuration, sos: dict, fs: float, gain: float = 1.0,
                        structure: Structure | None = None) -> np.ndarray:
    """Poles of the graph's closed loop, noise off: the coupled ISI (cross terms included), ZOH, the sensors'
    tilt coupling, the filters' sections as the controller runs them, one sample of command delay.

    The design and its continuous and loop-by-loop sampled checks use the diagonal of the ISI, as the
    paper does.  On the coupled platform a force also tilts it, the tilt reaches the horizontal sensor
    through T, and a loop closes that the design never saw: this is the check that it is held too.
    ``gain`` scales the commands as the controller's engagement ramp does (0 to 1 over ramp_s);
    ``structure`` as for :class:`SampledGraph` (with tilt subtraction the platform's tilt cancels in the x
    blend: the sensor's T and the controller's are the same sections).  These are the ideal chain's poles,
    whatever cfg.chain says: with an instrument chain the stacked matrix's slow poles come out about 3e-6
    off (:meth:`SampledGraph.encirclements` counts that loop's unstable poles instead).
    """
    g = SampledGraph(dataclasses.replace(cfg, chain=ChainParams()), sos, fs, structure)
    Ap, Bp, Cp = g.Ap, g.Bp, g.Cp
    F = {k: sos_to_ss(v) for k, v in g.sos.items()}
    At, Bt, Ct, Dt = sos_to_ss(g.tilt_sos)
    sizes = [4, At.shape[0]] + [F[k][0].shape[0] for k in ("H_theta", "K_theta", "H_x", "K_x")] + [2]
    off = np.cumsum([0] + sizes)
    n = int(off[-1])
    S, T, HT, KT, HX, KX, D = (slice(int(off[i]), int(off[i + 1])) for i in range(7))
    cx, ct = Cp[0:1], Cp[1:2]
    A = np.zeros((n, n))
    A[S, S] = Ap  # s+ = Ap s + Bu d, d = [F, tau] applied this sample
    A[S, D] = Bp[:, 2:]
    A[T, S] = Bt @ ct  # tilt coupling inside the horizontal sensor: t+ = At t + Bt theta
    A[T, T] = At
    y3 = np.zeros((1, n))  # x_in - x_disp with the noise off: the tilt coupling's output
    if g.structure.tilt_sos is None:
        y3[:, S] = Dt * ct
        y3[:, T] = Ct
    a, _b, c, _d = F["H_theta"]
    A[HT, HT] = a  # H_theta sees noise only (y1 = 0 here)
    y2 = np.zeros((1, n))
    y2[:, HT] = c
    y2[:, S] += ct
    def through(name, sl, y):
        """Wire filter ``name`` (states ``sl``) to the input row ``y``; its output row."""
        a, b, c, d = F[name]
        A[sl] += b @ y
        A[sl, sl] += a
        u = d * y
        u[:, sl] += c
        return u

    u2 = through("K_theta", KT, y2)
    u3 = through("H_x", HX, y3)
    y4 = u3.copy()
    y4[:, S] += cx
    u4 = through("K_x", KX, y4)
    M = np.asarray(g.structure.actuation, float)
    A[D] = -gain * (M @ np.vstack([u4, u2]) if not np.array_equal(M, np.eye(2)) else np.vstack([u4, u2]))  # d+ = -gain M [u4, u2]
    return np.linalg.eigvals(A)

