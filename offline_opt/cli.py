"""``etiso``: the project's one console command.

Subcommands so far: ``models`` (physics and noise models, fits, generalized
plant) and ``ground-asd`` (percentile ground ASD from MiniSEED).  Bad input
exits with code 2 and a one-line message naming the file and key.
"""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from .errors import ConfigError

EXIT_BAD_INPUT = 2
EXIT_FAILED = 1  #: an unexpected error (one line; --debug shows the traceback)


def _cmd_models(args) -> int:
    from offline_opt.models.configuration import load_configuration
    from offline_opt.plant.genplant import build_generalized_plant
    from offline_opt.models.noise_models import NoiseModels
    from offline_opt.plant.summary import model_summary

    cfg = load_configuration(args.config)
    if args.plot:
        out_dir = Path(args.plot)
        targets = [out_dir / n for n in ("xi_decomposition.png", "fits.png", "ground.png")]
        existing = [str(t) for t in targets if t.exists()]
        if existing and not args.force:
            raise FileExistsError(f"{', '.join(existing)} already exist(s) (pass --force to overwrite)")
    # the fits take 15-25 s a configuration: say so, on stderr, so that --json's stdout stays one object
    from offline_opt.plant import fit_cache
    from offline_opt.plant.genplant import fits_are_stored

    if not fits_are_stored(cfg):
        print(f"etiso models: {cfg.name}: fitting the noise colouring filters and building P (30-80 s; kept in "
              f"{fit_cache.cache_dir() or 'no cache: ETISO_NO_CACHE is set'})...", file=sys.stderr, flush=True)
    models = NoiseModels(cfg)
    gp = build_generalized_plant(cfg)
    summary = model_summary(gp, models)
    if args.plot:
        from offline_opt import plotting

        plotting.plot_xi_decomposition(gp, models, targets[0], overwrite=args.force)
        plotting.plot_fits(gp, targets[1], overwrite=args.force)
        plotting.plot_ground(models, targets[2], overwrite=args.force)
        summary["plots"] = [str(t) for t in targets]
    if args.json:
        print(json.dumps(summary, indent=2))
    else:
        _print_summary(summary)
    return 0


def _print_summary(s: dict) -> None:
    print(f"configuration {s['config']}  ({s['path']})")
    print(f"  ISI x-theta modes: {', '.join(f'{f:.3f}' for f in s['isi']['modes_hz'])} Hz; "
          f"k_theta = {s['isi']['k_theta_N_m_per_rad']:.1f} N m/rad")
    if "reference_mass" in s:
        rm = s["reference_mass"]
        print(f"  reference mass: pendulum {rm['pendulum_hz']:.3f} Hz, tilt {rm['tilt_hz'] * 1e3:.1f} mHz")
    p = s["plant"]
    print(f"  generalized plant: {p['states']} states, stable={p['stable']}, cond(A)={p['cond_A']:.2e}")
    bands = s.get("fit_bands_hz", {})
    weights, noises = bands.get("W_x", s["fit_band_hz"]), bands.get("g_x", s["fit_band_hz"])
    print(f"  fits (the weights over {weights[0]:g}-{weights[1]:g} Hz, the noises over {noises[0]:g}-{noises[1]:g} Hz), "
          f"worst error (dB) and order:")
    for name, err in s["fits"].items():
        print(f"    {name:16s} {err:6.3f} dB  order {s['fit_orders'][name]}")
    o = s["oustaloup"]
    print(f"  f^-{o['alpha']} Oustaloup weight: order {o['order']}, worst {o['worst_db_in_band']:.3f} dB in band")
    print("  ground x model vs Peterson (m/rtHz):")
    for row in s["ground_vs_peterson"]:
        print(f"    {row['f_hz']:5.1f} Hz  model {row['model_m_rtHz']:.2e}  NLNM {row['nlnm_m_rtHz']:.2e}  "
              f"NHNM {row['nhnm_m_rtHz']:.2e}")
    for path in s.get("plots", []):
        print(f"  wrote {path}")


