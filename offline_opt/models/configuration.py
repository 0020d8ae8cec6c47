"""A full design configuration (one YAML file): plant, sensors, ground, weights.

``load_configuration("omnisens")`` and ``load_configuration("brs_t360")`` read
the shipped files in ``offline_opt/configs``; any other argument is a path.

Examples
--------
>>> cfg = load_configuration("omnisens")
>>> cfg.name, cfg.sensors.kind
('omnisens', 'omnisens')
"""
from __future__ import annotations

import dataclasses
import typing
from pathlib import Path
from typing import Literal

from .brs import BrsParams
from offline_opt.config import ConfigError, Sources, load_mapping, read_yaml, require_positive
from .ground import GroundParams, ground_model
from .hoqi import HoqiParams
from .instruments import ChainParams
from .isi import IsiParams
from .reference_mass import ReferenceMassParams
from .t360 import T360Params

CONFIG_DIR = Path(__file__).resolve().parents[1] / "configs"
#: the shipped configurations, loaded by name: the paper's two, and each behind the instrument chain
NAMED = ("omnisens", "brs_t360", "omnisens_chain", "brs_t360_chain")


@dataclasses.dataclass(frozen=True, kw_only=True)
class NoiseFiles:
    """Measured self-noise ASDs (the ``noise_<source>.json`` of etiso huddle), each in place of its model.

    A path is taken from the configuration file's folder when relative.  Within the file's frequencies its
    values are used (log-log interpolated); beyond them the model's shape is held to the file's end value
    (offline_opt.models.noise_models.NoiseModels.measured).
    """

    hoqi_x: str | None = None  #: the HoQI's readout; its tilt pair's is this over the lever arm, as in the model
    inertial_x: str | None = None
    inertial_theta: str | None = None
    sources: Sources = Sources()


@dataclasses.dataclass(frozen=True, kw_only=True)
class SensorsParams:
    """Which inertial sensors the platform carries, and the ISI displacement sensors' geometry."""

    kind: Literal["omnisens", "brs_t360"]
    displacement_lever_arm_m: float  #: arm of the ISI tilt displacement sensors (d = theta l + n)
    reference_mass: ReferenceMassParams | None = None
    brs: BrsParams | None = None
    t360: T360Params | None = None
    noise_files: NoiseFiles | None = None  #: measured self-noise in place of the models (etiso huddle)
    sources: Sources = Sources()

    def validate(self, where: str, prefix: str) -> None:
        require_positive(where, prefix, self, "displacement_lever_arm_m")
        need = {"omnisens": ("reference_mass",), "brs_t360": ("brs", "t360")}[self.kind]
        for name in need:
            if getattr(self, name) is None:
                raise ConfigError(f"{where}: {prefix}.{name}: missing required key for kind {self.kind!r}")


@dataclasses.dataclass(frozen=True, kw_only=True)
class WeightsParams:
    alpha: float  #: exponent of the f^-alpha weight on z2
    oustaloup_sections_per_decade: float
    lambda_pole_hz: float  #: lambda_x = (s + w_z)/(s + w_p): its pole (below the table resonance)
    lambda_zero_hz: float  #: and its zero; DC gain w_z/w_p
    #: the z2 weight rolled off beyond the band a loop at the node's rate acts on (a Butterworth low-pass of
    #: this corner and order; order 0: none, the paper's weight, flat beyond the Oustaloup band)
    rolloff_hz: float = 100.0
    rolloff_order: int = 4
    sources: Sources = Sources()
    DEFAULT_SOURCES: typing.ClassVar[dict] = {
        "rolloff_hz": "assumed: the default, the design band's top (100 Hz, fs/10 at 1024 Hz); docs/optimiser.md, The cost",
        "rolloff_order": "assumed: the default, a 4th-order Butterworth roll-off"}

    def validate(self, where: str, prefix: str) -> None:
        require_positive(where, prefix, self, "alpha", "oustaloup_sections_per_decade", "lambda_pole_hz", "lambda_zero_hz",
                         "rolloff_hz")
        if not 0 <= self.rolloff_order <= 8:
            raise ConfigError(f"{where}: {prefix}.rolloff_order: must be 0 (none) to 8, got {self.rolloff_order}")
        if not self.alpha < 1:
            raise ConfigError(f"{where}: {prefix}.alpha: must be < 1, got {self.alpha}")
        if not self.lambda_pole_hz < self.lambda_zero_hz:
            raise ConfigError(f"{where}: {prefix}.lambda_pole_hz: must be below lambda_zero_hz (a low-frequency boost)")


