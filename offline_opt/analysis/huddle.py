"""``etiso huddle``: each of three co-located sensors' self-noise from a bag, beside the configured model.

A bag that ``etiso sim --huddle KIND`` recorded holds three KIND sensors side by side on the platform
(/huddle/KIND_0..2), each with its own noise.  For every channel of the kind, the three-channel method
(:mod:`.three_channel`) gives each one's self-noise PSD; the configured model is the graph's source that
the emulator draws that noise from (:mod:`offline_opt.models.sources`).  They are compared in 1/6-decade
bands: the band's mean measured PSD over its mean model PSD, in dB of ASD, where the band is resolved
(its mean's standard error at most a quarter of it); how many are is reported.

Written into ``out``: ``huddle.json`` (every band of every instrument, the worst, the estimator) and, per
channel, ``noise_<source>.json``: the three instruments' mean self-noise ASD on the 1/12-decade bands
where that mean is resolved (:func:`band_means`), the file that a configuration's ``sensors.noise_files.<source>`` can name
(:func:`offline_opt.models.noise_files.read_noise_file`).

Examples
--------
Run from a shell, on a bag that ``etiso sim --huddle t360`` recorded::

    etiso huddle bags/huddle_t360 --out out/huddle_t360
"""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from offline_opt.config import ConfigError

#: KIND -> ((channel, the graph's noise source of that channel), ...)
CHANNELS = {"hoqi": (("x", "hoqi_x"), ("theta", "hoqi_theta")),
            "omnisens": (("x", "inertial_x"), ("theta", "inertial_theta")),
            "t360": (("x", "inertial_x"),), "brs": (("theta", "inertial_theta"),)}
UNITS = {"x": "m", "theta": "rad"}
SIZE = 3
PREWHITEN = 2  #: the cross spectra of the second differences, as the analysis' (three_channel.self_noise_psd)


def band_edges(lo: float, hi: float, per_decade: int) -> np.ndarray:
    return 10 ** np.arange(np.log10(lo), np.log10(hi) + 1e-9, 1.0 / per_decade)


#: A band is resolved when its mean's standard error is below this share of the mean (about +-0.5 dB of ASD)
RESOLVED_SHARE = 0.25
#: Hann windows' equivalent noise bandwidth in bins: neighbouring bins are this correlated
HANN_BINS = 1.5
MIN_BINS = 3


def band_means(f, psd, edges, resolved_share: float = RESOLVED_SHARE, min_bins: int = MIN_BINS):
    """The mean of ``psd`` over the bins of each band [edges[i], edges[i+1]), NaN where it is not resolved:
    fewer than ``min_bins`` bins (a scatter cannot be judged from fewer), or a mean whose standard error (the
    bins' scatter over sqrt(bins / 1.5), Hann's neighbours being correlated) is above ``resolved_share`` of
    it.  A three-channel estimate far below the common signal scatters about its value by more than the
    value: such a band says nothing, and is not written."""
    out = np.full(len(edges) - 1, np.nan)
    for i, (lo, hi) in enumerate(zip(edges[:-1], edges[1:])):
        values = psd[(f >= lo) & (f < hi)]
        if values.size < min_bins:
            continue
        m = float(np.mean(values))
        stderr = float(np.std(values)) / np.sqrt(max(1.0, values.size / HANN_BINS))
        if m > 0 and stderr <= resolved_share * m:
            out[i] = m
    return out


