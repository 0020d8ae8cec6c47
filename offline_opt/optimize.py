"""``etiso optimize``: synthesise, check exactly and in discrete time, export.

Nothing is written unless the best design is finite, stable in continuous
time and stable when sampled at fs with a one-sample delay; an infeasible
gamma_theta is reported with the best H-infinity norm reached.
"""
from __future__ import annotations

import dataclasses
import sys
import time
from pathlib import Path

import numpy as np

from .config import ConfigError
from .synthesis.multistart import SCREEN_ITER


class DesignRejected(RuntimeError):
    """The synthesis ran but its best result must not be exported (exit code 3)."""


def run_optimize(config: str, starts: int, jobs: int, seed: int, out: str, fs: float, force: bool,
                 gamma: float | None = None, quiet: bool = False, scheduler: str | None = None,
                 screen_iter: int | None = SCREEN_ITER, start: str | None = None, shipped_start: bool = True) -> dict:
    """Synthesise, check and export one design (``etiso optimize``).

    Start 0 begins from the warm start ``start`` (a ``start.json`` an earlier run wrote), else, with
    ``shipped_start``, from the configuration's shipped one (:mod:`offline_opt.synthesis.warm_start`), else
    from the nominal design; the other starts are drawn from the seed.
    """
    from offline_opt.models.configuration import load_configuration
    from offline_opt.synthesis.discrete import discrete_check
    from offline_opt.export.design_files import filters_document, write_design
    from offline_opt.synthesis.objective import si_filters
    from offline_opt.plant.genplant import design_plants
    from offline_opt.synthesis.multistart import Orders, synthesise
    from offline_opt.synthesis.objective import Constraints

    out_dir = Path(out)
    targets = [out_dir / n for n in ("filters.json", "filters_foton.txt", "plant.npz", "summary.json", "start.json",
                                     "bode.png")]
    existing = [str(t) for t in targets if t.exists()]
    if existing and not force:
        raise FileExistsError(f"{', '.join(existing)} already exist(s) (pass --force to overwrite)")
    if starts < 1 or jobs < 1:
        raise ConfigError("--starts and --jobs: must be at least 1")
    if not fs > 0:
        raise ConfigError(f"--fs: must be > 0, got {fs}")
    cfg = load_configuration(config)
    sp = cfg.synthesis
    gamma = float(gamma if gamma is not None else sp.gamma_theta)
    t0 = time.perf_counter()
    gp_design, gp = design_plants(cfg, fs)
    orders = Orders(**dataclasses.asdict(sp.orders))
    from offline_opt.synthesis import warm_start

    if start is not None:
        warm, warm_from = warm_start.load_start(start), str(start)
        got = [f.order for f in warm]
        if got != orders.in_contract_order():
            raise ConfigError(f"{start}: orders {got} (H_theta, K_theta, H_x, K_x), the configuration's "
                              f"{orders.in_contract_order()}")
    else:
        warm = warm_from = None
        if shipped_start and cfg.path == str(warm_start.SHIPPED_DIR.parent / f"{cfg.name}.yaml"):
            # a shipped configuration's own start, else the one of the shipped configuration it extends (the
            # chain's configurations design on their base's plant: the chain is checked, not designed for)
            for name in (cfg.name, *cfg.extends):
                warm = warm_start.shipped_start(name, orders)
                if warm is not None:
                    warm_from = f"shipped: {warm_start.SHIPPED_DIR.name}/{name}.json"
                    break

    bar = None
    if not quiet:
        from tqdm import tqdm

        bar = tqdm(total=starts, desc=f"{cfg.name} starts", file=sys.stderr, unit="start")

    def progress(results):
        if bar is None:
            return
        feas = [r.cost for r in results if r.feasible]
        bar.set_postfix_str(f"best {min(feas):.4g}" if feas else "no feasible start yet")
        bar.update(1)

    res = synthesise(gp_design, orders, gamma, starts=starts, jobs=jobs, seed=seed, constraints=Constraints.of(sp, fs=fs),
                     max_iter=sp.max_iter, progress=progress, sampled=(gp, fs), scheduler=scheduler,
                     screen_iter=screen_iter, warm=[warm] if warm is not None else None)
    if bar is not None:
        bar.close()
    costs = [r.cost for r in res.starts]
    if res.best is None:
        reached = min((r.hinf_theta for r in res.starts if np.isfinite(r.hinf_theta) and r.abscissa < -sp.stability_margin),
                      default=float("inf"))
        sampled_out = sum(np.isfinite(r.discrete_radius) and r.discrete_radius >= 1.0 for r in res.starts)
        sens_out = sum(sp.max_sensitivity > 0 and r.hinf_theta <= gamma and max(r.sensitivity_peaks) > sp.max_sensitivity
                       for r in res.starts)
        raise DesignRejected(f"no start met ||T_z1||_inf < gamma_theta = {gamma:g} with a loop stable in continuous "
                             f"time and sampled at {fs:g} Hz; the best H-infinity norm reached on a stable loop is "
                             f"{reached:.4g}; {sampled_out} start(s) met it but went unstable when sampled "
                             f"(loop by loop, or on the coupled ISI of the node graph); {sens_out} met it with a "
                             f"sensitivity peak above max_sensitivity = {sp.max_sensitivity:g}")
    best = res.best
    filters_scaled = [flt.ss().real() for flt in res.filters]
    dcheck = discrete_check(gp, filters_scaled, fs)
    if not dcheck["stable"]:
        raise DesignRejected(f"the best design is unstable when sampled at {fs:g} Hz with a one-sample delay "
                             f"(spectral radius {dcheck['spectral_radius']:.6f}); not exported")
    si = si_filters(gp, res.filters)
    doc = filters_document(gp, si, fs)
    finite = [np.all(np.isfinite(np.array(r["sos"]))) for r in doc["filters"].values()]
    if not all(finite):
        raise DesignRejected("the best design has non-finite coefficients; not exported")
    summary = {
        "config": cfg.name,
        "h2_cost": best.cost,
        "h2_cost_method": best.h2_method,
        "h2_cost_grid": float(np.sqrt(best.h2_sq_grid)),
        "h2_cost_note": (f"H2 norm of z2 with the f^-alpha weight rolled off above weights.rolloff_hz = "
                         f"{cfg.weights.rolloff_hz:g} Hz (order {cfg.weights.rolloff_order}): what the sampled loop "
                         "can change; h2_cost_paper_weight is the same design's with the paper's weight, flat "
                         "beyond the Oustaloup band"),
        **paper_weight_cost(cfg, gp_design, res.filters, gamma, Constraints.of(sp, fs=fs), fs),
        "high_frequency_rule": rule_report(gp_design, res.filters, gamma, Constraints.of(sp, fs=fs), "hf"),
        **({"low_frequency_rule": rule_report(gp_design, res.filters, gamma, Constraints.of(sp, fs=fs), "lf")}
           if sp.low_frequency_ratio > 0 else {}),
        "hinf_theta": best.hinf_theta,
        "gamma_theta": gamma,
        "orders": dataclasses.asdict(orders),
        "plant_states": gp.states,
        "design_plant_states": gp_design.states,
        "design_delay_s": sp.delay_samples / fs,
        "stable": True,
        "closed_loop_abscissa_rad_s": best.abscissa,
        "max_sensitivity": sp.max_sensitivity,
        "sensitivity_peaks_design": {"theta": best.sensitivity_peaks[0], "x": best.sensitivity_peaks[1]},
        "starts": starts,
        "feasible_starts": sum(r.feasible for r in res.starts),
        "unstable_starts": sum(r.unstable_start for r in res.starts),  # began on an unstable loop (50 draws failed)
        "costs_per_start": [c if np.isfinite(c) else None for c in costs],
        "feasible_per_start": [r.feasible for r in res.starts],
        "sampled_radius_per_start": [r.discrete_radius if np.isfinite(r.discrete_radius) else None for r in res.starts],
        "polished_per_start": [r.polished for r in res.starts],
        # explorers (the warm start, seeded draws) and hops around the best (multistart.synthesise)
        "origin_per_start": [r.origin for r in res.starts],
        "explorers": sum(r.origin != "hop" for r in res.starts),
        "best_origin": best.origin,
        "cost_spread": _spread([r.cost for r in res.starts if r.feasible]),
        "best_start": best.index,
        "warm_start": warm_from,
        "start_0": "the warm start" if warm_from else "the nominal design",
        "seed": seed,
        "jobs": jobs,
        "scheduler": scheduler,
        "wall_s": time.perf_counter() - t0,
        "synthesis_wall_s": res.wall_s,
        "evaluations": int(sum(r.nfev for r in res.starts)),
        **_riccati(gp_design, gp, filters_scaled, sp.delay_samples / fs, jobs=max(jobs, 1), fs=fs, cost=best.cost),
        "h2_cost_at_nyquist": nyquist_split(gp_design, res.filters, gamma, Constraints.of(sp, fs=fs), fs),
        "discrete": dcheck,
        **design_prediction(gp_design, filters_scaled),
        "fs_hz": fs,
        **instrument_chain_report(cfg, doc, fs),
    }
    write_design(out_dir, gp, doc, summary, overwrite=force)
    from offline_opt.atomic import write_text_atomic
    import json

    write_text_atomic(out_dir / "start.json", json.dumps(warm_start.start_document(
        res.filters, cfg.name, dataclasses.asdict(orders),
        f"etiso optimize {config} --starts {starts} --seed {seed}: start {best.index}, h2_cost {best.cost:.6g}",
        best.cost),
        indent=1), overwrite=force)
    from .plotting import plot_design

    figure = plot_design(gp, filters_scaled, out_dir / "bode.png", overwrite=force,
                         title=f"{cfg.name}: blends and open-loop gains (h2_cost {best.cost:.4g})")
    summary["written"] = [str(t) for t in targets if t != figure] + [str(figure)]
    return summary


