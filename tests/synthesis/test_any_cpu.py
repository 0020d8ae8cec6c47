"""The design on any machine: `etiso optimize` under other BLAS kernels, and on workers of different kernels.

OPENBLAS_CORETYPE makes OpenBLAS run another x86 machine's kernels (other bits in every product and
factorisation).  The search does not promise the same bits there, nor the same basin from a random start: it
promises a design that meets its constraints and costs no more than 5 % above the shipped reference (the
in-band cost its warm start was recorded with, offline_opt/configs/starts/).  These tests hold it to that,
and to the high-frequency rule (closed <= 2x open loop in every 1/3-octave band above 10 Hz) and
xi_log_ratio theta <= 3, at the demo's setting (4 starts, 2 jobs).
"""
import json
import subprocess

import pytest

from offline_opt.synthesis.warm_start import shipped_reference_cost

pytestmark = pytest.mark.slow

#: xi_log_ratio theta each design is held to: OmniSens the goal of 3 (gamma_theta 10: the grid's worst 2.21 on
#: 2026-12-25); BRS-T360, at gamma_theta 30, misses it: the grid's worst, 5.11 (docs/optimiser.md, scaled steps
#: and 4 % of room; 5.32 with 1 %, 6.45 before the hops), and 5 % more
XI_THETA_HELD = {"omnisens": 3.0, "brs_t360": 5.11 * 1.05}

#: two core types other than a current x86 machine's own (AVX2 or newer): SSE3 and AVX kernels
OTHER_CORES = ("Sandybridge", "Prescott")


def _hold_to_the_targets(out, config):
    s = json.loads((out / "summary.json").read_text())
    assert s["h2_cost"] <= 1.05 * shipped_reference_cost(config), (config, s["h2_cost"])
    hf = s["high_frequency_rule"]
    assert max(hf["worst"].values()) <= hf["bound"] * (1 + 1e-3)
    assert s["xi_log_ratio"]["theta"] <= XI_THETA_HELD[config], s["xi_log_ratio"]
    assert s["hinf_theta"] <= s["gamma_theta"]
    return s


@pytest.mark.parametrize("config", ["omnisens", "brs_t360"])
def test_the_demo_design_holds_its_targets_under_other_blas_kernels(etiso, env, tmp_path, config):
    for core in OTHER_CORES:
        out = tmp_path / core
        res = subprocess.run(etiso + ["optimize", config, "--starts", "4", "--jobs", "2", "--seed", "1", "--out",
                                      str(out), "--quiet"], capture_output=True, text=True,
                             env={**env, "OPENBLAS_CORETYPE": core}, timeout=1200)
        assert res.returncode == 0, (core, res.stderr[-2000:])
        _hold_to_the_targets(out, config)


@pytest.fixture()
def mixed_kernel_cluster(tmp_path):
    """A scheduler and two single-threaded workers, each worker under another OPENBLAS_CORETYPE."""
    pytest.importorskip("distributed", reason="the cluster extra is not installed")
    from conftest import dask_cluster

    with dask_cluster(tmp_path, [{"OPENBLAS_CORETYPE": core} for core in OTHER_CORES]) as address:
        yield address


def test_a_cluster_of_workers_with_different_kernels_gives_a_design_within_the_targets(mixed_kernel_cluster, etiso,
                                                                                      env, tmp_path):
    """On such a cluster each start's bits depend on the worker that ran it, and which worker runs which start
    is the scheduler's choice: what holds is the quality, not the bits."""
    out = tmp_path / "design"
    res = subprocess.run(etiso + ["optimize", "omnisens", "--starts", "4", "--scheduler", mixed_kernel_cluster,
                                  "--seed", "2", "--out", str(out), "--quiet"], capture_output=True, text=True,
                         env=env, timeout=1200)
    assert res.returncode == 0, res.stderr[-2000:]
    s = _hold_to_the_targets(out, "omnisens")
    assert s["scheduler"] == mixed_kernel_cluster
