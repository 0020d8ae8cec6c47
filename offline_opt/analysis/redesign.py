"""``etiso redesign``: a configuration made from what the bags measured, ready for ``etiso optimize``.

The loop a rig's engineer runs: record (``etiso sim --excite``, ``--huddle``) -> identify -> huddle ->
redesign -> optimize -> verify.  Given bags and the configuration they started from (``--from``):

* the bags with an excitation give the platform (:func:`offline_opt.analysis.identify.identify`, into
  ``out/identify``): the ISI's fitted k_xx, k_zz, m_u, J_yy and damping replace the configured ones;
* each bag of a huddle test gives its kind's self-noise (:func:`offline_opt.analysis.huddle.huddle`, into
  ``out/huddle_<kind>``): ``sensors.noise_files`` names the measured files in place of the models;
* ``ground_bag`` (optional): the ground's x from that bag, as the platform's motion minus the HoQI's
  reading of it (x - (x - x_g)), one-sided Welch ASD, as an ``asd_file``; the tilt follows it through the
  configuration's Rayleigh speeds (a site's own, for a site).

Everything else is the ``--from`` configuration's.  Written: ``out/redesign.yaml`` (each replaced value
with a ``checked:`` source naming its bag) and ``out/redesign.json`` (what came from where).

Examples
--------
Run from a shell::

    etiso redesign bags/fx bags/ty bags/huddle --from omnisens --out out/redesign
    etiso optimize out/redesign/redesign.yaml --out out/redesign/design
"""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from offline_opt.config import ConfigError

GROUND_SEGMENT_S = 64.0


def _kind_of(bag) -> str:
    from .analyze import run_metadata

    run = json.loads(run_metadata(bag).get("et_isolation.run", "{}") or "{}")
    if run.get("excitation"):
        return "excitation"
    if run.get("huddle"):
        return "huddle"
    return "quiet"