def instrument_chain_report(cfg, doc: dict, fs: float) -> dict:
    """summary.json's ``chain`` (with ``chain.response: instrument``): margins with and without the chain, the
    calibration spread's corners (offline_opt.synthesis.chain_check), and its warnings: an instrument whose
    configured error lies outside the spread, a spread corner that is unstable.  A design that the configured
    chain makes unstable is not exported."""
    import sys

    from offline_opt.plant.sampled_graph import design_structure
    from offline_opt.synthesis.chain_check import chain_check

    if not cfg.chain.active:
        return {}
    sos = {name: np.array(r["sos"]) for name, r in doc["filters"].items()}
    calibration = {name: np.array(r["sos"]) for name, r in doc["calibration"].items()}
    report = chain_check(cfg, sos, fs, design_structure(cfg, fs), calibration)
    cal = cfg.chain.calibration
    warnings = []
    for error, spread in (("gain_error", "spread_gain"), ("corner_error", "spread_corner")):
        if abs(getattr(cal, error)) > getattr(cal, spread):
            warnings.append(f"chain.calibration.{error} = {getattr(cal, error):g} lies outside the spread the design "
                            f"is checked across (chain.calibration.{spread} = {getattr(cal, spread):g})")
    for corner in report["spread"]:
        if corner["unstable_poles"]:
            warnings.append(f"the closed loop has {corner['unstable_poles']} unstable pole(s) with the instruments' "
                            f"gain off by {corner['gain_error']:+g} and their corners by {corner['corner_error']:+g}")
    if report["unstable_poles"]["chain"]:
        raise DesignRejected(f"the design is unstable behind the configured instrument chain "
                             f"({report['unstable_poles']['chain']} unstable pole(s) on the sampled graph); not exported")
    for w in warnings:
        print(f"etiso optimize: warning: {w}", file=sys.stderr)
    report["warnings"] = warnings
    return {"chain": report}