@dataclasses.dataclass(frozen=True, kw_only=True)
class FitParams:
    band_hz: tuple[float, float]
    target_db: float
    max_order: int
    per_decade: int
    tilt_eps_hz: float  #: regularisation of T = -g/s^2, see offline_opt.models.tilt
    g_tilt: float  #: g used in the tilt coupling, m/s^2
    #: the noise colourings (ground, sensors) are fitted from band_hz[0] up to here, not only to the design band's
    #: top: the high-frequency rule compares the closed with the open loop up to the node's Nyquist, and a fit
    #: that extrapolates its last slope there overstates the ground (the weights stay on band_hz)
    noise_top_hz: float = 512.0
    #: and down to here (0: band_hz[0]): the low-frequency rule compares the closed with the open loop below the
    #: design band, where a fit made from band_hz[0] up says nothing of the noises
    noise_bottom_hz: float = 0.0
    #: the weights 1/xi are fitted from here (0: band_hz[0]) to band_hz's top: the cost integrates them below the
    #: band too, and a fit made from band_hz[0] up extrapolates there differently under each BLAS kernel
    weight_bottom_hz: float = 0.0
    sources: Sources = Sources()
    DEFAULT_SOURCES: typing.ClassVar[dict] = {
        "noise_top_hz": "assumed: the default, the Nyquist frequency of the node's 1024 Hz (docs/optimiser.md, "
                        "The noise fits up to Nyquist)",
        "noise_bottom_hz": "assumed: the default, 0: the noise fits start at band_hz[0]",
        "weight_bottom_hz": "assumed: the default, 0: the weights' fits start at band_hz[0]"}

    @property
    def noise_band_hz(self) -> tuple[float, float]:
        """The band the ground and sensor-noise colourings are fitted over (Hz)."""
        return (self.noise_bottom_hz or self.band_hz[0], self.noise_top_hz)

    @property
    def weight_band_hz(self) -> tuple[float, float]:
        """The band the weights 1/xi are fitted over (Hz)."""
        return (self.weight_bottom_hz or self.band_hz[0], self.band_hz[1])

    def validate(self, where: str, prefix: str) -> None:
        require_positive(where, prefix, self, "target_db", "max_order", "per_decade", "tilt_eps_hz", "g_tilt")
        lo, hi = self.band_hz
        if not 0 < lo < hi:
            raise ConfigError(f"{where}: {prefix}.band_hz: needs 0 < low < high, got {list(self.band_hz)}")
        if not self.noise_top_hz >= hi:
            raise ConfigError(f"{where}: {prefix}.noise_top_hz: must be at least band_hz's top ({hi:g}), "
                              f"got {self.noise_top_hz:g}")
        if not self.tilt_eps_hz < lo / 10:
            raise ConfigError(f"{where}: {prefix}.tilt_eps_hz: must be at least a decade below band_hz[0]")
        for key in ("noise_bottom_hz", "weight_bottom_hz"):
            value = getattr(self, key)
            if not (value == 0 or 10 * self.tilt_eps_hz <= value <= lo):
                raise ConfigError(f"{where}: {prefix}.{key}: must be 0 (band_hz[0]) or from 10 tilt_eps_hz "
                                  f"({10 * self.tilt_eps_hz:g}) to band_hz[0] ({lo:g}), got {value:g}")


@dataclasses.dataclass(frozen=True, kw_only=True)
class OrdersParams:
    K_x: int
    K_theta: int
    H_x: int
    H_theta: int

    def validate(self, where: str, prefix: str) -> None:
        for name in ("K_x", "K_theta", "H_x", "H_theta"):
            v = getattr(self, name)
            if not 1 <= v <= 12:
                raise ConfigError(f"{where}: {prefix}.{name}: order must be 1..12, got {v}")


