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