def design_prediction(gp_design, filters_scaled) -> dict:
    """What the design promises on its design plant (offline_opt.plant.prediction), per band and against xi.

    ``predicted_band_rms``: the platform's RMS (m, rad) over the reporting bands; ``xi_log_ratio``: exp of the
    mean over ln f of ln(closed loop / xi), 10 mHz to 100 Hz (1: on xi; the physical xi, without lambda_x).
    """
    from offline_opt.models.noise_models import NoiseModels
    from offline_opt.models.spectra import PLATFORM_BANDS, band_rms
    from offline_opt.plant.prediction import platform_prediction

    f = np.logspace(-2, 2, 801)
    pred = platform_prediction(gp_design, filters_scaled, f)
    models = NoiseModels(gp_design.config)
    bands, ratio = {}, {}
    for loop in ("x", "theta"):
        asd = pred.total(loop)
        bands[loop] = {name: band_rms(f, asd, lo, hi) for name, (lo, hi) in PLATFORM_BANDS.items()}
        ratio[loop] = float(np.exp(np.trapezoid(np.log(asd / models.xi(loop, f, weighted=False)), np.log(f))
                                   / np.log(f[-1] / f[0])))
    return {"predicted_band_rms": bands, "predicted_band_rms_units": {"x": "m", "theta": "rad"},
            "xi_log_ratio": ratio,
            "prediction_note": "on the design plant, each noise input at its physical source's ASD, lambda_x left "
                               "out (offline_opt.plant.prediction); xi_log_ratio = exp(mean over ln f of "
                               "ln(closed loop / xi)), 10 mHz-100 Hz"}


