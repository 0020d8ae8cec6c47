"""The graph's maths with an instrument chain, sample by sample, against the sampled graph model of the same chain.

The loop below is what the nodes do, in their order, with the objects they build (the emulators and their
SensorChain, the ControllerCore with the filter file's calibration, the DACs, the ZOH platform): the ground
of sample k and the platform's output k go to the sensors, the controller turns sample k into command k, and
the platform is driven over [k, k+1) by command k-1 through the DACs.  No ROS: the ROS graph runs the same
objects (tests/nodes).
"""
import dataclasses

import numpy as np
import pytest

from offline_opt.export.nominal import nominal_filters_document
from offline_opt.models import emulation
from offline_opt.models.configuration import load_configuration
from offline_opt.models.instruments import ChainParams
from offline_opt.plant.discretise import sampled_platform
from offline_opt.plant.sampled_graph import SampledGraph, design_structure
from offline_opt.runtime.controller_core import ControllerCore
from offline_opt.runtime.filter_file import CALIBRATED_INPUTS
from tests.runtime.test_runtime import band_errors_db, band_z_scores

FS = 1024.0


def run_graph_maths(cfg, doc, seconds: float, seed: int = 0):
    """Platform [x, theta] samples of the chained loop (what plant_sim publishes), and the commands [F, tau]."""
    sos = {k: np.array(v["sos"]) for k, v in doc["filters"].items()}
    cal = {k: np.array(doc["calibration"][k]["sos"]) for k in CALIBRATED_INPUTS}
    structure = design_structure(cfg, FS)
    ground = emulation.model_ground(cfg, FS, seed)
    hoqi = emulation.hoqi_emulator(cfg, FS, seed)
    if cfg.sensors.kind == "omnisens":
        inertial = [(emulation.omnisens_emulator(cfg, FS, seed), "omnisens", ("x", "theta"))]
    else:
        inertial = [(emulation.inertial_x_emulator(cfg, FS, seed, "t360"), "t360", ("x",)),
                    (emulation.inertial_theta_emulator(cfg, FS, seed, "brs"), "brs", ("theta",))]
    chains = [emulation.sensor_chain(cfg, "hoqi", ("x", "theta"), FS, seed)]
    chains += [emulation.sensor_chain(cfg, kind, channels, FS, seed) for _, kind, channels in inertial]
    dacs = emulation.command_dacs(cfg, FS, seed)
    core = ControllerCore(sos, FS, ramp_s=1.0, structure=structure, input_sos=cal)
    core.activate()
    plat = sampled_platform(cfg.isi, FS)
    n = int(seconds * FS)
    out = np.empty((n, 4))
    command = (0.0, 0.0)
    for k in range(n):
        y = plat.output()
        out[k, :2] = y
        out[k, 2:] = command
        g = ground.next()
        xd, td = chains[0].convert(hoqi.sample(y, g))
        inertial_values = []
        for (em, _, _), chain in zip(inertial, chains[1:]):
            inertial_values += chain.convert(em.sample(y))
        force, torque = (dacs[0].convert(command[0]), dacs[1].convert(command[1])) if dacs else command
        plat.advance(g[0], g[1], force, torque)
        command = core.update((xd, td, inertial_values[0], inertial_values[1]))
    return out, core


@pytest.mark.slow
@pytest.mark.parametrize("name", ["omnisens", "brs_t360"])
def test_the_chained_graph_maths_follow_the_sampled_model_of_the_same_chain(name):
    """Every 1/6-decade band from 0.1 Hz to Nyquist within 1 dB of the model's expected Welch estimate, and within its
    statistical spread (|Z| < 4.5, as the ground playback's test): the instruments' responses, the AA and
    AI filters, the calibration and both converters' rounding in the model are the ones the nodes run."""
    cfg = load_configuration(name)
    cfg = dataclasses.replace(cfg, chain=ChainParams(response="instrument"))
    doc = nominal_filters_document(cfg, FS)
    seconds, start = 300.0, 60.0
    xs, core = run_graph_maths(cfg, doc, seconds)
    assert core.counters.saturations == 0
    sos = {k: np.array(v["sos"]) for k, v in doc["filters"].items()}
    cal = {k: np.array(doc["calibration"][k]["sos"]) for k in CALIBRATED_INPUTS}
    graph = SampledGraph(cfg, sos, FS, design_structure(cfg, FS), cal)
    for i, loop in enumerate(("x", "theta")):
        err = band_errors_db(xs[int(start * FS):, i], FS, lambda f: np.sqrt(graph.platform_psd(f)[i]),
                             nperseg=2**14, min_averages=40, expected=True)
        sel = err[:, 0] > 0.1  # every band up to Nyquist: the AA and AI filters act at the top
        assert sel.sum() >= 10
        worst = err[sel][np.argmax(np.abs(err[sel, 1]))]
        assert abs(worst[1]) < 1.0, (loop, worst)
        assert np.all(np.abs(band_z_scores(err[sel])) < 4.5), (loop, err[sel])
