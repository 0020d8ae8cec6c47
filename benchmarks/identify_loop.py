"""Benchmark: from recordings back to a design, on the graph where the truth is known. One table.

Run:  .venv/bin/python benchmarks/identify_loop.py --config omnisens --filters DESIGN/filters.json --out DIR
                                                   [--duration 600] [--stiffer 1.1] [--starts 4] [--jobs 2]

The graph's platform is the configuration's made ``--stiffer`` (k_xx and k_zz), and the ``--filters``
(the design made for the configuration as it was) run on it.  Every step is the real command, in a
subprocess, two graph runs at a time:

1. ``etiso sim --excite force_x`` and ``--excite torque_y`` (periodic sweeps, the loop closed), and
   ``etiso sim --huddle KIND`` for each inertial sensor kind of the configuration (no excitation: this
   bag is also the old design's run on the new plant);
2. ``etiso identify`` on the two excitation bags: the fitted parameters against the graph's (the
   stiffer ones), the response against the graph's platform model where the coherence is above 0.9
   (and 0.99);
3. ``etiso huddle`` on each huddle bag: each instrument's self-noise against the configured model, the
   worst 1/6-decade band of 0.1-100 Hz;
4. ``etiso redesign`` on all of them, ``etiso optimize`` on its configuration (start 0 from the old
   design's ``start.json`` beside ``--filters``, when it is there), ``etiso sim`` of the new
   design on the same plant, and ``etiso analyze`` of both designs' bags: x over 0.1-0.5 Hz against
   the new plant's xi_x.

The CPU model and core count are printed first; so is each command's wall time.
"""
from __future__ import annotations

import argparse
import json
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
from offline_opt.runtime.machine import machine_line  # noqa: E402

ETISO = str(ROOT / ".venv" / "bin" / "etiso")
HUDDLES = {"omnisens": ("omnisens",), "brs_t360": ("t360", "brs")}


def run(cmd: list[str], log: Path) -> float:
    t0 = time.perf_counter()
    with open(log, "w") as f:
        proc = subprocess.run(cmd, stdout=f, stderr=subprocess.STDOUT)
    if proc.returncode != 0:
        sys.exit(f"failed ({proc.returncode}): {' '.join(cmd)}\n" + log.read_text()[-3000:])
    return time.perf_counter() - t0


def run_pairs(cmds: list[tuple[list[str], Path]]) -> float:
    """Two at a time (two cores); the wall time of all."""
    t0 = time.perf_counter()
    for i in range(0, len(cmds), 2):
        procs = []
        for cmd, log in cmds[i:i + 2]:
            procs.append((cmd, log, subprocess.Popen(cmd, stdout=open(log, "w"), stderr=subprocess.STDOUT)))
        for cmd, log, p in procs:
            if p.wait() != 0:
                sys.exit(f"failed ({p.returncode}): {' '.join(cmd)}\n" + log.read_text()[-3000:])
    return time.perf_counter() - t0


def stiffer_config(config: str, factor: float, out: Path) -> Path:
    import yaml

    from offline_opt.models.configuration import resolve_config_path

    data = yaml.safe_load(resolve_config_path(config).read_text())
    for key in ("k_xx", "k_zz"):
        data["isi"][key] = float(data["isi"][key]) * factor
        data["isi"]["sources"][key] = f"assumed: the configuration's, times {factor:g} (benchmarks/identify_loop.py)"
    path = out / "graph_plant.yaml"
    path.write_text(yaml.safe_dump(data, sort_keys=False, width=10_000))
    return path