def paper_weight_cost(cfg, gp_design, filters, gamma: float, constraints, fs: float) -> dict:
    """The design's H2 cost of z2 under the paper's weight (no roll-off: flat beyond the Oustaloup band, where
    the open loop's weighted motion above a sampled loop's reach is ~99 % of it), for the reproduction."""
    from offline_opt.plant.genplant import build_generalized_plant
    from offline_opt.synthesis.objective import DesignProblem

    gp_paper = build_generalized_plant(cfg, fits=gp_design.fits, actuation_delay_s=cfg.synthesis.delay_samples / fs,
                                       weight_rolloff=False, converters=True)
    prob = DesignProblem(gp_paper, filters, gamma, constraints=constraints)
    scores = prob.exact(prob.pack())
    return {"h2_cost_paper_weight": float(np.sqrt(scores.h2_sq)), "h2_cost_paper_weight_method": scores.h2_method}


def rule_report(gp_design, filters, gamma: float, constraints, rule: str) -> dict:
    """The paper's finite-UGF rule ("hf") or the low-frequency rule below the design band ("lf") on the design
    plant: closed over open loop, band RMS, per 1/3-octave band."""
    from offline_opt.synthesis.multistart import design_grid
    from offline_opt.synthesis.objective import DesignProblem

    prob = DesignProblem(gp_design, filters, gamma, f_grid=design_grid(), constraints=constraints)
    ratios = prob.rule_ratios(prob.pack(), rule)
    bands = constraints.rule_bands(rule)
    bound, lo, hi = constraints.rule(rule)
    return {"bound": bound, "from_hz": lo, "to_hz": hi,
            "worst": {"theta": float(ratios[:, 0].max()), "x": float(ratios[:, 1].max())},
            "bands_hz": [[float(lo), float(hi)] for lo, hi in bands],
            "theta": [float(r) for r in ratios[:, 0]], "x": [float(r) for r in ratios[:, 1]]}


def nyquist_split(gp_design, filters, gamma: float, constraints, fs: float) -> dict:
    """The design's H2 cost on z2 split at the node's Nyquist frequency fs/2, beside the open loop's and the
    acausal bound's below it (grid integrals on 1 uHz-100 kHz, 200 points a decade).

    No loop sampled at fs acts above fs/2, so there the cost of any design the graph can run is the open
    loop's; the continuous-time bounds (riccati_h2_cost, acausal_h2_cost) do act there.
    """
    from offline_opt.synthesis.objective import DesignProblem
    from offline_opt.synthesis.riccati import acausal_h2

    f = np.logspace(-6, 5, 2201)
    prob = DesignProblem(gp_design, filters, gamma, f_grid=f, constraints=constraints)
    ours, open_loop = prob.output_power(prob.pack())[:, 1], prob.open_loop_power()[:, 1]
    above = f >= fs / 2
    part = lambda pw, m: float(np.sqrt(np.sum(prob.quad_w[m] * pw[m])))
    return {"nyquist_hz": fs / 2, "design_below": part(ours, ~above), "design_above": part(ours, above),
            "open_loop_below": part(open_loop, ~above), "open_loop_above": part(open_loop, above),
            "acausal_below": acausal_h2(gp_design, np.logspace(-6, np.log10(fs / 2), 1301))}


