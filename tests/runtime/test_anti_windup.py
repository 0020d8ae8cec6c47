"""Anti-windup in the controller (offline_opt.runtime.controller_core): a loop driven into saturation recovers
within a stated time, as scipy's reference with the same conditional integration does, and far sooner than the
controller without it.

The loop: a first-order platform x' = -a x + b F (exactly discretised), and K_x(s) = k (s + w_z) / (s + w_p)
with w_p at 1 mHz: a lag whose DC gain (k w_z / w_p = 10^4) holds the low-frequency boost, as the optimiser's
K's do (a pole at 0.2 mHz in one K_theta).  A 3 N step disturbance for 2 s asks for three times the 1 N limit.
"""
import numpy as np
import pytest
import scipy.signal

from offline_opt.runtime.controller_core import ControllerCore, slow_sections
from tests.scipy_controller import clamped_x_loop, slow_section_mask

FS = 1024.0
A, B = 2 * np.pi * 1.0, 1.0  # the platform's pole (rad/s) and gain (m/s per N)
LIMIT = 1.0  # N
ZERO = np.array([[0.0, 0.0, 0.0, 1.0, 0.0, 0.0]])  # H_x, H_theta, K_theta: nothing
RECOVERY_GOAL_S = 1.0


def _k_sos():
    k, wz, wp = 20.0, 2 * np.pi * 0.5, 2 * np.pi * 1e-3
    b, a = scipy.signal.bilinear([k, k * wz], [1.0, wp], fs=FS)
    return scipy.signal.tf2sos(b, a)


def _plant_step():
    phi = np.exp(-A / FS)
    gamma = (1 - phi) / A * B
    return lambda x, f: phi * x + gamma * f


def _disturbance(seconds=20.0, on_s=2.0, size=3.0):
    d = np.zeros(int(seconds * FS))
    d[int(1.0 * FS):int((1.0 + on_s) * FS)] = size
    return d


def _core_loop(anti_windup: bool):
    k = _k_sos()
    core = ControllerCore({"H_theta": ZERO, "K_theta": ZERO, "H_x": ZERO, "K_x": k}, fs=FS, force_limit_n=LIMIT,
                          ramp_s=0.0, anti_windup=anti_windup)
    core.activate()
    step, x, xs, forces = _plant_step(), 0.0, [], []
    for d in _disturbance():
        force, _torque = core.update((x, 0.0, x, 0.0))
        xs.append(x)
        forces.append(force)
        x = step(x, force + d)
    return np.array(xs), np.array(forces), core


def _recovery_s(x) -> float:
    """From the disturbance's end to the last sample with |x| above 1 % of its peak."""
    end = int(3.0 * FS)
    above = np.flatnonzero(np.abs(x[end:]) > 0.01 * np.max(np.abs(x)))
    return (above[-1] + 1) / FS if above.size else 0.0


def test_the_slow_sections_are_found_as_scipy_finds_them():
    k = _k_sos()
    assert np.flatnonzero(slow_section_mask(k, FS, 1.0)).tolist() == list(slow_sections(k, FS, 1.0)) == [0]


@pytest.mark.parametrize("anti_windup", [True, False])
def test_the_saturated_loop_equals_scipys_reference(anti_windup):
    x, force, core = _core_loop(anti_windup)
    x_ref, force_ref = clamped_x_loop(_k_sos(), _plant_step(), _disturbance(), LIMIT, FS, anti_windup=anti_windup)
    assert core.counters.saturations > FS  # saturated for more than a second
    assert np.allclose(force, force_ref, rtol=1e-9, atol=1e-12) and np.allclose(x, x_ref, rtol=1e-9, atol=1e-15)


def test_with_anti_windup_the_loop_recovers_within_the_goal_and_without_it_does_not():
    with_aw, without_aw = _recovery_s(_core_loop(True)[0]), _recovery_s(_core_loop(False)[0])
    print(f"recovery to 1 % of the peak after the disturbance: {with_aw:.2f} s with anti-windup, "
          f"{without_aw:.2f} s without (run of {20 - 3:.0f} s after it)")
    assert with_aw <= RECOVERY_GOAL_S
    assert without_aw > 5 * with_aw
