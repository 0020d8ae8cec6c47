"""The controller's hot path, free of ROS: calibrate, blend, feed back, limit.

The interconnection is the generalized plant's (``genplant.py``), in SI::

    y1 = theta_inertial - theta_disp      u1 = H_theta(y1)
    y2 = theta_disp + u1                   u2 = K_theta(y2)      (N m)
    y3 = x_inertial - x_disp               u3 = H_x(y3)
    y4 = x_disp + u3                       u4 = K_x(y4)          (N)

and P closes the loops with a minus sign, so the force and torque applied to
the platform are [F_x, tau_y] = -g M [u4, u2], g the ramp gain in [0, 1] and M
the design's actuation matrix (the identity, or the ISI's static Cartesian
basis).  With the design's tilt subtraction the horizontal inertial sensor
enters as x_inertial - T(theta_inertial), T the tilt coupling's sections.

Sensor inputs are divided by their calibration (instrument output per SI
unit) first.  A sample with a non-finite or missing input does not advance
the filters and holds the last command (counted); after ``stale_limit``
such samples in a row the controller enters its safe state: zero force and
torque, filters reset.  When good samples return, the gain ramps from 0 to
1 over ``ramp_s``.  Commands are clipped at the limits (counted); the
filters see the unclipped signals, so clipping cannot wind them up.

Examples
--------
>>> import numpy as np
>>> unity = np.array([[1.0, 0.0, 0.0, 1.0, 0.0, 0.0]])
>>> core = ControllerCore({n: unity for n in ("H_theta", "K_theta", "H_x", "K_x")}, fs=1024.0, ramp_s=0.0)
>>> core.activate()
>>> core.update((0.0, 0.0, 2.0, 1.0))      # [x_disp, theta_disp, x_inertial, theta_inertial]
(-2.0, -1.0)
"""
from __future__ import annotations

import dataclasses
import math

from .filter_file import Structure
from .sos import SosFilter

INPUTS = ("x_disp", "theta_disp", "x_inertial", "theta_inertial")


@dataclasses.dataclass
class Counters:
    nonfinite_inputs: int = 0
    missing_inputs: int = 0
    safe_entries: int = 0
    saturations: int = 0


class ControllerCore:
    """Blending plus feedback for the x and theta loops, one sample per :meth:`update`."""

    def __init__(self, sos: dict, fs: float, force_limit_n: float = 1.0e3, torque_limit_nm: float = 1.0e3,
                 ramp_s: float = 1.0, stale_limit: int = 10, calibration=(1.0, 1.0, 1.0, 1.0),
                 structure: Structure = Structure()):
        if not (force_limit_n > 0 and torque_limit_nm > 0):
            raise ValueError("limits must be > 0")
        if any(not (math.isfinite(c) and c != 0) for c in calibration):
            raise ValueError(f"calibration must be finite and non-zero, got {calibration}")
        self.filters = {name: SosFilter(s) for name, s in sos.items()}
        (self._m00, self._m01), (self._m10, self._m11) = ((float(a), float(b)) for a, b in structure.actuation)
        self._mixed = (self._m01, self._m10) != (0.0, 0.0) or (self._m00, self._m11) != (1.0, 1.0)
        #: x_inertial - T(theta_inertial) before the blend (None: no tilt subtraction); its state resets with the filters
        self.tilt = SosFilter(structure.tilt_sos) if structure.tilt_sos is not None else None
        self.fs = float(fs)
        self.force_limit = float(force_limit_n)
        self.torque_limit = float(torque_limit_nm)
        self.ramp_samples = max(int(round(ramp_s * fs)), 0)
        self.stale_limit = int(stale_limit)
        self.inverse_calibration = tuple(1.0 / c for c in calibration)
        self.counters = Counters()
        self.active = False
        self.safe = False
        self.gain = 0.0
        self._bad_run = 0
        self._ramp_pos = 0
        self._last = (0.0, 0.0)

    @property
    def state(self) -> str:
        if not self.active:
            return "inactive"
        if self.safe:
            return "safe"
        return "ramping" if self.gain < 1.0 else "active"

    def activate(self) -> None:
        """Reset every filter and start ramping the gain in."""
        self._reset_filters()
        self.counters = Counters()
        self.active, self.safe = True, False
        self._bad_run = 0
        self._start_ramp()

    def deactivate(self) -> None:
        self.active = False
        self.gain = 0.0
        self._last = (0.0, 0.0)

    def _start_ramp(self) -> None:
        self._ramp_pos = 0
        self.gain = 1.0 if self.ramp_samples == 0 else 0.0

    def _enter_safe(self) -> None:
        self.safe = True
        self.counters.safe_entries += 1
        self._reset_filters()
        self._last = (0.0, 0.0)

    def _reset_filters(self) -> None:
        for f in self.filters.values():
            f.reset()
        if self.tilt is not None:
            self.tilt.reset()

    def update(self, sample) -> tuple[float, float]:
        """One control period: sensor sample (or None if missing) -> (F_x in N, tau_y in N m)."""
        if not self.active:
            return (0.0, 0.0)
        if sample is None:
            self.counters.missing_inputs += 1
            return self._bad()
        xd, td, xi, ti = (v * c for v, c in zip(sample, self.inverse_calibration))
        if not (math.isfinite(xd) and math.isfinite(td) and math.isfinite(xi) and math.isfinite(ti)):
            self.counters.nonfinite_inputs += 1
            return self._bad()
        self._bad_run = 0
        if self.safe:
            self.safe = False
            self._start_ramp()
        f = self.filters
        if self.tilt is not None:
            xi = xi - self.tilt.step(ti)
        u2 = f["K_theta"].step(td + f["H_theta"].step(ti - td))
        u4 = f["K_x"].step(xd + f["H_x"].step(xi - xd))
        if self._ramp_pos < self.ramp_samples:
            self._ramp_pos += 1
            self.gain = self._ramp_pos / self.ramp_samples
        if self._mixed:  # the actuation matrix's combinations of the two commands
            u4, u2 = self._m00 * u4 + self._m01 * u2, self._m10 * u4 + self._m11 * u2
        force, torque = -self.gain * u4, -self.gain * u2
        if abs(force) > self.force_limit or abs(torque) > self.torque_limit:
            self.counters.saturations += 1
            force = max(-self.force_limit, min(self.force_limit, force))
            torque = max(-self.torque_limit, min(self.torque_limit, torque))
        self._last = (force, torque)
        return self._last

    def _bad(self) -> tuple[float, float]:
        self._bad_run += 1
        if not self.safe and self._bad_run >= self.stale_limit:
            self._enter_safe()
        return self._last