def _cmd_ground_asd(args) -> int:
    import numpy as np

    from .atomic import write_text_atomic
    from offline_opt.models.ground_records import percentile_ground_asd

    if args.out and Path(args.out).exists() and not args.force:
        raise FileExistsError(f"{args.out} already exists (pass --force to overwrite)")
    res = percentile_ground_asd(args.mseed, args.response, percentile=args.percentile, channel=args.channel)
    data = res.to_json_dict()
    if args.out:
        write_text_atomic(args.out, json.dumps(data, indent=1), overwrite=args.force)
    print(f"{res.trace_id}: percentile {res.percentile:g} of {res.n_segments} segments of {res.segment_s:.0f} s")
    if res.note:
        print(f"etiso ground-asd: note: {res.trace_id} is {res.note}", file=sys.stderr)
    print("   f [Hz]    displacement ASD [m/rtHz]")
    for f in (0.01, 0.05, 0.1, 0.2, 0.5, 1.0, 10.0):
        if res.freq_hz[0] <= f <= res.freq_hz[-1]:
            i = int(np.argmin(np.abs(np.log(res.freq_hz / f))))
            print(f"  {res.freq_hz[i]:8.4f}  {res.displacement_asd[i]:.3e}")
    if args.out:
        print(f"wrote {args.out}")
    return 0


JOBS_HELP = "worker processes for the starts (at most the cores; results do not depend on it)"
SCHEDULER_HELP = ("a Dask distributed scheduler, e.g. tcp://10.0.0.5:8786: the starts run as tasks on its workers "
                  "instead of --jobs local processes (same seed, same design)")
SEED_HELP = "start k is drawn from numpy.random.default_rng([seed, k]): same seed, same design"


def _design_study(sub, name: str, help_text: str, starts: int, starts_help: str, out_help: str, func):
    """A design study's parser: the arguments `etiso sweep` and `etiso siso-mimo` share."""
    p = sub.add_parser(name, help=help_text)
    p.add_argument("config", help="omnisens, brs_t360, omnisens_chain, brs_t360_chain or a YAML path")
    p.add_argument("--starts", type=int, default=starts, help=starts_help)
    p.add_argument("--jobs", type=int, default=1, help=JOBS_HELP)
    p.add_argument("--scheduler", metavar="ADDRESS", help=SCHEDULER_HELP)
    p.add_argument("--seed", type=int, default=0, help=SEED_HELP)
    p.add_argument("--fs", type=float, default=1024.0, help="node rate of the sampled check")
    p.add_argument("--out", required=True, help=out_help)
    p.add_argument("--force", action="store_true", help="overwrite --out")
    p.set_defaults(func=func)
    return p


def _check_scheduler(args) -> None:
    if args.scheduler:
        from offline_opt.synthesis.backends import check_scheduler

        check_scheduler(args.scheduler)


def _cmd_sweep(args) -> int:
    from offline_opt.synthesis.order_sweep import run_sweep

    _check_scheduler(args)
    run_sweep(args.config, args.starts, args.jobs, args.seed, args.out, args.fs, args.force, tol=args.tol,
              scheduler=args.scheduler)
    print(f"wrote {args.out}")
    return 0


def _cmd_siso_mimo(args) -> int:
    from offline_opt.synthesis.siso_mimo import run_siso_mimo

    _check_scheduler(args)
    try:
        doc = run_siso_mimo(args.config, args.starts, args.jobs, args.seed, args.out, args.fs, args.force,
                            scheduler=args.scheduler)
    except RuntimeError as exc:
        print(f"etiso siso-mimo: {exc}", file=sys.stderr)
        return 3
    for path in doc["written"]:
        print(f"wrote {path}")
    return 0