def _riccati(gp_design, gp, filters_scaled, delay_s: float, jobs: int = 2, fs: float | None = None,
             cost: float | None = None) -> dict:
    """The full-order H2 bounds on z2 (offline_opt.synthesis.riccati), and what python-control's h2syn makes of P.

    h2_cost is the design plant's (its Pade actuation delay included), so the bounds it is set
    against are too; the physical plant's bound, without the delay, is given beside them.  The bounds
    come from the on-disk cache where they were computed before (:mod:`offline_opt.synthesis.bound_cache`).
    """
    from offline_opt.synthesis.bound_cache import design_bounds
    from offline_opt.synthesis.riccati import acausal_h2, h2syn_baseline

    out = {}
    try:
        r = h2syn_baseline(gp)
        out["h2syn_note"] = (f"h2syn (SB10HD), rho {r['rho']:g}: cost {r['h2_cost']:.6g}" if r["stable"]
                             else "h2syn (SB10HD): its controller does not stabilise P")
    except Exception as exc:  # slycot raises its own arithmetic errors when a Riccati equation fails
        out["h2syn_note"] = f"h2syn (SB10HD) failed: {str(exc).strip()[:300]}"
    t0 = time.perf_counter()
    bounds = design_bounds(gp_design, gp, filters_scaled, delay_s, jobs=jobs, fs=fs)
    out["bounds_wall_s"] = time.perf_counter() - t0
    out["bounds_cached"] = {name: cached for name, (_, _, cached) in bounds.items()}
    if "sampled" in bounds:
        sampled, sampled_error, _ = bounds["sampled"]
        if sampled is None:
            out["sampled_h2_bound"] = None
            out["sampled_h2_bound_note"] = f"the sampled loop's bound failed: {sampled_error}"
        else:
            out |= {"sampled_h2_bound": sampled["h2_cost"], "sampled_h2_bound_floor": sampled["floor"],
                    "h2_cost_over_sampled_bound": (cost / sampled["h2_cost"]) if cost else None,
                    "sampled_h2_bound_detail": sampled,
                    "sampled_h2_bound_note": (
                        "full-order H2 on z2 of the loop as the node runs it (offline_opt/synthesis/sampled_bound.py): "
                        "P sampled with a ZOH at fs, held noise, the command from samples up to k applied from k+1, "
                        "all four measurements, no H-infinity bound or high-frequency rule; sampled_h2_bound is a "
                        "realised LQG controller's cost at a vanishing control penalty (an upper bound of the "
                        "infimum), sampled_h2_bound_floor the one-step prediction error of z2 (a lower bound)")}
    (full, full_error, _), (no_delay, no_delay_error, _) = bounds["full"], bounds["no_delay"]
    if full is None or no_delay is None:
        return out | {"riccati_h2_cost": None, "riccati_note": f"the full-order bound failed: {full_error or no_delay_error}"}
    x_loop, x_loop_error, _ = bounds["x_loop"]
    if x_loop is None:
        out["riccati_x_loop_note"] = f"the x loop's bound failed: {x_loop_error}"
    else:
        x_loop = x_loop["h2_cost"]
    return out | {
        "riccati_h2_cost": full["h2_cost"],
        "riccati_states": gp_design.states,  # the full-order controller's order: P's (h2syn's would be)
        "riccati_estimator_states": full["estimator_states"],  # what the noise reaches and z2, y see
        "riccati_x_loop_h2_cost": x_loop,
        "riccati_h2_cost_without_delay": no_delay["h2_cost"],
        "acausal_h2_cost": acausal_h2(gp),
        "riccati_note": ("full-order H2 infima on z2 of the design plant (its actuation delay included), the "
                         "cheap-control limit (approached, not attained by a proper controller), from the "
                         "filter Riccati equation in 256-bit arithmetic: riccati_h2_cost with y1..y4; "
                         "riccati_x_loop_h2_cost over x controllers from y3, y4 with this design's theta loop "
                         "closed; riccati_h2_cost_without_delay on the physical plant; acausal_h2_cost the "
                         "non-causal bound"),
    }


def _spread(costs):
    if not costs:
        return None
    c = np.array(costs)
    return {"min": float(c.min()), "median": float(np.median(c)), "max": float(c.max()),
            "within_1pct_of_best": int(np.sum(c <= c.min() * 1.01))}
