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
unit) first.  With ``input_sos`` (the design's calibration filters, one per
input, from an instrument chain: offline_opt.models.instruments) each input
then passes through its filter, which undoes its instrument's response.  These
filters condition the signal, so they run on every finite sample, active or
not, and no transition resets them: the inverse of a velocity seismometer holds
poles at 0.01 mHz, and restarted from zero on a reading of 2 mV it would drift
by about 4 cm over the next quarter of an hour (w0^2 V t^3 / (6 S)).  A sample
with a non-finite or missing input does not advance the filters and holds the
last command (counted); after ``stale_limit`` such samples in a row the controller enters its safe state: zero force and
torque, filters reset.  When good samples return, the gain ramps from 0 to
1 over ``ramp_s``.  Commands are clipped at the limits (counted).

Anti-windup by conditional integration: the sections of K_x and K_theta
whose slowest pole lies below ``windup_below_hz`` (1 Hz: K's low-frequency
boost, a pole at 0.2 mHz in a K_theta the optimiser made, far below the loops'
crossovers) hold their state on every sample whose command is clipped (the
state they had before it is put back; the output still passes through their
direct terms).  Without it such a pole integrates the clipped-off part of the
command for as long as the saturation lasts, and takes its own time constant
(800 s for 0.2 mHz) to give it back.  ``anti_windup=False`` is the old
behaviour.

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

import numpy as np

from .filter_file import Structure
from .sos import SosFilter

INPUTS = ("x_disp", "theta_disp", "x_inertial", "theta_inertial")


def slow_sections(sos, fs: float, below_hz: float) -> tuple[int, ...]:
    """Indices of the sections of ``sos`` with a pole below ``below_hz`` (its frequency |ln z| fs / 2 pi).

    >>> sos = [[1.0, 0.0, 0.0, 1.0, -0.999, 0.0], [1.0, 0.0, 0.0, 1.0, -0.5, 0.0]]
    >>> slow_sections(sos, 1024.0, 1.0)     # z = 0.999 is 0.16 Hz at 1024 Hz; z = 0.5 is 113 Hz
    (0,)
    """
    out = []
    for i, (_b0, _b1, _b2, a0, a1, a2) in enumerate(np.asarray(sos, float)):
        poles = np.roots([a0, a1, a2])
        poles = poles[np.abs(poles) > 0]  # a pole at z = 0 is a delay, not a frequency
        if poles.size and np.min(np.abs(np.log(poles.astype(complex)))) * fs / (2 * np.pi) < below_hz:
            out.append(i)
    return tuple(out)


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
                 structure: Structure = Structure(), anti_windup: bool = True, windup_below_hz: float = 1.0,
                 input_sos: dict | None = None):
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
        # The states held while clipped; with the actuation matrix's mixing, either command's clipping holds
        # both K's (each command is made of both).
        self.windup_below_hz = float(windup_below_hz)
        # Per K: (its slow sections' state pairs, a copy of each made before every sample), all allocated here:
        # the hot path only copies floats between them.
        self._held = {}
        for name in ("K_x", "K_theta"):
            idx = slow_sections(sos[name], self.fs, self.windup_below_hz) if anti_windup and name in sos else ()
            if idx:
                self._held[name] = ([self.filters[name].state[i] for i in idx], [[0.0, 0.0] for _ in idx])
        self.force_limit = float(force_limit_n)
        self.torque_limit = float(torque_limit_nm)
        self.ramp_samples = max(int(round(ramp_s * fs)), 0)
        self.stale_limit = int(stale_limit)
        self.inverse_calibration = tuple(1.0 / c for c in calibration)
        #: the calibration filters of [x_disp, theta_disp, x_inertial, theta_inertial] (None: none)
        self.input_filters = (tuple(SosFilter(input_sos[name]) for name in INPUTS) if input_sos else None)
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
        if sample is None:
            if not self.active:
                return (0.0, 0.0)
            self.counters.missing_inputs += 1
            return self._bad()
        if not self.active and self.input_filters is None:
            return (0.0, 0.0)
        xd, td, xi, ti = (v * c for v, c in zip(sample, self.inverse_calibration))
        finite = math.isfinite(xd) and math.isfinite(td) and math.isfinite(xi) and math.isfinite(ti)
        if finite and self.input_filters is not None:  # the calibration runs, active or not
            cxd, ctd, cxi, cti = self.input_filters
            xd, td, xi, ti = cxd.step(xd), ctd.step(td), cxi.step(xi), cti.step(ti)
        if not self.active:
            return (0.0, 0.0)
        if not finite:
            self.counters.nonfinite_inputs += 1
            return self._bad()
        self._bad_run = 0
        if self.safe:
            self.safe = False
            self._start_ramp()
        f = self.filters
        if self.tilt is not None:
            xi = xi - self.tilt.step(ti)
        held = self._held
        if held:  # the slow sections' states before this sample, put back if its command is clipped
            for states, saved in held.values():
                for z, keep in zip(states, saved):
                    keep[0], keep[1] = z[0], z[1]
        u2 = f["K_theta"].step(td + f["H_theta"].step(ti - td))
        u4 = f["K_x"].step(xd + f["H_x"].step(xi - xd))
        if self._ramp_pos < self.ramp_samples:
            self._ramp_pos += 1
            self.gain = self._ramp_pos / self.ramp_samples
        if self._mixed:  # the actuation matrix's combinations of the two commands
            u4, u2 = self._m00 * u4 + self._m01 * u2, self._m10 * u4 + self._m11 * u2
        force, torque = -self.gain * u4, -self.gain * u2
        force_clipped, torque_clipped = abs(force) > self.force_limit, abs(torque) > self.torque_limit
        if force_clipped or torque_clipped:
            self.counters.saturations += 1
            force = max(-self.force_limit, min(self.force_limit, force))
            torque = max(-self.torque_limit, min(self.torque_limit, torque))
            if held:
                self._hold(force_clipped or self._mixed, torque_clipped or self._mixed)
        self._last = (force, torque)
        return self._last

    def _hold(self, x: bool, theta: bool) -> None:
        """Conditional integration: the slow sections of the clipped command's K keep the state they had."""
        for name, wanted in (("K_x", x), ("K_theta", theta)):
            if wanted and name in self._held:
                states, saved = self._held[name]
                for z, keep in zip(states, saved):
                    z[0], z[1] = keep[0], keep[1]

    def _bad(self) -> tuple[float, float]:
        self._bad_run += 1
        if not self.safe and self._bad_run >= self.stale_limit:
            self._enter_safe()
        return self._last