def _cmd_optimize(args) -> int:
    from .optimize import DesignRejected, run_optimize

    _check_scheduler(args)
    try:
        s = run_optimize(args.config, args.starts, args.jobs, args.seed, args.out, args.fs, args.force,
                         gamma=args.gamma, quiet=args.quiet, scheduler=args.scheduler, start=args.start,
                         shipped_start=not args.no_shipped_start)
    except DesignRejected as exc:
        print(f"etiso optimize: design rejected: {exc}", file=sys.stderr)
        return 3
    o = s["orders"]
    print(f"{s['config']}: h2_cost {s['h2_cost']:.5g} (grid {s['h2_cost_grid']:.5g}), hinf_theta {s['hinf_theta']:.4g} "
          f"<= gamma {s['gamma_theta']:g}; orders K_x {o['K_x']} K_theta {o['K_theta']} H_x {o['H_x']} "
          f"H_theta {o['H_theta']}; plant {s['plant_states']} states")
    sp = s["cost_spread"]
    print(f"  {s['feasible_starts']}/{s['starts']} starts feasible; cost min {sp['min']:.5g} median {sp['median']:.5g} "
          f"max {sp['max']:.5g}; {s['wall_s']:.1f} s wall, {s['evaluations']} evaluations")
    d = s["discrete"]
    print(f"  sampled at {d['fs_hz']:g} Hz with 1-sample delay: stable (spectral radius {d['spectral_radius']:.6f}); "
          f"phase margin lost: theta {d['theta']['phase_margin_lost_deg']:.2f} deg, x {d['x']['phase_margin_lost_deg']:.2f} deg")
    if s.get("riccati_h2_cost"):
        x_loop = s.get("riccati_x_loop_h2_cost")
        x_text = (f"{x_loop:.5g} for the x loop with this theta loop (ours {s['h2_cost'] / x_loop:.3g}x)" if x_loop
                  else s.get("riccati_x_loop_note", "no x-loop bound"))
        print(f"  full-order H2 infimum (any order, no H-inf bound): {s['riccati_h2_cost']:.5g} with y1..y4 "
              f"(ours {s['h2_cost'] / s['riccati_h2_cost']:.3g}x), {x_text}; acausal bound {s['acausal_h2_cost']:.5g}")
    else:
        print(f"  full-order H2 bound: {s.get('riccati_note')}")
    if s.get("sampled_h2_bound"):
        print(f"  sampled at {s['fs_hz']:g} Hz (ZOH, one-sample delay, full order, y1..y4): bound {s['sampled_h2_bound']:.5g} "
              f"(floor {s['sampled_h2_bound_floor']:.5g}); ours {s['h2_cost_over_sampled_bound']:.3g}x")
    elif "sampled_h2_bound_note" in s:
        print(f"  sampled bound: {s['sampled_h2_bound_note']}")
    hf = s["high_frequency_rule"]
    if hf["bound"]:
        print(f"  high-frequency rule, {hf['from_hz']:g}-{hf['to_hz']:g} Hz in 1/3-octave bands: closed / open loop at "
              f"most {hf['worst']['x']:.3f} (x), {hf['worst']['theta']:.3f} (theta), bound {hf['bound']:g}; the paper's "
              f"weight's cost {s['h2_cost_paper_weight']:.5g}")
    lf = s.get("low_frequency_rule")
    if lf:
        print(f"  low-frequency rule, {lf['from_hz']:g}-{lf['to_hz']:g} Hz in 1/3-octave bands: closed / open loop at "
              f"most {lf['worst']['x']:.3f} (x), {lf['worst']['theta']:.3f} (theta), bound {lf['bound']:g}")
    for path in s["written"]:
        print(f"  wrote {path}")
    return 0


def _cmd_bag_repair(args) -> int:
    from offline_opt.analysis.bag_repair import repair

    r = repair(args.bag, config=args.config, filters=args.filters, force=args.force)
    print(f"etiso bag repair: {r['bag']}: {r['messages']} messages kept, up to {r['last_log_time_s']:.3f} s "
          f"(stopped: {r['stopped_because']}); the damaged file is kept as {r['damaged_copy']}")
    for topic, n in sorted(r["per_topic"].items()):
        print(f"  {topic}: {n} messages")
    return 0


def _cmd_analyze(args) -> int:
    from offline_opt.analysis.analyze import analyze

    r = analyze(args.bag, args.out, filters=args.filters, config=args.config, force=args.force,
                discard_s=args.discard_s, basis=args.basis)
    w = r["welch"]
    print(f"etiso analyze: {r['bag']} ({r['config']}, fs {r['fs_hz']:g} Hz): Welch {w['nperseg']} samples "
          f"({w['segment_s']:g} s), {w['averages']} averages, first {w['discarded_s']:.1f} s left out ({w['discard']})")
    for loop, a in r["agreement"].items():
        print(f"  {loop}: measured vs predicted over {a['band_hz'][0]:.3g}-{a['band_hz'][1]:.3g} Hz "
              f"({len(a['bands'])} bands): median {a['median_db']:+.2f} dB, worst {a['worst_db']:+.2f} dB "
              f"(1-sigma {a['spread_1sigma_db']:.2f} dB)")
    for p in r["figures"] + [str(Path(args.out) / "asd.json"), str(Path(args.out) / "report.md")]:
        print(f"  wrote {p}")
    return 0


