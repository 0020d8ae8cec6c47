"""The main job (``make demo``): optimise both configurations, run each in the node graph, analyse, tabulate.

Steps, each through the ``etiso`` command a user would type:

1. ``etiso optimize`` OmniSens, then BRS-T360 (``--starts`` seeded starts on 2 jobs);
2. ``etiso sim`` both at once (lockstep, composed, ``--duration`` s of sim time at 1024 Hz), each
   recording a bag under ``bags/demo-<UTC time>/`` (a new folder: no bag is ever overwritten);
3. ``etiso analyze`` both bags;
4. a table: h2_cost, orders, RMS x and theta, the BRS-T360/OmniSens ratio of platform x over the
   microseism (0.1-0.5 Hz, measured and predicted), the measured-against-predicted agreement, and per
   band the RMS measured, predicted (graph and design plant), over xi and over the open loop; and the
   design-quality targets (``targets_table``).

Every run writes new folders, ``out/demo-<UTC time>/`` (designs, analyses, ``demo.md``) and
``bags/demo-<UTC time>/``: nothing from an earlier run is touched.
"""
from __future__ import annotations

import argparse
import datetime
import json
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

CONFIGS = ("omnisens", "brs_t360")
MICROSEISM_HZ = (0.1, 0.5)


def etiso() -> list[str]:
    exe = Path(sys.executable).with_name("etiso")
    return [str(exe)] if exe.exists() else [sys.executable, "-m", "offline_opt.cli"]


def optimise(cli, cfg: str, args, design: Path, attempts: int = 3) -> None:
    """etiso optimize; a rejected design (exit 3: no start met every constraint) is tried again with
    twice the starts, so the demo is not at the mercy of a few local optima.  Other failures stop it."""
    starts = args.starts
    for attempt in range(attempts):
        cmd = cli + ["optimize", cfg, "--starts", str(starts), "--jobs", str(args.jobs), "--seed",
                     str(args.seed + 1000 * attempt), "--fs", f"{args.fs:g}", "--out", str(design)]
        print("$ " + " ".join(cmd), flush=True)
        code = subprocess.run(cmd).returncode
        if code == 0:
            return
        if code != 3:
            raise SystemExit(f"demo: etiso optimize {cfg} failed (exit {code})")
        print(f"demo: {cfg}: no feasible design in {starts} starts; trying {2 * starts} with another seed", flush=True)
        starts *= 2
    raise SystemExit(f"demo: etiso optimize {cfg}: no feasible design after {attempts} attempts")


def run_parallel(cmds: dict[str, list[str]], env: dict[str, dict]) -> None:
    """Start every command, wait for all; stop the rest and fail if one fails."""
    procs = {}
    for name, cmd in cmds.items():
        print("$ " + " ".join(cmd) + " &", flush=True)
        procs[name] = subprocess.Popen(cmd, env=env.get(name))
    failed = []
    try:
        for name, proc in procs.items():
            if proc.wait() != 0:
                failed.append(f"{name} (exit {proc.returncode})")
    except KeyboardInterrupt:
        for proc in procs.values():
            proc.send_signal(2)
        for proc in procs.values():
            proc.wait()
        raise
    if failed:
        raise SystemExit(f"demo: failed: {', '.join(failed)}")


def comparison_figure(out: Path) -> Path:
    """Platform x of both configurations on one figure (the paper's Fig. 7): measured, predicted, open loop, xi."""
    from offline_opt.plotting import _pyplot, _save

    plt = _pyplot()
    fig, axes = plt.subplots(1, 2, figsize=(12, 4.8))
    for c, cfg in enumerate(CONFIGS):
        a = json.loads((out / cfg / "analysis" / "asd.json").read_text())
        f = np.array(a["freq_hz"])
        for ax, power, unit in ((axes[0], 2, "m/s^2"), (axes[1], 1, "m/s")):
            conv = (2 * np.pi * f) ** power
            color = f"C{c}"
            ax.loglog(f, np.array(a["x_open"]) * conv, color=color, alpha=0.35, lw=0.8, label=f"{cfg} open loop")
            ax.loglog(f, np.array(a["x_measured"]) * conv, color=color, lw=1.0, label=f"{cfg} measured (bag)")
            ax.loglog(f, np.array(a["x_predicted"]) * conv, color="k" if c == 0 else "0.45", ls="--", lw=0.8,
                      label=f"{cfg} predicted")
            ax.loglog(f, np.array(a["x_xi"]) * conv, color=color, ls=":", lw=1.2, label=f"{cfg} xi")
            ax.set_xlabel("frequency [Hz]")
            ax.set_ylabel(f"platform x ASD [{unit}/sqrt(Hz)]")
            ax.grid(True, which="both", alpha=0.3)
    axes[0].legend(fontsize=7, ncol=2)
    fig.suptitle("OmniSens against BRS-T360: platform x in the node graph (lockstep runs) and the model")
    fig.tight_layout()
    return _save(plt, fig, out / "omnisens_vs_brs_t360.png", False)


