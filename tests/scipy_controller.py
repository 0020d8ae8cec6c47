"""The controller's interconnection written again with scipy, as the tests' independent reference.

offline_opt.runtime.controller_core runs sample by sample with its own SOS code; this filters whole series
from rest with scipy.signal.sosfilt.
"""
import numpy as np
import scipy.signal


def reference_commands(sos, samples, calibration=(1.0, 1.0, 1.0, 1.0), tilt_sos=None, actuation=((1.0, 0.0), (0.0, 1.0))):
    """The commands of the interconnection (offline_opt.runtime.controller_core's docstring), by scipy's sosfilt
    on whole series from rest: inputs [x_disp, theta_disp, x_inertial, theta_inertial] divided by their
    calibration; x_inertial - T(theta_inertial) with a tilt subtraction; u1 = H_theta(theta_in - theta_disp),
    u2 = K_theta(theta_disp + u1), likewise x; [force, torque] = -M [u4, u2]."""
    s = np.asarray(samples, float) / np.asarray(calibration, float)
    x_disp, theta_disp, x_in, theta_in = s.T
    if tilt_sos is not None:
        x_in = x_in - scipy.signal.sosfilt(tilt_sos, theta_in)
    u1 = scipy.signal.sosfilt(sos["H_theta"], theta_in - theta_disp)
    u2 = scipy.signal.sosfilt(sos["K_theta"], theta_disp + u1)
    u3 = scipy.signal.sosfilt(sos["H_x"], x_in - x_disp)
    u4 = scipy.signal.sosfilt(sos["K_x"], x_disp + u3)
    return -np.column_stack([u4, u2]) @ np.asarray(actuation, float).T


def slow_section_mask(sos, fs: float, below_hz: float) -> np.ndarray:
    """Which sections have a pole below ``below_hz``: scipy's own pole finder on each section."""
    mask = []
    for row in np.asarray(sos, float):
        _z, p, _k = scipy.signal.tf2zpk(row[:3], row[3:])
        p = p[np.abs(p) > 0]
        mask.append(bool(p.size) and float(np.min(np.abs(np.log(p.astype(complex))))) * fs / (2 * np.pi) < below_hz)
    return np.array(mask, bool)


def clamped_x_loop(k_sos, plant_step, disturbance, force_limit: float, fs: float, below_hz: float = 1.0,
                   anti_windup: bool = True):
    """The x loop closed through a plant, sample by sample, with scipy's sosfilt and its zi state: H_x = 0, so
    force = -K_x(x), clipped at +-force_limit; with ``anti_windup``, the slow sections' zi is put back on a
    clipped sample (conditional integration).  ``plant_step(x, force + d) -> next x``.  Returns x, force."""
    zi = np.zeros((len(k_sos), 2))
    slow = slow_section_mask(k_sos, fs, below_hz)
    x, xs, forces = 0.0, [], []
    for d in disturbance:
        u, zf = scipy.signal.sosfilt(k_sos, [x], zi=zi)
        force = -float(u[0])
        if abs(force) > force_limit:
            force = float(np.clip(force, -force_limit, force_limit))
            if anti_windup:
                zf[slow] = zi[slow]
        zi = zf
        xs.append(x)
        forces.append(force)
        x = plant_step(x, force + d)
    return np.array(xs), np.array(forces)