def ground_asd_from_bag(bag, segment_s: float = GROUND_SEGMENT_S) -> dict:
    """The ground's x ASD that the bag's platform and HoQI channels give: x - (x - x_g - n_hoqi)."""
    import scipy.signal

    from .analyze import run_metadata
    from .bag_io import bag_info
    from .identify import read_sample_topics

    info = bag_info(bag)
    for topic in ("/platform/motion", "/sensors/hoqi"):
        if topic not in info["topics"]:
            raise ConfigError(f"{bag}: no {topic} in the bag, which the ground's estimate needs")
    run = json.loads(run_metadata(bag).get("et_isolation.run", "{}") or "{}")
    fs = float(run["fs_hz"])
    ch = read_sample_topics(str(bag), {"topics": {t: info["topics"][t] for t in ("/platform/motion", "/sensors/hoqi")}})
    n = min(ch["/platform/motion:x"].size, ch["/sensors/hoqi:x"].size)
    ground = ch["/platform/motion:x"][:n] - ch["/sensors/hoqi:x"][:n]
    nperseg = int(round(segment_s * fs))
    if n < 2 * nperseg:
        raise ConfigError(f"{bag}: {n / fs:.0f} s hold fewer than two segments of {segment_s:g} s for the ground")
    f, psd = scipy.signal.welch(ground, fs=fs, window="hann", nperseg=nperseg, noverlap=nperseg // 2)
    keep = f > 0
    return {"freq_hz": f[keep].tolist(), "displacement_asd": np.sqrt(psd[keep]).tolist(),
            "source": f"etiso redesign: x - (x - x_g) of {Path(bag).name} (/platform/motion minus /sensors/hoqi), "
                      f"Welch, Hann {segment_s:g} s, half overlapping, {n / fs:.0f} s"}


def redesign(bags, out, from_config: str, ground_bag: str | None = None, settle_s: float | None = None,
             huddle_segment_s: float = 64.0, force: bool = False) -> dict:
    """Identify, huddle and write the new configuration (see the module's docstring); redesign.json's content."""
    import yaml

    from offline_opt.atomic import write_text_atomic
    from offline_opt.config import read_yaml
    from offline_opt.models.configuration import load_configuration

    from .huddle import huddle
    from .identify import identify

    out = Path(out)
    if (out / "redesign.yaml").exists() and not force:
        raise FileExistsError(f"{out}: a redesign is already there (pass --force to overwrite)")
    cfg = load_configuration(from_config)
    kinds = {str(b): _kind_of(b) for b in bags}
    excited = [b for b, k in kinds.items() if k == "excitation"]
    huddles = [b for b, k in kinds.items() if k == "huddle"]
    quiet = [b for b, k in kinds.items() if k == "quiet"]
    if quiet:
        raise ConfigError(f"{', '.join(quiet)}: neither an excitation nor a huddle in the bag: nothing to measure "
                          f"from it (name a quiet bag with --ground-bag)")
    if not excited and not huddles and ground_bag is None:
        raise ConfigError("no bag to measure from")
    data = read_yaml(cfg.path)
    data["name"] = f"{cfg.name}_redesign"
    report = {"from": cfg.name, "bags": kinds, "replaced": {}}
    if excited:
        ident = identify(excited, out / "identify", config=from_config, settle_s=settle_s, force=force)
        isi = data["isi"]
        sources = dict(isi.get("sources", {}))
        for name, v in ident["fit"].items():
            isi[name] = float(v["value"])
            sources[name] = (f"checked: etiso identify of {', '.join(Path(b).name for b in excited)}: "
                             f"{v['value']:.6g} +- {100 * v['relative_std']:.2g} % (was {v['configured']:.6g})")
            report["replaced"][f"isi.{name}"] = {"value": v["value"], "was": v["configured"]}
        isi["sources"] = sources
    if huddles:
        files = dict(data["sensors"].get("noise_files") or {})
        file_sources = dict(files.pop("sources", {}) or {})
        for b in huddles:
            h = huddle(b, out / f"huddle_{Path(b).name}", config=from_config, segment_s=huddle_segment_s, force=force)
            for channel, c in h["channels"].items():
                if c["source"] == "hoqi_theta":  # the model takes the tilt pair's readout from hoqi_x
                    continue
                path = (out / f"huddle_{Path(b).name}" / c["noise_file"]).resolve()
                files[c["source"]] = str(path)
                file_sources[c["source"]] = (f"checked: etiso huddle of {Path(b).name} (three {h['kind']} "
                                             f"sensors, {h['duration_s']:.0f} s)")
                report["replaced"][f"sensors.noise_files.{c['source']}"] = {"file": str(path),
                                                                            "worst_db": c["worst_db"]}
        files["sources"] = file_sources
        data["sensors"]["noise_files"] = files
    if ground_bag is not None:
        doc = ground_asd_from_bag(ground_bag)
        out.mkdir(parents=True, exist_ok=True)
        write_text_atomic(out / "ground_asd.json", json.dumps(doc) + "\n", overwrite=force)
        ground = data["ground"]
        if ground.get("site"):  # an asd_file needs the Rayleigh speeds that a site brought
            site = read_yaml(Path(__file__).resolve().parents[1] / "configs" / "sites" / f"{ground['site']}.yaml")
            ground.pop("site")
            ground["rayleigh_f_hz"], ground["rayleigh_speed_m_s"] = site["rayleigh_f_hz"], site["rayleigh_speed_m_s"]
            gs = dict(ground.get("sources", {}))
            gs.pop("site", None)
            gs["rayleigh_f_hz"] = gs["rayleigh_speed_m_s"] = f"checked: the site {site['name']}'s file, as before"
            ground["sources"] = gs
        ground.pop("parametric", None)
        ground["asd_file"] = str((out / "ground_asd.json").resolve())
        ground.setdefault("sources", {})["asd_file"] = f"checked: etiso redesign of {Path(ground_bag).name}"
        report["replaced"]["ground.asd_file"] = {"file": ground["asd_file"]}
    out.mkdir(parents=True, exist_ok=True)
    text = (f"# {cfg.name} made again from measurements (etiso redesign): {', '.join(Path(b).name for b in bags)}.\n"
            "# Floats are written with a dot and an exponent (PyYAML reads 5e-6 as a string).\n"
            + yaml.safe_dump(data, sort_keys=False, allow_unicode=True, width=10_000))
    tmp = out / ".redesign.check.yaml"
    tmp.write_text(text)
    try:  # what is written must load: refuse it here, not at the next command
        load_configuration(str(tmp))
    finally:
        tmp.unlink()
    write_text_atomic(out / "redesign.yaml", text, overwrite=force)
    write_text_atomic(out / "redesign.json", json.dumps(report, indent=1) + "\n", overwrite=force)
    return report