def table(out: Path) -> str:
    from offline_opt.models.spectra import band_rms_binned

    rows = {}
    for cfg in CONFIGS:
        s = json.loads((out / cfg / "design" / "summary.json").read_text())
        a = json.loads((out / cfg / "analysis" / "asd.json").read_text())
        rms = a["channels"]["/platform/motion"]
        rows[cfg] = {"summary": s, "asd": a, "rms_x": rms["x"]["rms"], "rms_theta": rms["theta"]["rms"]}
    ratio = {}
    for kind in ("measured", "predicted"):
        r = [band_rms_binned(rows[c]["asd"]["freq_hz"], rows[c]["asd"][f"x_{kind}"], *MICROSEISM_HZ) for c in CONFIGS]
        ratio[kind] = r[1] / r[0]
    lines = ["", "| | OmniSens | BRS-T360 |", "|---|---|---|"]

    def row(label, fmt):
        lines.append(f"| {label} | " + " | ".join(fmt(rows[c]) for c in CONFIGS) + " |")

    row("h2_cost (in band); / sampled_h2_bound", lambda r: f"{r['summary']['h2_cost']:.4g}; "
        + (f"{r['summary']['h2_cost_over_sampled_bound']:.3g}" if r["summary"].get("h2_cost_over_sampled_bound") else "-"))
    row("h2_cost with the paper's weight", lambda r: f"{r['summary'].get('h2_cost_paper_weight', float('nan')):.4g}")
    row("hinf_theta / gamma", lambda r: f"{r['summary']['hinf_theta']:.4g} / {r['summary']['gamma_theta']:g}")
    row("orders K_x, K_theta, H_x, H_theta",
        lambda r: ", ".join(str(r["summary"]["orders"][k]) for k in ("K_x", "K_theta", "H_x", "H_theta")))
    row("RMS x (m, Welch band)", lambda r: f"{r['rms_x']:.3e}")
    row("RMS theta (rad, Welch band)", lambda r: f"{r['rms_theta']:.3e}")
    for loop in ("x", "theta"):
        row(f"agreement {loop}: median / worst (dB)",
            lambda r, lp=loop: f"{r['asd']['agreement'][lp]['median_db']:+.2f} / {r['asd']['agreement'][lp]['worst_db']:+.2f}")
        row("  over (Hz)", lambda r, lp=loop: "{:.3g}-{:.3g}".format(*r["asd"]["agreement"][lp]["band_hz"]))
    lines.append("")
    xi = [rows[c]["asd"]["band_rms"]["x"]["0.1-0.5"]["xi"] for c in CONFIGS]
    lines.append(f"BRS-T360 / OmniSens platform x, RMS over {MICROSEISM_HZ[0]}-{MICROSEISM_HZ[1]} Hz: "
                 f"measured {ratio['measured']:.3g}, predicted {ratio['predicted']:.3g}; xi allows {xi[1] / xi[0]:.3g} "
                 f"(measured / xi's: {ratio['measured'] / (xi[1] / xi[0]):.3g})")
    lines += band_table(rows)
    lines += targets_table(rows)
    lines += ["", "Plots:"]
    for cfg in CONFIGS:
        lines += [f"  {p}" for p in rows[cfg]["asd"]["figures"]]
    return "\n".join(lines)


