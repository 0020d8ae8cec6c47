"""The node graph's noise sources, defined once: what each one is, its ASD, and where it enters.

Six independent sources drive the platform and its sensors (SI units)::

    x_g, theta_g            ground translation (m) and tilt (rad): the platform's ground input, and
                            seen by the HoQI, which measures platform minus ground
    hoqi_x, hoqi_theta      the HoQI pair's readout (m; rad = m over the lever arm)
    inertial_x, inertial_theta   the inertial sensors' self-noise (OmniSens, or T360 and BRS)

and the sensors the controller reads are, with T the tilt coupling of a horizontal inertial sensor::

    x_disp = x - x_g + hoqi_x          theta_disp = theta - theta_g + hoqi_theta
    x_inertial = x + T theta + inertial_x     theta_inertial = theta + inertial_theta

:data:`SOURCES` holds each source's name, loop, unit, the sensor channels it adds to (with its sign)
and the platform input it drives.  The sampled graph model (:mod:`offline_opt.plant.sampled_graph`),
the emulators (:mod:`offline_opt.models.emulation`) and the noise budgets read it from here; the
generalized plant's colouring filters are fitted to the same ASDs (:class:`NoiseModels`).

Examples
--------
>>> [s.name for s in SOURCES]
['x_g', 'theta_g', 'hoqi_x', 'hoqi_theta', 'inertial_x', 'inertial_theta']
>>> source("x_g").sensors
(('x_disp', -1.0),)
"""
from __future__ import annotations

import dataclasses
from typing import Callable

import numpy as np

#: The controller's inputs, in the order the controller core takes them.
SENSOR_CHANNELS = ("x_disp", "theta_disp", "x_inertial", "theta_inertial")


@dataclasses.dataclass(frozen=True)
class NoiseSource:
    name: str
    loop: str  #: "x" or "theta"
    unit: str  #: of the source itself: "m" or "rad"
    label: str  #: how a noise budget names it
    sensors: tuple  #: ((sensor channel, sign), ...): what it adds to the controller's inputs
    platform_input: int | None  #: index into the platform's ground inputs [x_g, theta_g], or None
    asd: Callable  #: asd(models: NoiseModels, f_hz) -> ASD in unit/sqrt(Hz)


SOURCES = (
    NoiseSource("x_g", "x", "m", "ground x", (("x_disp", -1.0),), 0, lambda m, f: m.ground("x", f)),
    NoiseSource("theta_g", "theta", "rad", "ground tilt", (("theta_disp", -1.0),), 1,
                lambda m, f: m.ground("theta", f)),
    NoiseSource("hoqi_x", "x", "m", "HoQI x readout", (("x_disp", 1.0),), None, lambda m, f: m.measured("hoqi_x", f, m.hoqi)),
    NoiseSource("hoqi_theta", "theta", "rad", "HoQI tilt readout", (("theta_disp", 1.0),), None,
                lambda m, f: m.measured("hoqi_x", f, m.hoqi) / m.cfg.sensors.displacement_lever_arm_m),
    NoiseSource("inertial_x", "x", "m", "inertial x sensor", (("x_inertial", 1.0),), None,
                lambda m, f: m.measured("inertial_x", f, lambda g: m.inertial_noise("x", g))),
    NoiseSource("inertial_theta", "theta", "rad", "inertial tilt sensor", (("theta_inertial", 1.0),), None,
                lambda m, f: m.measured("inertial_theta", f, lambda g: m.inertial_noise("theta", g))),
)


def source(name: str) -> NoiseSource:
    for s in SOURCES:
        if s.name == name:
            return s
    raise KeyError(f"no noise source {name!r} (have {', '.join(s.name for s in SOURCES)})")


def source_asds(models, f_hz) -> np.ndarray:
    """ASD of every source on f_hz, shape (len(SOURCES), nf), in each source's unit/sqrt(Hz)."""
    f = np.asarray(f_hz, float)
    return np.array([s.asd(models, f) for s in SOURCES])