def _cmd_identify(args) -> int:
    from offline_opt.analysis.identify import identify

    r = identify(args.bags, args.out, config=args.config, channel=args.channel, band_hz=tuple(args.band),
                 min_coherence=args.min_coherence, segment_s=args.segment_s, settle_s=args.settle_s,
                 force=args.force)
    print(f"etiso identify: {len(r['bags'])} bag(s) of {r['config']} at {r['fs_hz']:g} Hz, loop "
          f"{'closed' if r['loop_closed'] else 'open'}, {', '.join(r['inputs'])} -> {r['output']}; "
          f"{r['bins_used']} bins of {r['band_hz'][0]:g}-{r['band_hz'][1]:g} Hz with coherence > {r['min_coherence']:g}")
    for b in r["bags"]:
        print(f"  {b['bag']}: {b['kind']} on {', '.join(b['excited'])}, {b['averages']} averages ({b['estimator']})")
    for name, v in r["fit"].items():
        print(f"  {name:<14} {v['value']:.6g}  +- {100 * v['relative_std']:.2g} %   configured {v['configured']:.6g} "
              f"(ratio {v['ratio']:.4f})")
    c, fz = r["response_vs_configured"], r["response_vs_fitted"]
    print(f"  response against the configured model: worst {c['worst_db']:.3f} dB, {c['worst_deg']:.2f} deg; "
          f"against the fit: {fz['worst_db']:.3f} dB, {fz['worst_deg']:.2f} deg (chi2/dof {r['chi2_reduced']:.3g})")
    for name in ("identify.json", "responses.npz", "identified.yaml"):
        print(f"  wrote {Path(args.out) / name}")
    for warning in r["warnings"]:
        print(f"etiso identify: warning: {warning}", file=sys.stderr)
    return 0


def _cmd_huddle(args) -> int:
    from offline_opt.analysis.huddle import huddle

    r = huddle(args.bag, args.out, config=args.config, segment_s=args.segment_s, band_hz=tuple(args.band),
               force=args.force)
    w = r["welch"]
    print(f"etiso huddle: {r['bag']} ({r['config']}): three {r['kind']} sensors, {r['duration_s']:.0f} s, Welch "
          f"{w['segment_s']:g} s segments, {w['averages']} averages; self-noise / model in 1/6-decade bands of "
          f"{r['bands_hz'][0]:g}-{r['bands_hz'][-1]:g} Hz")
    for channel, c in r["channels"].items():
        for inst in c["instruments"]:
            worst = "-" if inst["worst_db"] is None else f"{inst['worst_db']:.2f} dB"
            print(f"  {channel} ({c['source']}) {inst['topic']}: worst {worst}, "
                  f"{inst['bands_resolved']}/{len(r['bands_hz']) - 1} bands resolved")
        print(f"  wrote {Path(args.out) / c['noise_file']}")
    print(f"  wrote {Path(args.out) / 'huddle.json'}")
    return 0


def _cmd_redesign(args) -> int:
    from offline_opt.analysis.redesign import redesign

    r = redesign(args.bags, args.out, args.from_config, ground_bag=args.ground_bag, settle_s=args.settle_s,
                 huddle_segment_s=args.segment_s, force=args.force)
    print(f"etiso redesign: {r['from']} made again from {len(r['bags'])} bag(s)")
    for key, v in r["replaced"].items():
        shown = f"{v['value']:.6g} (was {v['was']:.6g})" if "value" in v else v["file"]
        print(f"  {key}: {shown}")
    out = Path(args.out)
    print(f"  wrote {out / 'redesign.yaml'} and {out / 'redesign.json'}")
    print(f"  next: etiso optimize {out / 'redesign.yaml'} --out {out / 'design'}")
    return 0


class _DefaultsShown(argparse.HelpFormatter):
    """Each option's default after its help line, unless it has none (None, a flag's False)."""

    def _get_help_string(self, action):
        text = action.help or ""
        default = action.default
        if action.option_strings and not (default is None or default is False or default in ("", argparse.SUPPRESS)) \
                and "%(default)" not in text:
            text += " (default: %(default)s)"
        return text