@dataclasses.dataclass(frozen=True, kw_only=True)
class SynthesisParams:
    orders: OrdersParams  #: states of each filter (from etiso sweep; the paper's Table 2 in order_sweep.PAPER_TABLE_2)
    gamma_theta: float  #: bound gamma_1 on ||T_w->z1||_inf
    stability_margin: float  #: every closed-loop pole below -margin (rad/s)
    max_iter: int  #: iterations per local optimisation round
    delay_samples: float  #: actuation delay designed for, in samples of the node rate (compute + ZOH)
    #: every loop pole p also has Re p + min_damping |Im p| < -margin: a relative margin for fast, lightly
    #: damped poles, which the discretisation (warping, hold) moves by more than the absolute margin
    min_damping: float = 0.0
    #: |1 / (1 + K p)| <= max_sensitivity on the design grid, for each loop (0: no bound); 3 keeps
    #: a phase margin of at least 19 degrees and a gain margin of 3.5 dB on the design plant
    max_sensitivity: float = 0.0
    #: the damping cone of the loop the ISI's cross terms close (at least min_damping): its poles are
    #: resonances of the real platform that P, with the ISI's diagonal only, does not weigh
    coupled_min_damping: float = 0.0
    #: "diagonal": P holds the ISI's diagonal responses only, as the paper's Appendix C; "coupled": P holds
    #: the whole 2x2 ground and actuator responses of the ISI, the platform the nodes simulate
    design_plant: str = "diagonal"
    #: the horizontal inertial sensor corrected by the tilt sensor before the blend, x_in - T theta_in (the
    #: BRS tilt-subtraction practice): the platform's tilt leaves the x loop, the tilt sensor's noise enters
    tilt_subtraction: bool = False
    #: actuate in the ISI's static Cartesian basis: the x command is a force with the torque F h that keeps the
    #: platform level at DC, the theta command a torque with the force that keeps it in place (LIGO ISI practice)
    actuator_decoupling: bool = False
    #: the paper's finite-UGF rule as a constraint: the closed loop's x and theta at most this times the open
    #: loop's in every 1/3-octave band from high_frequency_from_hz to the node's Nyquist frequency (0: off)
    high_frequency_ratio: float = 0.0
    high_frequency_from_hz: float = 10.0
    #: the same rule below the design band, where the cost does not look: the closed loop's x and theta at most
    #: this times the open loop's in every 1/3-octave band from low_frequency_from_hz to low_frequency_to_hz
    #: (0: off; the fits' noise_bottom_hz must reach low_frequency_from_hz)
    low_frequency_ratio: float = 0.0
    low_frequency_from_hz: float = 1.0e-3
    low_frequency_to_hz: float = 1.0e-2
    sources: Sources = Sources()
    DEFAULT_SOURCES: typing.ClassVar[dict] = {
        "high_frequency_ratio": "assumed: the default, 0: no high-frequency rule",
        "high_frequency_from_hz": "assumed: the default, 10 Hz (used only with a high_frequency_ratio)",
        "low_frequency_ratio": "assumed: the default, 0: no low-frequency rule",
        "low_frequency_from_hz": "assumed: the default, 1 mHz (used only with a low_frequency_ratio)",
        "low_frequency_to_hz": "assumed: the default, 10 mHz, the design band's bottom (used only with a "
                               "low_frequency_ratio)"}

    def validate(self, where: str, prefix: str) -> None:
        require_positive(where, prefix, self, "gamma_theta", "stability_margin", "max_iter")
        if self.design_plant not in ("diagonal", "coupled"):
            raise ConfigError(f"{where}: {prefix}.design_plant: must be 'diagonal' or 'coupled', got {self.design_plant!r}")
        if not 0 <= self.coupled_min_damping < 1:
            raise ConfigError(f"{where}: {prefix}.coupled_min_damping: must be in [0, 1), got {self.coupled_min_damping}")
        if not (self.max_sensitivity == 0 or self.max_sensitivity > 1):
            raise ConfigError(f"{where}: {prefix}.max_sensitivity: must be 0 (off) or > 1, got {self.max_sensitivity}")
        if self.delay_samples < 0:
            raise ConfigError(f"{where}: {prefix}.delay_samples: must be >= 0, got {self.delay_samples}")
        if not (self.high_frequency_ratio == 0 or self.high_frequency_ratio >= 1):
            raise ConfigError(f"{where}: {prefix}.high_frequency_ratio: must be 0 (off) or >= 1, got {self.high_frequency_ratio}")
        require_positive(where, prefix, self, "high_frequency_from_hz")
        if not (self.low_frequency_ratio == 0 or self.low_frequency_ratio >= 1):
            raise ConfigError(f"{where}: {prefix}.low_frequency_ratio: must be 0 (off) or >= 1, got {self.low_frequency_ratio}")
        if not 0 < self.low_frequency_from_hz < self.low_frequency_to_hz:
            raise ConfigError(f"{where}: {prefix}.low_frequency_from_hz: needs 0 < low_frequency_from_hz < "
                              f"low_frequency_to_hz, got {self.low_frequency_from_hz:g} and {self.low_frequency_to_hz:g}")
        if not 0 <= self.min_damping < 1:
            raise ConfigError(f"{where}: {prefix}.min_damping: must be in [0, 1), got {self.min_damping}")