def huddle(bag, out, config: str | None = None, segment_s: float = 64.0, band_hz=(0.1, 100.0),
           force: bool = False) -> dict:
    """Estimate, compare and write (see the module's docstring); the summary (huddle.json's content)."""
    from offline_opt.atomic import write_text_atomic
    from offline_opt.models.configuration import load_configuration
    from offline_opt.models.noise_models import NoiseModels
    from offline_opt.models.sources import source

    from .analyze import run_metadata
    from .bag_io import bag_info
    from .identify import read_sample_topics
    from .three_channel import self_noise_psd

    bag, out = Path(bag), Path(out)
    if (out / "huddle.json").exists() and not force:
        raise FileExistsError(f"{out}: a huddle analysis is already there (pass --force to overwrite)")
    if not 0 < band_hz[0] < band_hz[1]:
        raise ConfigError(f"--band: expected 0 < F_LO < F_HI, got {band_hz[0]:g} {band_hz[1]:g}")
    info = bag_info(bag)
    run = json.loads(run_metadata(bag).get("et_isolation.run", "{}") or "{}")
    kind = run.get("huddle")
    present = sorted(t for t in info["topics"] if t.startswith("/huddle/"))
    if not kind:
        raise ConfigError(f"{bag}: this run has no huddle (no /huddle/ topics): record one with "
                          f"etiso sim --huddle KIND")
    topics = [f"/huddle/{kind}_{i}" for i in range(SIZE)]
    if len([t for t in topics if t in present]) < SIZE:
        raise ConfigError(f"{bag}: the three-channel method needs three {kind} sensors; the bag has "
                          f"{len(present)} ({', '.join(present) or 'none'})")
    fs = float(run["fs_hz"])
    cfg = load_configuration(config or run["config"])
    data = read_sample_topics(str(bag), {"topics": {t: info["topics"][t] for t in topics}})
    nperseg = int(round(segment_s * fs))
    n = min(v.size for v in data.values())
    if n < 2 * nperseg:
        raise ConfigError(f"{bag}: {n / fs:.0f} s hold fewer than two segments of {segment_s:g} s")
    models = NoiseModels(cfg)
    edges = band_edges(band_hz[0], band_hz[1], 6)
    fine = band_edges(band_hz[0], band_hz[1], 12)
    summary = {"bag": str(bag), "config": cfg.name, "kind": kind, "fs_hz": fs, "duration_s": n / fs,
               "method": "three-channel (Sleeman et al. 2006): N_i = P_ii - P_ji P_ik / P_jk",
               "welch": {"window": "hann", "nperseg": nperseg, "segment_s": segment_s, "overlap": 0.5,
                         "prewhiten": f"difference of order {PREWHITEN}, undone after",
                         "averages": (n - nperseg) // (nperseg // 2) + 1},
               "bands_hz": edges.tolist(), "channels": {}}
    files = {}
    for channel, src in CHANNELS[kind]:
        series = [data[f"{t}:{channel}"][:n] for t in topics]
        f, noise = self_noise_psd(series, fs, nperseg, prewhiten=PREWHITEN)
        model_psd = np.asarray(source(src).asd(models, np.maximum(f, 1e-6)), float) ** 2
        model_bands = band_means(f, model_psd, edges, resolved_share=np.inf, min_bins=1)  # a model needs no judging
        per = []
        for i, est in enumerate(noise):
            ratio_db = 10 * np.log10(band_means(f, est, edges) / model_bands)
            per.append({"topic": topics[i], "ratio_db": [None if not np.isfinite(v) else float(v) for v in ratio_db],
                        "worst_db": float(np.nanmax(np.abs(ratio_db))) if np.any(np.isfinite(ratio_db)) else None,
                        "bands_resolved": int(np.count_nonzero(np.isfinite(ratio_db)))})
        mean_psd = np.mean(noise, axis=0)
        table = band_means(f, mean_psd, fine)
        centres = np.sqrt(fine[:-1] * fine[1:])
        keep = np.isfinite(table)
        files[src] = {"freq_hz": centres[keep].tolist(), "asd": np.sqrt(table[keep]).tolist(),
                      "unit": f"{UNITS[channel]}/rtHz", "source": f"etiso huddle of {bag.name}: the mean of "
                      f"{', '.join(topics)} ({channel}) by the three-channel method, {n / fs:.0f} s, "
                      f"1/12-decade band means"}
        summary["channels"][channel] = {"source": src, "instruments": per,
                                        "worst_db": max((p["worst_db"] for p in per if p["worst_db"] is not None),
                                                        default=None),
                                        "noise_file": f"noise_{src}.json"}
    out.mkdir(parents=True, exist_ok=True)
    for src, doc in files.items():
        write_text_atomic(out / f"noise_{src}.json", json.dumps(doc, indent=1) + "\n", overwrite=force)
    write_text_atomic(out / "huddle.json", json.dumps(summary, indent=1) + "\n", overwrite=force)
    return summary