class _Parser(argparse.ArgumentParser):
    """The parser of every (sub-)command, plugins' included: sub-parsers take their parent's class."""

    def __init__(self, *args, **kwargs):
        kwargs.setdefault("formatter_class", _DefaultsShown)
        super().__init__(*args, **kwargs)


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="etiso", description="Einstein Telescope active seismic isolation tools")
    parser.add_argument("--debug", action="store_true", help="show the traceback of an unexpected error")
    sub = parser.add_subparsers(dest="command", required=True)

    m = sub.add_parser("models", help="physics and noise models, fits and the generalized plant")
    m.add_argument("config", help="omnisens, brs_t360, omnisens_chain, brs_t360_chain or a YAML path")
    m.add_argument("--json", action="store_true", help="print one JSON object")
    m.add_argument("--plot", metavar="DIR", help="write PNG figures into DIR")
    m.add_argument("--force", action="store_true", help="overwrite existing figures")
    m.set_defaults(func=_cmd_models)

    o = sub.add_parser("optimize", help="joint fixed-order synthesis of K_x, K_theta, H_x, H_theta; export")
    o.add_argument("config", help="omnisens, brs_t360, omnisens_chain, brs_t360_chain or a YAML path")
    o.add_argument("--starts", type=int, default=30, help="seeded starts of the multi-start; the best feasible one is exported")
    o.add_argument("--jobs", type=int, default=1, help=JOBS_HELP)
    o.add_argument("--scheduler", metavar="ADDRESS", help=SCHEDULER_HELP)
    o.add_argument("--seed", type=int, default=0, help=SEED_HELP)
    o.add_argument("--out", required=True, help="output folder")
    o.add_argument("--fs", type=float, default=1024.0, help="node rate for the discrete check and the SOS export")
    o.add_argument("--gamma", type=float, help="override the config's gamma_theta")
    o.add_argument("--force", action="store_true", help="overwrite an existing design in --out")
    o.add_argument("--quiet", action="store_true", help="no progress bar")
    o.add_argument("--start", metavar="START_JSON",
                   help="begin start 0 from this warm start (the start.json an earlier run wrote) and polish it")
    o.add_argument("--no-shipped-start", action="store_true",
                   help="start 0 from the nominal design, not the shipped configuration's warm start "
                        "(offline_opt/configs/starts/)")
    o.set_defaults(func=_cmd_optimize)

    w = _design_study(sub, "sweep", "order sweep: raise the filters' orders until the cost improves by less than 2 percent",
                      2, "seeded starts per trial", "the sweep's JSON (every trial, the chosen orders)", _cmd_sweep)
    w.add_argument("--tol", type=float, default=0.02, help="stop when no raise improves the cost by this fraction")
    _design_study(sub, "siso-mimo", "the theta loop designed alone (SISO) against the joint design (MIMO)",
                  4, "seeded starts of each design", "folder for siso_mimo.json and siso_mimo.png", _cmd_siso_mimo)

    g = sub.add_parser("ground-asd", help="percentile ground ASD from MiniSEED + response (hourly window PSDs, octave power means)")
    g.add_argument("mseed", help="MiniSEED file of a horizontal channel (e.g. obspy's IUANMO.seed)")
    g.add_argument("--response", required=True, help="StationXML, dataless SEED or RESP file")
    g.add_argument("--percentile", type=float, default=90.0, help="percentile over the hourly windows")
    g.add_argument("--channel", help="trace id (NET.STA.LOC.CHA) when the file has several")
    g.add_argument("--out", help="write the ASD as JSON here")
    g.add_argument("--force", action="store_true", help="overwrite --out")
    g.set_defaults(func=_cmd_ground_asd)

    b = sub.add_parser("bag", help="bag tools").add_subparsers(dest="bag_command", required=True)
    br = b.add_parser("repair", help="rebuild a crashed recorder's bag: MCAP index and metadata.yaml")
    br.add_argument("bag", help="the bag folder (holding the .mcap)")
    br.add_argument("--config", help="the run's configuration, for the analysis (lost with the crash)")
    br.add_argument("--filters", help="the run's filters.json, likewise")
    br.add_argument("--force", action="store_true", help="rebuild a bag that has its metadata.yaml")
    br.set_defaults(func=_cmd_bag_repair)

    a = sub.add_parser("analyze", help="ASDs of a recorded bag beside the model's prediction, the open loop and xi")
    a.add_argument("bag", help="the bag folder that etiso sim wrote")
    a.add_argument("--out", required=True, help="folder for asd.json, report.md and the PNGs")
    a.add_argument("--filters", help="filters.json (default: the one the run used, from the bag's metadata)")
    a.add_argument("--config", help="configuration (default: from the bag's metadata)")
    a.add_argument("--basis", choices=("displacement", "velocity", "acceleration"), default="displacement",
                   help="the noise budgets' units: m (rad), m/s or m/s^2 per sqrt(Hz)")
    a.add_argument("--discard-s", type=float, default=None,
                   help="start-up left out, s (default: the later of ten decay times of the slowest closed-loop mode above 10 mHz, at least 8 s, and the start-up's end measured on the platform motion)")
    a.add_argument("--force", action="store_true",
                   help="overwrite an existing analysis in --out; analyse with a --config or --filters other than the run's")
    a.set_defaults(func=_cmd_analyze)
    i = sub.add_parser("identify", help="the platform's response from bags with an excitation (etiso sim --excite), "
                                        "its parameters fitted; writes identified.yaml")
    i.add_argument("bags", nargs="+", metavar="BAG", help="bags that etiso sim --excite recorded (with the loop "
                                                         "closed, both actuators excited across them)")
    i.add_argument("--out", required=True, help="folder for identify.json, responses.npz and identified.yaml")
    i.add_argument("--config", help="the configuration the fit starts from (default: the bags' run's)")
    i.add_argument("--channel", choices=("hoqi", "platform"), default="hoqi",
                   help="the platform's motion as read: the HoQI (x - x_g, theta - theta_g, as a rig measures "
                        "it) or the graph's true inertial motion")
    i.add_argument("--band", type=float, nargs=2, default=(0.1, 100.0), metavar=("F_LO", "F_HI"),
                   help="the fit's band, Hz")
    i.add_argument("--min-coherence", type=float, default=0.9,
                   help="an element's bins whose equivalent coherence (from its random error) is below this are left out")
    i.add_argument("--segment-s", type=float, default=64.0,
                   help="white excitation: Welch's Hann segment, s (a sweep's segment is its period)")
    i.add_argument("--settle-s", type=float, metavar="S",
                   help="sweep: the start-up left out, rounded up to whole periods (default: 8 decay times of "
                        "the open platform's slowest mode; with the loop closed its modes are damped, and less "
                        "will do)")
    i.add_argument("--force", action="store_true", help="overwrite an identification in --out")
    i.set_defaults(func=_cmd_identify)
    h = sub.add_parser("huddle", help="each of three co-located sensors' self-noise (three-channel method) from a "
                                      "bag of etiso sim --huddle KIND, beside the configured model")
    h.add_argument("bag", help="a bag that etiso sim --huddle KIND recorded")
    h.add_argument("--out", required=True, help="folder for huddle.json and the noise_<source>.json files")
    h.add_argument("--config", help="the configuration whose models the noise is set beside (default: the run's)")
    h.add_argument("--segment-s", type=float, default=64.0, help="Welch's Hann segment, s (half overlapping)")
    h.add_argument("--band", type=float, nargs=2, default=(0.1, 100.0), metavar=("F_LO", "F_HI"),
                   help="the compared band, Hz")
    h.add_argument("--force", action="store_true", help="overwrite a huddle analysis in --out")
    h.set_defaults(func=_cmd_huddle)
    d = sub.add_parser("redesign", help="a configuration made from bags: the platform from excitations (identify), "
                                        "the sensors' noise from huddles; for etiso optimize")
    d.add_argument("bags", nargs="+", metavar="BAG", help="bags of etiso sim --excite and/or --huddle")
    d.add_argument("--from", dest="from_config", required=True, metavar="CONFIG",
                   help="the configuration the bags' runs started from: what is not measured stays as it says")
    d.add_argument("--out", required=True, help="folder for redesign.yaml, redesign.json and the analyses")
    d.add_argument("--ground-bag", metavar="BAG",
                   help="also take the ground's x from this bag (its platform motion minus the HoQI's reading)")
    d.add_argument("--settle-s", type=float, metavar="S", help="as etiso identify --settle-s")
    d.add_argument("--segment-s", type=float, default=64.0, help="as etiso huddle --segment-s")
    d.add_argument("--force", action="store_true", help="overwrite a redesign in --out")
    d.set_defaults(func=_cmd_redesign)
    for plugin in _command_plugins():
        plugin(sub)
    return parser


def _command_plugins():
    """Sub-commands that other packages register under the entry-point group ``etiso.commands`` (the node
    graph's ``sim``, ``replay`` and ``node``, from et_isolation_nodes): each is ``register(subparsers)``.
    This package never imports them by name, so the maths stays free of ROS."""
    from importlib.metadata import entry_points

    return [ep.load() for ep in sorted(entry_points(group="etiso.commands"), key=lambda ep: ep.name)]


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return args.func(args)
    except (ConfigError, FileExistsError) as exc:
        print(f"etiso {args.command}: error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        print(f"etiso {args.command}: interrupted", file=sys.stderr)
        return 130
    except Exception as exc:  # one line for the user; the traceback with --debug
        if args.debug:
            raise
        print(f"etiso {args.command}: failed: {type(exc).__name__}: {exc} (--debug for the traceback)",
              file=sys.stderr)
        return EXIT_FAILED


if __name__ == "__main__":
    sys.exit(main())