@dataclasses.dataclass(frozen=True, kw_only=True)
class Configuration:
    name: str
    description: str
    isi: IsiParams
    ground: GroundParams
    hoqi: HoqiParams
    sensors: SensorsParams
    weights: WeightsParams
    fit: FitParams
    synthesis: SynthesisParams
    #: what lies between the platform and the filters: ``response: ideal`` (none, the default) or the
    #: instruments' responses, the converters and the calibration (offline_opt.models.instruments)
    chain: ChainParams = ChainParams()
    path: str = ""
    #: the configurations this one extends, nearest first (set by load_configuration, as ``path``)
    extends: tuple = ()


def resolve_config_path(name_or_path: str) -> Path:
    if name_or_path in NAMED:
        return CONFIG_DIR / f"{name_or_path}.yaml"
    return Path(name_or_path)


def _extended(path: Path, seen: tuple = ()) -> tuple[dict, tuple]:
    """(the file's mapping, the names of the configurations it extends); with ``extends: <name or path>`` the
    base configuration's mapping with this file's keys merged in (mappings key by key, anything else
    replaced; a relative path from this file's folder)."""
    data = read_yaml(path)
    base = data.pop("extends", None)
    if base is None:
        return data, ()
    if not isinstance(base, str) or not base:
        raise ConfigError(f"{path}: extends: expected a configuration's name or path, got {base!r}")
    base_path = resolve_config_path(base) if base in NAMED else (Path(base) if Path(base).is_absolute()
                                                                   else path.parent / base)
    if base_path.resolve() in seen or base_path.resolve() == path.resolve():
        raise ConfigError(f"{path}: extends: {base!r} comes back to itself")
    if not base_path.is_file():
        raise ConfigError(f"{path}: extends: no configuration {base!r} ({base_path})")
    parent, lineage = _extended(base_path, seen + (path.resolve(),))
    return _merged(parent, data), (str(parent.get("name", base)), *lineage)


def _merged(base: dict, over: dict) -> dict:
    out = dict(base)
    for key, value in over.items():
        out[key] = _merged(base[key], value) if isinstance(value, dict) and isinstance(base.get(key), dict) else value
    return out


def load_configuration(name_or_path: str) -> Configuration:
    """Load and validate a configuration; raises ConfigError naming file and key.

    A file may start from another (``extends: omnisens``, or a path) and give only what differs.
    """
    path = resolve_config_path(name_or_path)
    data, lineage = _extended(path)
    if "path" in data:  # set here, not by the file (``extends`` is taken out by _extended)
        raise ConfigError(f"{path}: path: unknown key")
    cfg = load_mapping(Configuration, data, where=str(path))
    sp = cfg.synthesis
    if sp.low_frequency_ratio > 0 and cfg.fit.noise_band_hz[0] > sp.low_frequency_from_hz * (1 + 1e-9):
        raise ConfigError(f"{path}: fit.noise_bottom_hz: the low-frequency rule looks from "
                          f"synthesis.low_frequency_from_hz ({sp.low_frequency_from_hz:g} Hz), the noise fits start at "
                          f"{cfg.fit.noise_band_hz[0]:g} Hz: set noise_bottom_hz to at most that")
    ground_model(cfg.ground, path.parent)  # the ground's files (a site's, an asd_file) read and checked now
    if cfg.sensors.noise_files is not None:  # and the measured noises'
        from .noise_files import read_noise_file

        for name, file in noise_file_paths(cfg.sensors.noise_files, path.parent).items():
            read_noise_file(file, where=f"{path}: sensors.noise_files.{name}")
    return dataclasses.replace(cfg, path=str(path), extends=lineage)


def noise_file_paths(files: NoiseFiles, config_dir) -> dict[str, Path]:
    """source name -> the measured noise file's path (relative ones from ``config_dir``), for those given."""
    out = {}
    for name in ("hoqi_x", "inertial_x", "inertial_theta"):
        value = getattr(files, name)
        if value:
            p = Path(value)
            out[name] = p if p.is_absolute() else Path(config_dir) / p
    return out