def band_table(rows: dict) -> list[str]:
    """Per band and loop: the bag's RMS, the graph's and the design plant's predictions, and the two ratios an
    isolation engineer reads, closed loop over xi and over the open loop (etiso analyze's band_rms)."""
    lines = ["", "Platform RMS per band (m, rad): measured in the bag; predicted by the sampled graph and by the design "
             "plant (summary.json); the ratios measured / xi and measured / open loop.", "",
             "| config | loop | band (Hz) | measured | graph | design plant | xi | / xi | / open loop |",
             "|---|---|---|---|---|---|---|---|---|"]
    for cfg in CONFIGS:
        b = rows[cfg]["asd"]["band_rms"]
        design = rows[cfg]["summary"].get("predicted_band_rms", {})
        for loop in ("x", "theta"):
            for name, v in b[loop].items():
                d = design.get(loop, {}).get(name)
                if v["from_hz"] > float(name.split("-")[0]):  # the Welch grid starts inside the band
                    name, d = f"{v['from_hz']:.3g}-{name.split('-')[1]}", None
                lines.append(f"| {cfg} | {loop} | {name} | {v['measured']:.3e} | {v['predicted']:.3e} | "
                             + (f"{d:.3e}" if d is not None else "-")
                             + f" | {v['xi']:.3e} | {v['measured_over_xi']:.3g} | {v['measured_over_open']:.3g} |")
    return lines


def high_bands_hz(fs: float) -> list[tuple[float, float]]:
    """The high-frequency rule's 1/3-octave bands from 10 Hz, up to 0.45 fs (the Welch estimate's top)."""
    from offline_opt.synthesis.objective import third_octave_bands

    return third_octave_bands(10.0, 0.45 * fs)


def _band_ratio(asd: dict, num: str, den: str, lo: float, hi: float) -> float:
    from offline_opt.models.spectra import band_rms_binned

    return band_rms_binned(asd["freq_hz"], asd[num], lo, hi) / band_rms_binned(asd["freq_hz"], asd[den], lo, hi)


def graph_band_rms(asd: dict) -> dict:
    """The sampled graph's platform RMS per band (PLATFORM_BANDS), integrated on a fine log grid as the design
    plant's prediction is: the two models compared over the same bands, free of the Welch grid's limits."""
    from offline_opt.models.configuration import load_configuration
    from offline_opt.models.spectra import PLATFORM_BANDS, band_rms_of
    from offline_opt.plant.sampled_graph import SampledGraph
    from offline_opt.runtime.filter_file import read_filter_file

    design = read_filter_file(asd["filters"], float(asd["fs_hz"]))
    graph = SampledGraph(load_configuration(asd["config"]), design.sos, float(asd["fs_hz"]), design.structure)
    return {loop: band_rms_of(lambda f, i=i: np.sqrt(graph.platform_psd(f)[i]), PLATFORM_BANDS)
            for i, loop in enumerate(("x", "theta"))}


