"""The engagement bound: the loop's growth rate at a reduced gain, from the sampled graph's eigenvalues,
against the node maths run in the time domain at that gain."""
import numpy as np
import pytest

from offline_opt.runtime.controller_core import ControllerCore
from offline_opt.synthesis.engagement import growth_rates, ramp_for_rates
from offline_opt.runtime.sos import SosFilter
from offline_opt.export.nominal import nominal_filters_document
from offline_opt.plant.discretise import sampled_platform
from offline_opt.models.tilt import tilt_coupling_sos

FS = 256.0


def _node_maths_growth(cfg, sos, gain, seconds=80.0):
    """Impulse on the ground, the graph's maths sample by sample (controller at a fixed gain: the K
    filters scaled, which is what the ramp's gain does to the command), growth rate of |x| over the
    last half."""
    scaled = dict(sos)
    for name in ("K_theta", "K_x"):
        s = np.array(sos[name], float)
        s[0, :3] *= gain
        scaled[name] = s
    plat = sampled_platform(cfg.isi, FS)
    core = ControllerCore(scaled, FS, force_limit_n=1e30, torque_limit_nm=1e30, ramp_s=0.0)
    core.activate()
    tilt = SosFilter(tilt_coupling_sos(cfg.fit.g_tilt, cfg.fit.tilt_eps_hz, FS))
    n = int(seconds * FS)
    xs = np.zeros(n)
    cmd = (0.0, 0.0)
    for k in range(n):
        x, th = plat.output()
        xg = 1e-9 if k == 10 else 0.0
        f, t = core.update((x - xg, th, x + tilt.step(th), th))
        xs[k] = x
        plat.advance(xg, 0.0, *cmd)
        cmd = (f, t)
    # envelope: the largest |x| in each 10 s window of the second half, then a straight line in log
    w = int(10 * FS)
    peaks = [np.abs(xs[i:i + w]).max() for i in range(n // 2, n - w + 1, w)]
    times = [(i + w / 2) / FS for i in range(n // 2, n - w + 1, w)]
    return np.polyfit(times, np.log(peaks), 1)[0]


@pytest.mark.slow
@pytest.mark.parametrize("gain_index", [1, 9])
def test_growth_rate_matches_the_node_maths(gain_index):
    """The nominal OmniSens design in the paper's structure (drawn on the diagonal ISI, no tilt subtraction,
    no actuator decoupling) is unstable on the coupled ISI (0.18 Hz) at every gain: a clean case."""
    from conftest import PAPER, config_for
    from offline_opt.synthesis.engagement import RAMP_GAINS

    cfg = config_for("omnisens", **PAPER)
    doc = nominal_filters_document(cfg, FS)
    assert doc["structure"]["tilt_subtraction_sos"] is None  # the node maths below run the paper's structure
    sos = {k: np.array(v["sos"]) for k, v in doc["filters"].items()}
    gain = RAMP_GAINS[gain_index]
    predicted = growth_rates(cfg, sos, FS, gains=[gain])[0]
    assert predicted > 0.02
    measured = _node_maths_growth(cfg, sos, gain)
    assert measured == pytest.approx(predicted, rel=0.1)


def test_ramp_bound_from_rates():
    assert ramp_for_rates([-1.0, -0.5]) == float("inf")
    # growth exp(T mean(rates+)) = 2: T = ln 2 / mean
    assert ramp_for_rates([4.0, 0.0, -3.0, 0.0], growth=2.0) == pytest.approx(np.log(2) / 1.0)
