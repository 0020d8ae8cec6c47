"""How fast the controller may engage: the gain ramp of a conditionally stable design.

The controller engages by ramping its output gain g from 0 to 1 over
``ramp_s``.  Loops with a boost below their unity-gain frequency are
conditionally stable: at a lower gain the sampled loop of the node graph has
poles outside the unit circle, and a disturbance grows while the ramp
crosses those gains.  (A BRS-T360 design grew by about e^11 over a 1 s ramp,
saturated the actuator and stayed in a limit cycle; every design here is
conditionally stable to some degree.)  The growth over a linear ramp is
exp(ramp_s * mean over g of sigma+(g)), sigma+ the largest growth rate
(1/s) of the loop at gain g; :func:`max_ramp_s` is the ramp that keeps it
below ``growth``.

Examples
--------
>>> import numpy as np
>>> rates = np.array([2.0, 1.0, 0.0, 0.0])   # growth rates at four gains of the ramp, 1/s
>>> round(ramp_for_rates(rates, growth=2.0), 4)   # ln 2 / 0.75
0.9242
"""
from __future__ import annotations

import numpy as np

#: The gains at which the loop is checked (the ramp's path, 0 excluded: the open loop's slow modes).
RAMP_GAINS = tuple(float(g) for g in np.round(np.arange(0.05, 1.0001, 0.05), 2))
GROWTH = 2.0  #: largest growth of a disturbance over the ramp that the bound allows


def ramp_for_rates(rates, growth: float = GROWTH) -> float:
    """The ramp time whose growth exp(T mean(max(rates, 0))) equals ``growth`` (inf if never unstable)."""
    mean = float(np.mean(np.maximum(np.asarray(rates, float), 0.0)))
    return float("inf") if mean <= 0 else float(np.log(growth) / mean)


def growth_rates(cfg, sos: dict, fs: float, gains=RAMP_GAINS) -> np.ndarray:
    """Largest growth rate (1/s; negative: decay) of the graph's sampled loop at each gain."""
    from offline_opt.plant.sampled_graph import sampled_graph_poles

    return np.array([fs * np.log(np.max(np.abs(sampled_graph_poles(cfg, sos, fs, gain=g)))) for g in gains])


def engagement(cfg, sos: dict, fs: float) -> dict:
    """The ``engagement`` record of filters.json: the ramp bound and the rates it comes from."""
    rates = growth_rates(cfg, sos, fs)
    t = ramp_for_rates(rates)
    return {"max_ramp_s": None if not np.isfinite(t) else t, "growth": GROWTH, "gains": list(RAMP_GAINS),
            "growth_rate_per_s": [float(r) for r in rates],
            "note": "the controller ramps its gain in no slower than max_ramp_s (null: any ramp), so that a "
                    "disturbance grows at most by `growth` while the ramp crosses gains where the loop is unstable"}
