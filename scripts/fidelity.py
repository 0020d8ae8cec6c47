"""How the paper's headline depends on the noise inputs (docs/fidelity.md).

The headline: OmniSens isolates the platform >= 100x better than BRS-T360 in the microseism.  The best any
controller can do is xi, the acausal optimum of the noise inputs, so the ratio of the two configurations'
xi_x, RMS over 0.1-0.5 Hz, is what the inputs allow; no design can beat it.  This prints that ratio with the
shipped inputs and with one input scaled at a time (the table of docs/fidelity.md), for the paper's
structure (the ISI's diagonal) and the shipped one (the coupled ISI with tilt subtraction), and draws
every term of xi for both configurations.

Usage::

    python scripts/fidelity.py --out out

writes ``out/fidelity-<UTC time>/fidelity.md`` and ``xi_terms.png`` (a new folder every run).
"""
from __future__ import annotations

import argparse
import dataclasses
import datetime
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

MICROSEISM_HZ = (0.1, 0.5)
PAPER = {"design_plant": "diagonal", "tilt_subtraction": False, "actuator_decoupling": False}


def scaled_models(cfg, ground=1.0, hoqi=1.0, t360=1.0):
    """NoiseModels with the ground, the HoQI readout (OmniSens' and the BRS' readout too, and the displacement
    sensors') or the T360's self-noise scaled in amplitude."""
    from offline_opt.models.noise_models import NoiseModels

    class Scaled(NoiseModels):
        def ground(self, loop, f_hz):
            return ground * super().ground(loop, f_hz)

        def hoqi(self, f_hz):
            return hoqi * super().hoqi(f_hz)

        def inertial_noise(self, loop, f_hz):
            k = t360 if (loop == "x" and self.cfg.sensors.kind == "brs_t360") else 1.0
            return k * super().inertial_noise(loop, f_hz)

    return Scaled(cfg)


def configurations(brs_q=1.0, brs_arm=1.0):
    from offline_opt.models.configuration import load_configuration

    omni, brs = load_configuration("omnisens"), load_configuration("brs_t360")
    b = brs.sensors.brs
    brs = dataclasses.replace(brs, sensors=dataclasses.replace(
        brs.sensors, brs=dataclasses.replace(b, mode_q=b.mode_q * brs_q, arm_m=b.arm_m * brs_arm)))
    return omni, brs


def with_structure(cfg, options):
    return dataclasses.replace(cfg, synthesis=dataclasses.replace(cfg.synthesis, **options))


def xi_rms(models, coupled: bool) -> float:
    from offline_opt.models.spectra import band_rms_of

    return band_rms_of(lambda f: models.xi("x", f, coupled=coupled, weighted=False), {"m": MICROSEISM_HZ})["m"]


def ratio(brs_q=1.0, brs_arm=1.0, ground=1.0, hoqi=1.0, t360=1.0) -> dict:
    """BRS-T360 / OmniSens xi_x RMS over the microseism: the paper's structure and the shipped one."""
    omni, brs = configurations(brs_q, brs_arm)
    out = {}
    for kind, options in (("paper", PAPER), ("shipped", {})):
        o, b = (scaled_models(with_structure(c, options), ground, hoqi, t360) for c in (omni, brs))
        coupled = kind == "shipped"
        out[kind] = xi_rms(b, coupled) / xi_rms(o, coupled)
    return out


ROWS = [
    ("shipped inputs", {}),
    ("BRS readout / 3 (arm x 3)", {"brs_arm": 3.0}),
    ("BRS readout x 3 (arm / 3)", {"brs_arm": 1 / 3}),
    ("BRS thermal / 3 (Q x 9)", {"brs_q": 9.0}),
    ("BRS thermal x 3 (Q / 9)", {"brs_q": 1 / 9}),
    ("HoQI readout / 3", {"hoqi": 1 / 3}),
    ("HoQI readout x 3", {"hoqi": 3.0}),
    ("T360 self-noise x 0.5", {"t360": 0.5}),
    ("T360 self-noise x 2", {"t360": 2.0}),
    ("T360 self-noise x 3", {"t360": 3.0}),
    ("T360 self-noise x 4", {"t360": 4.0}),
    ("ground / 3", {"ground": 1 / 3}),
    ("ground x 3", {"ground": 3.0}),
]


def xi_figure(path: Path) -> Path:
    """Every term of xi for both configurations: the three sources of each loop (coupled: the platform's
    open-loop motion from both ground inputs; the displacement sensor's ground and readout; the inertial
    sensor with, for x, the tilt it carries) and xi, coupled (shipped structure) and the paper's."""
    from offline_opt.plotting import _pyplot, _save

    plt = _pyplot()
    f = np.logspace(-2, 2, 600)
    fig, axes = plt.subplots(2, 2, figsize=(12, 8.5), sharex=True)
    for row, cfg in enumerate(configurations()):
        for col, loop in enumerate(("x", "theta")):
            ax = axes[row, col]
            shipped = scaled_models(cfg)
            paper = scaled_models(with_structure(cfg, PAPER))
            for src, color, label in (("dist", "C0", "dist: platform open loop"),
                                      ("disp", "C1", "disp: ground + HoQI readout"),
                                      ("sens", "C2", "sens: inertial sensor" + (" + T x tilt" if loop == "x" else ""))):
                ax.loglog(f, shipped.asd(loop, src, f, coupled=True, weighted=False), color=color, label=label)
                ax.loglog(f, paper.asd(loop, src, f, coupled=False, weighted=False), color=color, ls=":", lw=0.9)
            ax.loglog(f, shipped.xi(loop, f, coupled=True, weighted=False), "k", lw=2, label="xi (coupled, shipped)")
            ax.loglog(f, paper.xi(loop, f, coupled=False, weighted=False), "k", ls=":", lw=1.5,
                      label="xi (paper's diagonal; dotted: its terms)")
            ax.axvspan(*MICROSEISM_HZ, color="0.93", zorder=0)
            ax.set_title(f"{cfg.name}: {loop}")
            ax.set_ylabel("ASD [m/√Hz]" if loop == "x" else "ASD [rad/√Hz]")
            ax.grid(True, which="both", alpha=0.3)
            if row == 1:
                ax.set_xlabel("frequency [Hz]")
    axes[0, 0].legend(fontsize=7)
    fig.suptitle("The terms of xi (physical, no design weight); shaded: the microseism, 0.1-0.5 Hz")
    return _save(plt, fig, path, False)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="out")
    args = ap.parse_args(argv)
    stamp = datetime.datetime.now(datetime.timezone.utc).strftime("%Y%m%dT%H%M%SZ")
    out = Path(args.out) / f"fidelity-{stamp}"
    out.mkdir(parents=True, exist_ok=False)
    lines = ["BRS-T360 / OmniSens, xi_x RMS over 0.1-0.5 Hz (the best any design can do; "
             "`python scripts/fidelity.py`):", "",
             "| inputs | paper's structure (diagonal ISI) | shipped (coupled ISI, tilt subtraction) |", "|---|---|---|"]
    for label, kw in ROWS:
        r = ratio(**kw)
        lines.append(f"| {label} | {r['paper']:.3g} | {r['shipped']:.3g} |")
        print(lines[-1], flush=True)
    figure = xi_figure(out / "xi_terms.png")
    text = "\n".join(lines) + f"\n\n![xi terms]({figure.name})\n"
    (out / "fidelity.md").write_text(text)
    print(text)
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
