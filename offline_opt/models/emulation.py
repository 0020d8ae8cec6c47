"""The graph's instruments and ground built from a configuration: seeded noise streams with the model ASDs.

Each factory makes the numpy-only runtime object (:mod:`offline_opt.runtime.emulators`,
:mod:`offline_opt.runtime.ground_sources`) with its noise streams seeded by (seed, instrument, channel):
the same seed always gives the same noise.

Examples
--------
>>> from offline_opt.models.configuration import load_configuration
>>> hoqi = hoqi_emulator(load_configuration("omnisens"), fs=256.0, seed=3, taps=2**10)
>>> x_rel, theta_rel = hoqi.sample((1.0e-6, 0.0), (0.0, 0.0))
>>> bool(abs(x_rel - 1.0e-6) < 1.0e-9)
True
"""
from __future__ import annotations

from offline_opt.runtime.colored_noise import ColoredNoise, stream_seed
from offline_opt.runtime.emulators import HoqiEmulator, InertialThetaEmulator, InertialXEmulator, OmnisensEmulator
from offline_opt.runtime.ground_sources import ModelGround

from .configuration import Configuration
from .noise_models import NoiseModels
from .sources import source
from .tilt import tilt_coupling_sos


def _stream(cfg: Configuration, name: str, fs: float, seed: int, stream: str, taps: int) -> ColoredNoise:
    """Seeded noise with the ASD of the graph source ``name`` (offline_opt.models.sources), stream ``stream``."""
    models, src = NoiseModels(cfg), source(name)
    return ColoredNoise(lambda f: src.asd(models, f), fs, stream_seed(seed, stream), taps)


def hoqi_emulator(cfg: Configuration, fs: float, seed: int, taps: int = 2**18, calibration=(1.0, 1.0),
                  name: str = "hoqi") -> HoqiEmulator:
    return HoqiEmulator(_stream(cfg, "hoqi_x", fs, seed, f"{name}.x", taps),
                        _stream(cfg, "hoqi_theta", fs, seed, f"{name}.theta", taps), calibration)


def inertial_x_emulator(cfg: Configuration, fs: float, seed: int, name: str, taps: int = 2**18,
                        calibration: float = 1.0) -> InertialXEmulator:
    noise = _stream(cfg, "inertial_x", fs, seed, f"{name}.x", taps)
    return InertialXEmulator(name, noise, tilt_coupling_sos(cfg.fit.g_tilt, cfg.fit.tilt_eps_hz, fs), calibration)


def inertial_theta_emulator(cfg: Configuration, fs: float, seed: int, name: str, taps: int = 2**18,
                            calibration: float = 1.0) -> InertialThetaEmulator:
    noise = _stream(cfg, "inertial_theta", fs, seed, f"{name}.theta", taps)
    return InertialThetaEmulator(name, noise, calibration)


def omnisens_emulator(cfg: Configuration, fs: float, seed: int, taps: int = 2**18,
                      calibration=(1.0, 1.0), name: str = "omnisens") -> OmnisensEmulator:
    """OmniSens: x (with tilt coupling) and theta from one reference mass, independent noise per channel."""
    return OmnisensEmulator(inertial_x_emulator(cfg, fs, seed, name, taps, calibration[0]),
                            inertial_theta_emulator(cfg, fs, seed, name, taps, calibration[1]))


def ground_generators(cfg: Configuration, fs: float, seed: int, taps: int = 2**18):
    """Seeded x_g (m) and theta_g (rad) streams with the configuration's ground model ASDs."""
    return (_stream(cfg, "x_g", fs, seed, "ground.x", taps), _stream(cfg, "theta_g", fs, seed, "ground.theta", taps))


def model_ground(cfg: Configuration, fs: float, seed: int, taps: int = 2**18) -> ModelGround:
    """The model's ground, sample by sample: (x_g, theta_g)."""
    return ModelGround(*ground_generators(cfg, fs, seed, taps))


#: Which controller input each instrument's channel is, by the kind the sensor nodes name it with.
_CHANNEL_OF = {("hoqi", "x"): "x_disp", ("hoqi", "theta"): "theta_disp", ("omnisens", "x"): "x_inertial",
               ("omnisens", "theta"): "theta_inertial", ("t360", "x"): "x_inertial", ("brs", "theta"): "theta_inertial"}


def sensor_chain(cfg: Configuration, kind: str, channels, fs: float, seed: int = 0):
    """The instrument ``kind``'s response and ADC on each of its ``channels`` (a SensorChain: SI in, volts
    out), or None with ``chain.response: ideal``.  Each ADC's dither is seeded by (seed, kind, channel)."""
    from offline_opt.runtime.converters import Adc, SensorChain

    from .instruments import butterworth, channel_response, quantum

    chain = cfg.chain
    if not chain.active:
        return None
    adc = chain.adc
    aa = butterworth(adc.aa_order, adc.aa_hz).sos(fs) if adc.enabled and adc.aa_order else None
    responses, adcs, units = [], [], []
    for ch in channels:
        r = channel_response(cfg, _CHANNEL_OF[(kind, ch)])
        responses.append(r.sos(fs))
        units.append(r.unit_out)
        adcs.append(Adc(aa, quantum(adc.bits, adc.range_v), adc.range_v, stream_seed(seed, f"adc.{kind}.{ch}"))
                    if adc.enabled else None)
    return SensorChain(responses, adcs, units)


def command_dacs(cfg: Configuration, fs: float, seed: int = 0):
    """The DACs of [force_x, torque_y] (each with the AI filter), or None (ideal chain, or the DAC off); their
    dither seeded by (seed, "dac", command)."""
    from offline_opt.runtime.converters import Dac

    from .instruments import butterworth, quantum

    chain = cfg.chain
    if not (chain.active and chain.dac.enabled):
        return None
    dac = chain.dac
    ai = butterworth(dac.ai_order, dac.ai_hz).sos(fs) if dac.ai_order else None
    q = quantum(dac.bits, dac.range_v)
    return (Dac(q, dac.range_v, dac.force_n_per_v, ai, stream_seed(seed, "dac.force_x")),
            Dac(q, dac.range_v, dac.torque_nm_per_v, ai, stream_seed(seed, "dac.torque_y")))