def targets_table(rows: dict) -> list[str]:
    """The design-quality figures an isolation engineer checks first, per configuration.

    Prediction = platform: the sampled graph's band RMS against the design plant's (summary.json's
    predicted_band_rms), both integrated over the same bands, worst band below 1 Hz, as a factor >= 1 either
    way; the bag against the graph (etiso analyze's agreement, 1/6-decade bands from 0.2 Hz); the bag's
    microseism residual over xi and over the open loop; xi_log_ratio (summary.json); the bag's closed loop over
    the open loop above 10 Hz, worst band (the paper's finite-UGF rule: sensing noise must not be fed above the
    ground motion); the theta bound.
    """
    lines = ["", "Targets (prediction ratios as a factor >= 1 either way):", "",
             "| figure | " + " | ".join(CONFIGS) + " |", "|---|" + "---|" * len(CONFIGS)]
    cells: dict[str, list[str]] = {}

    def add(label, value):
        cells.setdefault(label, []).append(value)

    for cfg in CONFIGS:
        s, a = rows[cfg]["summary"], rows[cfg]["asd"]
        design, bands, graph = s.get("predicted_band_rms", {}), a["band_rms"], graph_band_rms(a)
        worst = (1.0, "")
        for loop in ("x", "theta"):
            for name in ("0.01-0.1", "0.1-0.5"):
                d = design.get(loop, {}).get(name)
                if d:
                    r = max(graph[loop][name] / d, d / graph[loop][name])
                    worst = max(worst, (r, f"{loop} {name} Hz"))
        add("graph / design prediction, bands below 1 Hz", "{:.4f} ({})".format(*worst) if worst[1] else "-")
        agree = max((abs(a["agreement"][loop]["worst_db"]), loop) for loop in ("x", "theta"))
        lo_hz = a["agreement"]["x"]["band_hz"][0]
        add(f"bag / graph, worst 1/6-decade band from {lo_hz:.2g} Hz", f"{10 ** (agree[0] / 20):.3g} ({agree[0]:.2f} dB, {agree[1]})")
        micro = bands["x"].get("0.1-0.5")
        add("x 0.1-0.5 Hz: bag / design prediction", f"{micro['measured'] / design['x']['0.1-0.5']:.3g}" if micro and design else "-")
        add("x 0.1-0.5 Hz / xi_x (bag)", f"{micro['measured_over_xi']:.3g}" if micro else "-")
        add("x 0.1-0.5 Hz / open loop (bag)", f"{micro['measured_over_open']:.3g}" if micro else "-")
        ratio = s.get("xi_log_ratio", {})
        add("xi_log_ratio x, theta (design plant)", ", ".join(f"{ratio[k]:.3g}" for k in ("x", "theta"))
            if ratio else "-")
        high = [(max(_band_ratio(a, f"{loop}_measured", f"{loop}_open", lo, hi) for loop in ("x", "theta")),
                 f"{lo:.3g}-{hi:.3g} Hz") for lo, hi in high_bands_hz(float(a["fs_hz"]))]
        add("closed / open loop above 10 Hz, worst 1/3-octave band (bag)", "{:.3g} ({})".format(*max(high)))
        hf = s.get("high_frequency_rule", {}).get("worst")
        add("the same on the design plant, x, theta", f"{hf['x']:.3g}, {hf['theta']:.3g}" if hf else "-")
        add("hinf_theta / gamma_theta", f"{s['hinf_theta']:.3g} / {s['gamma_theta']:g}"
            + (" (met)" if s["hinf_theta"] <= s["gamma_theta"] else " (NOT met)"))
    lines += [f"| {label} | " + " | ".join(values) + " |" for label, values in cells.items()]
    return lines


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--starts", type=int, default=4, help="seeded starts per configuration (etiso optimize)")
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--duration", type=float, default=600.0, help="sim time per run, s")
    ap.add_argument("--fs", type=float, default=1024.0)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", default="out", help="the run's folder demo-<UTC time> goes here")
    ap.add_argument("--bags", default="bags", help="the run's bag folder demo-<UTC time> goes here")
    args = ap.parse_args(argv)
    t0 = time.perf_counter()
    stamp = datetime.datetime.now(datetime.timezone.utc).strftime("%Y%m%dT%H%M%SZ")
    out = Path(args.out) / f"demo-{stamp}"
    bag_root = Path(args.bags) / f"demo-{stamp}"
    out.mkdir(parents=True, exist_ok=False)
    bag_root.mkdir(parents=True, exist_ok=False)
    cli = etiso()
    timings = {}

    t = time.perf_counter()
    for cfg in CONFIGS:
        optimise(cli, cfg, args, out / cfg / "design")
    timings["optimise"] = time.perf_counter() - t

    t = time.perf_counter()
    # No ROS_DOMAIN_ID (even the caller's): each run reserves a domain of its own (et_isolation_nodes.domain),
    # so the two runs never see each other, nor any other run on this machine.
    base_env = {k: v for k, v in os.environ.items() if k != "ROS_DOMAIN_ID"}
    envs = {cfg: dict(base_env, ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST") for cfg in CONFIGS}
    run_parallel({cfg: cli + ["sim", cfg, "--filters", str(out / cfg / "design" / "filters.json"),
                              "--duration", f"{args.duration:g}", "--fs", f"{args.fs:g}", "--seed", str(args.seed),
                              "--bag", str(bag_root / cfg), "--progress", "--progress-position", str(i)]
                  for i, cfg in enumerate(CONFIGS)}, envs)
    timings["simulate"] = time.perf_counter() - t

    t = time.perf_counter()
    run_parallel({cfg: cli + ["analyze", str(bag_root / cfg), "--out", str(out / cfg / "analysis")]
                  for cfg in CONFIGS}, {})
    timings["analyse"] = time.perf_counter() - t

    figure = comparison_figure(out)
    text = table(out) + f"\n  {figure}"
    total = time.perf_counter() - t0
    text += ("\n\nWall time: " + ", ".join(f"{k} {v:.0f} s" for k, v in timings.items())
             + f"; total {total:.0f} s ({total / 60:.1f} min)\nBags: {bag_root}\n")
    print(text)
    (out / "demo.md").write_text(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