def response_vs_truth(ident_dir: Path, truth) -> dict:
    from offline_opt.analysis.platform_fit import ACTUATORS, sampled_actuator_response, response_error

    z = np.load(ident_dir / "responses.npz")
    summary = json.loads((ident_dir / "identify.json").read_text())
    f, plant = z["f_hz"], z["plant"]
    inputs = tuple(ACTUATORS.index(c) for c in summary["inputs"])
    model = sampled_actuator_response(truth, summary["fs_hz"], f, inputs)
    coherence = z["element_coherence"]  # each element's equivalent coherence (identify.py)
    band = (f >= 0.1) & (f <= 100.0)
    out = {}
    for floor in (0.9, 0.99):
        use = band[:, None, None] & (coherence > floor)
        diag = np.zeros_like(use)
        for b, k in enumerate(inputs):
            diag[:, k, b] = use[:, k, b]
        ratio = plant[use] / model[use]
        out[floor] = {"all": response_error(plant, model, use), "diagonal": response_error(plant, model, diag),
                      "bins": int(use.sum()), "median_db": float(np.median(np.abs(20 * np.log10(np.abs(ratio))))),
                      "median_deg": float(np.median(np.abs(np.degrees(np.angle(ratio)))))}
    return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--config", required=True, choices=("omnisens", "brs_t360"))
    ap.add_argument("--filters", required=True, help="the design made for the configuration as it is")
    ap.add_argument("--out", required=True, help="a folder that does not exist yet")
    ap.add_argument("--duration", type=float, default=600.0, help="each graph run, sim-s")
    ap.add_argument("--stiffer", type=float, default=1.1, help="the graph's k_xx and k_zz over the configuration's")
    ap.add_argument("--period", type=float, default=32.0,
                    help="the sweeps' period, s (32: 10 averages in 600 s after the open platform's start-up)")
    ap.add_argument("--starts", type=int, default=4)
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--reuse-bags", metavar="DIR",
                    help="take the excitation and huddle bags from an earlier run's --out (same --config and --stiffer)")
    args = ap.parse_args()
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=False)
    print(machine_line())
    from offline_opt.models.configuration import load_configuration

    plant_yaml = stiffer_config(args.config, args.stiffer, out)
    if args.reuse_bags:  # the same plant, the same bags: only the analyses and the redesign run again
        for item in Path(args.reuse_bags).iterdir():
            if item.name.startswith(("excite_", "huddle_")) and item.is_dir() and (item / "metadata.yaml").exists():
                (out / item.name).symlink_to(item.resolve())
    truth = load_configuration(str(plant_yaml))
    sim = [ETISO, "sim", str(plant_yaml), "--filters", str(args.filters), "--duration", str(args.duration)]
    bags = {ch: out / f"excite_{ch}" for ch in ("force_x", "torque_y")}
    huddle_bags = {k: out / f"huddle_{k}" for k in HUDDLES[args.config]}
    cmds = [(sim + ["--bag", str(b), "--excite", ch, "--excite-kind", "sweep", "--excite-period", str(args.period)],
             out / f"sim_excite_{ch}.log") for ch, b in bags.items()]
    cmds += [(sim + ["--bag", str(b), "--huddle", k], out / f"sim_huddle_{k}.log") for k, b in huddle_bags.items()]
    cmds = [(cmd, log) for cmd, log in cmds if not Path(cmd[cmd.index("--bag") + 1]).exists()]
    wall = run_pairs(cmds)
    print(f"graph runs: {len(cmds)} of {args.duration:g} sim-s in {wall:.0f} s"
          + (f" (the others from {args.reuse_bags})" if args.reuse_bags else ""))

    ident = out / "identify"
    wall = run([ETISO, "identify", *map(str, bags.values()), "--config", args.config, "--out", str(ident)],
               out / "identify.log")
    summary = json.loads((ident / "identify.json").read_text())
    print(f"\nidentify ({wall:.1f} s): {summary['bins_used']} bins, loop "
          f"{'closed' if summary['loop_closed'] else 'open'}")
    print(f"  {'parameter':<14} {'fitted':>12} {'graph':>12} {'error':>9} {'1-sigma':>9}")
    worst_param = 0.0
    for name, v in summary["fit"].items():
        true = getattr(truth.isi, name)
        err = v["value"] / true - 1
        worst_param = max(worst_param, abs(err)) if name != "damping_ratio" else worst_param
        print(f"  {name:<14} {v['value']:>12.6g} {true:>12.6g} {100 * err:>8.4f}% {100 * v['relative_std']:>8.2g}%")
    resp = response_vs_truth(ident, truth.isi)
    for floor, r in resp.items():
        print(f"  response vs the graph's platform, coherence > {floor:g} ({r['bins']} element-bins): "
              f"worst {r['all'][0]:.3f} dB, {r['all'][1]:.2f} deg (median {r['median_db']:.3f} dB, "
              f"{r['median_deg']:.2f} deg); the diagonal's worst {r['diagonal'][0]:.3f} dB, {r['diagonal'][1]:.2f} deg")

    worst_huddle = {}
    for k, b in huddle_bags.items():
        hd = out / f"huddle_{k}_analysis"
        wall = run([ETISO, "huddle", str(b), "--config", args.config, "--out", str(hd)], out / f"huddle_{k}.log")
        h = json.loads((hd / "huddle.json").read_text())
        for channel, c in h["channels"].items():
            worst = [i["worst_db"] for i in c["instruments"]]
            resolved = [i["bands_resolved"] for i in c["instruments"]]
            worst_huddle[f"{k} {channel}"] = max(w for w in worst if w is not None)
            print(f"huddle {k} {channel} ({wall:.1f} s): worst 1/6-decade band {', '.join(f'{w:.2f}' for w in worst)} "
                  f"dB; bands resolved {resolved} of {len(h['bands_hz']) - 1}")

    red = out / "redesign"
    run([ETISO, "redesign", *map(str, bags.values()), *map(str, huddle_bags.values()), "--from", args.config,
         "--out", str(red)], out / "redesign.log")
    design = out / "design_new"
    start = Path(args.filters).with_name("start.json")  # the old design, start 0 of the new search
    wall = run([ETISO, "optimize", str(red / "redesign.yaml"), "--starts", str(args.starts), "--jobs",
                str(args.jobs), "--out", str(design), "--quiet"] + (["--start", str(start)] if start.exists() else []),
               out / "optimize.log")
    print(f"\noptimize on the redesign's configuration: {wall:.0f} s")
    new_bag = out / "verify_new"
    run(sim[:-4] + ["--filters", str(design / "filters.json"), "--duration", str(args.duration), "--bag",
                    str(new_bag), "--force"], out / "sim_verify_new.log")
    ratios = {}
    first_huddle = next(iter(huddle_bags.values()))
    for label, bag, filters in (("old design", first_huddle, args.filters),
                                ("redesign", new_bag, design / "filters.json")):
        a = out / f"analysis_{label.replace(' ', '_')}"
        # the same start-up left out of both (60 s): the analysis' own rule follows each design's slowest mode
        run([ETISO, "analyze", str(bag), "--out", str(a), "--config", str(plant_yaml), "--filters", str(filters),
             "--discard-s", "60", "--force"], out / f"analyze_{label.replace(' ', '_')}.log")
        r = json.loads((a / "asd.json").read_text())
        ratios[label] = r["band_rms"]["x"]["0.1-0.5"]["measured_over_xi"]
    print(f"x over 0.1-0.5 Hz / the new plant's xi_x: old design {ratios['old design']:.3f}, "
          f"redesign {ratios['redesign']:.3f}")
    print("\n| figure | goal | measured |\n|---|---|---|")
    print(f"| k_xx, k_zz, m_u, J_yy against the graph's | within 2 % | worst {100 * worst_param:.4f} % |")
    r9 = resp[0.9]
    r99 = resp[0.99]
    print(f"| response against the graph's platform, 0.1-100 Hz, coherence > 0.9 | <= 0.5 dB, <= 3 deg | "
          f"worst {r9['all'][0]:.3f} dB, {r9['all'][1]:.2f} deg (median {r9['median_db']:.3f} dB, "
          f"{r9['median_deg']:.2f} deg; the diagonal's worst {r9['diagonal'][0]:.3f} dB, {r9['diagonal'][1]:.2f} deg; "
          f"coherence > 0.99: worst {r99['all'][0]:.3f} dB, {r99['all'][1]:.2f} deg) |")
    print(f"| huddle self-noise against the model, 1/6-decade bands, 0.1-100 Hz | <= 1 dB | "
          + ", ".join(f"{k} {v:.2f} dB" for k, v in worst_huddle.items()) + " |")
    print(f"| redesign's x 0.1-0.5 Hz / new xi_x, against the old design's | no worse, closer to 1 | "
          f"{ratios['redesign']:.3f} against {ratios['old design']:.3f} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
