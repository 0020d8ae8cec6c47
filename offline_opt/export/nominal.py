"""The nominal design: the optimiser's start 0 (polynomial complementary blends, lead-lag loop shapes), exported.

It is not optimised.  It is what the node graph runs when no optimised
design is at hand (tests, short bring-up runs), and it is checked like one:
stable in continuous time, loop by loop, and sampled at fs.  On the coupled
ISI of the node graph it is not checked here: ``coupled_spectral_radius`` says
how it fares (the shipped configurations design on the coupled plant, and
their nominal designs are stable there, radius 0.99999939; the paper's
diagonal structure once grew at 0.18 Hz, e-fold about 19 s).

Examples
--------
>>> doc = nominal_filters_document("omnisens", fs=1024.0)
>>> doc["design"], sorted(doc["filters"])
('nominal (optimiser start 0, not optimised)', ['H_theta', 'H_x', 'K_theta', 'K_x'])
"""
from __future__ import annotations

import dataclasses

import numpy as np


def nominal_filters_document(config, fs: float = 1024.0) -> dict:
    """filters.json of the nominal design of ``config`` (a shipped name, a YAML path or a Configuration)."""
    from offline_opt.models.configuration import Configuration, load_configuration
    from offline_opt.synthesis.discrete import discrete_check
    from offline_opt.synthesis.objective import si_filters

    from .design_files import filters_document
    from offline_opt.plant.genplant import build_generalized_plant
    from offline_opt.synthesis.multistart import Orders, initial_filters

    cfg = config if isinstance(config, Configuration) else load_configuration(config)
    gp = build_generalized_plant(cfg)
    filters = initial_filters(gp, Orders(**dataclasses.asdict(cfg.synthesis.orders)), np.random.default_rng([0, 0]), 0)
    check = discrete_check(gp, [f.ss().real() for f in filters], fs, margins=False)
    if not check["stable"]:
        raise RuntimeError(f"{cfg.name}: the nominal design is unstable sampled at {fs:g} Hz "
                           f"(spectral radius {check['spectral_radius']:.6f})")
    from offline_opt.synthesis.multistart import coupled_radius

    doc = filters_document(gp, si_filters(gp, filters), fs)
    doc["design"] = "nominal (optimiser start 0, not optimised)"
    doc["discrete"] = check
    # Reported, not enforced: the nominal design is stable on the plant it is drawn for; on the coupled ISI
    # of the node graph a diagonal design plant can grow slowly (the paper's structure: a 0.18 Hz mode).
    doc["coupled_spectral_radius"] = coupled_radius(gp, filters, fs)
    return doc
