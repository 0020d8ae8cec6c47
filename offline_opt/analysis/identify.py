"""``etiso identify``: the platform's response from bags with an excitation, and its physical parameters fitted.

For each bag (``etiso sim --excite CHANNEL``): the response from each excitation to each recorded
channel (H1, H2 and the coherence, :mod:`.frequency_response`), then the platform from its actuators
[force_x, torque_y] to the displacement sensors' [x - x_g, theta - theta_g] (the HoQI, what a rig
measures; ``channel="platform"`` takes the graph's true inertial motion).  The platform is found by the
joint input-output method: the platform's input is the applied command (the command of the sample
before, as the plant holds it) plus the excitation, so the same estimate holds with the controller on
or off.  Each element is judged by its own random error (:func:`.frequency_response.joint_input_output`),
stated as the coherence that would give it (``equivalent_coherence``): open, and one input a bag, that
is the output's coherence with the excitation.  With the loop closed, two channels must be excited (in
one bag, or one bag each), since the controller's response to one excitation drives both actuators: both
actuators, or an actuator and a sensor's output (the excitations are the estimate's instruments, and a
sensor's reaches the actuators through the controller; it may not be the output's own sensor).  Then the
ISI's k_xx, k_zz, m_u, J_yy and damping are fitted (:mod:`.platform_fit`) over ``band_hz`` where each
output's coherence is above ``min_coherence``.

Written into ``out``: ``identify.json`` (the estimator, the fit, its errors, the response against the
configured model and the fitted one), ``responses.npz`` (every estimate, per frequency), and
``identified.yaml``: the bag's configuration with the fitted values, each with a ``checked:`` source that
names the bags.

Examples
--------
Run from a shell, on bags that ``etiso sim --excite`` recorded::

    etiso identify bags/excite_fx bags/excite_ty --out out/identify
"""
from __future__ import annotations

import dataclasses
import json
import math
from pathlib import Path

import numpy as np

from offline_opt.config import ConfigError

from .frequency_response import Estimator, cross_spectra, equivalent_coherence, joint_input_output, siso_response
from .platform_fit import ACTUATORS, FITTED, fit_platform, response_error, sampled_actuator_response

EXCITATION = "/excitation"
COMMAND = "/controller/command"
OUTPUT_TOPICS = {"hoqi": "/sensors/hoqi", "platform": "/platform/motion"}
#: A fit whose chi2/dof is above this is flagged: its errors then do not describe it (a good fit reads 1.0-1.2)
CHI2_TRUSTED = 3.0
SETTLE_DECAY_TIMES = 8.0  #: the start-up left out of a periodic estimate: e^-8 = 3e-4 of the transient's amplitude


@dataclasses.dataclass
class BagRecord:
    path: str
    run: dict
    spec: object  #: ExcitationSpec
    fs: float
    excitation: np.ndarray  #: (n, m)
    inputs: np.ndarray  #: (n, 2): what the plant was driven by, [force_x, torque_y]
    channels: dict  #: "topic:channel" -> samples (every SampleBlock topic of the bag)


def _read_bag(path: str, output_topic: str) -> BagRecord:
    from offline_opt.runtime.excitation import ExcitationSpec, sensor_channel

    from .analyze import run_metadata
    from .bag_io import bag_info

    info = bag_info(path)
    run = json.loads(run_metadata(path).get("et_isolation.run", "{}") or "{}")
    if not run.get("excitation") or EXCITATION not in info["topics"]:
        raise ConfigError(f"{path}: this run has no excitation (no {EXCITATION} in the bag): record one with "
                          f"etiso sim --excite force_x (or torque_y)")
    spec = ExcitationSpec.from_json(json.dumps(run["excitation"]))
    fs = float(run["fs_hz"])
    if output_topic not in info["topics"]:
        raise ConfigError(f"{path}: no {output_topic} in the bag, which the fit reads")
    # what the run's metadata can refuse, before the bag is read
    sensors = spec.sensor_channels()
    if sensors and not run.get("loop_closed", True):
        raise ConfigError(f"{path}: {', '.join(sensors)} excited with the loop open: a sensor's excitation reaches "
                          f"the platform only through the controller, so this bag holds nothing of the platform")
    own = [c for c in sensors if OUTPUT_TOPICS.get(sensor_channel(c)[0]) == output_topic]
    if own:
        raise ConfigError(f"{path}: {', '.join(own)} excited: the output read ({output_topic}) carries the "
                          f"excitation itself; identify on --channel platform, or excite another sensor")
    channels = read_sample_topics(path, info)
    n = min(len(v) for v in channels.values())
    channels = {k: v[:n] for k, v in channels.items()}
    excitation = np.column_stack([channels[f"{EXCITATION}:{c}"] for c in spec.channels])
    applied = np.zeros((n, 2))
    if run.get("loop_closed", True):
        if f"{COMMAND}:force_x" not in channels:  # the applied command is half of the platform's input
            raise ConfigError(f"{path}: no {COMMAND} in the bag, which a closed loop's identification needs")
        # the plant holds the command of sample k-1 over [k, k+1), with the excitation of sample k
        applied[1:, 0] = channels[f"{COMMAND}:force_x"][:-1]
        applied[1:, 1] = channels[f"{COMMAND}:torque_y"][:-1]
    for j, c in enumerate(spec.channels):
        if c in ACTUATORS:  # a sensor's excitation is added by its node, after the platform
            applied[:, ACTUATORS.index(c)] += excitation[:, j]
    return BagRecord(path, run, spec, fs, excitation, applied, channels)


def read_sample_topics(path: str, info: dict) -> dict[str, np.ndarray]:
    """"topic:channel" -> its samples in index order, for every SampleBlock topic of the bag (a gap refused)."""
    from .bag_io import BagFormatError, stream_sample_blocks

    topics = {t for t, (msgtype, _n) in info["topics"].items() if msgtype.endswith("/SampleBlock")}
    parts: dict[str, list] = {}
    names: dict[str, tuple] = {}
    expected: dict[str, int] = {}
    try:
        for topic, firsts, counts, data, _rate, channels in stream_sample_blocks(path, topics):
            starts = np.concatenate([[expected.get(topic, 0)], firsts[:-1] + counts[:-1]])
            if np.any(firsts != starts):
                k = int(np.argmax(firsts != starts))
                raise ConfigError(f"{path}: {topic}: sample {firsts[k]} where {starts[k]} was expected (a gap)")
            expected[topic] = int(firsts[-1] + counts[-1])
            parts.setdefault(topic, []).append(data)
            names[topic] = tuple(channels)
    except BagFormatError as exc:
        raise ConfigError(f"{path}: the MCAP data cannot be read to its end ({exc}); a truncated bag?") from None
    out = {}
    for topic, blocks in parts.items():
        data = np.concatenate(blocks)
        for i, name in enumerate(names[topic]):
            out[f"{topic}:{name}"] = data[:, i]
    return out


def estimator_for(spec, fs: float, isi, segment_s: float, settle_s: float | None = None) -> Estimator:
    """The periodic estimator for a sweep (one period a segment, after whole periods covering ``settle_s``;
    by default :data:`SETTLE_DECAY_TIMES` decay times of the open platform's slowest mode), Welch's for white
    noise (``segment_s`` Hann segments, nothing left out)."""
    if spec.kind == "sweep":
        if settle_s is None:
            from offline_opt.models.isi import IsiModel

            settle_s = SETTLE_DECAY_TIMES * max(1.0 / (isi.damping_ratio * 2 * math.pi * f)
                                                for f in IsiModel(isi).modes_hz())
        if not settle_s >= 0:
            raise ConfigError(f"--settle-s: must be >= 0 s, got {settle_s}")
        period = int(round(spec.period_s * fs))
        return Estimator.periodic(period, max(1, math.ceil(settle_s / spec.period_s - 1e-9)))
    return Estimator.welch(int(round(segment_s * fs)))


def identify(bags, out, config: str | None = None, channel: str = "hoqi", band_hz=(0.1, 100.0),
             min_coherence: float = 0.9, segment_s: float = 64.0, settle_s: float | None = None,
             force: bool = False) -> dict:
    """Estimate, fit and write (see the module's docstring); the summary (identify.json's content)."""
    from offline_opt.atomic import write_bytes_atomic, write_text_atomic
    from offline_opt.models.configuration import load_configuration

    out = Path(out)
    targets = [out / "identify.json", out / "responses.npz", out / "identified.yaml"]
    if any(t.exists() for t in targets) and not force:
        raise FileExistsError(f"{out}: an identification is already there (pass --force to overwrite)")
    if channel not in OUTPUT_TOPICS:
        raise ConfigError(f"--channel: expected {' or '.join(OUTPUT_TOPICS)}, got {channel!r}")
    if not 0 < min_coherence < 1:
        raise ConfigError(f"--min-coherence: expected a value in (0, 1), got {min_coherence}")
    if not 0 < band_hz[0] < band_hz[1]:
        raise ConfigError(f"--band: expected 0 < F_LO < F_HI, got {band_hz[0]:g} {band_hz[1]:g}")
    output_topic = OUTPUT_TOPICS[channel]
    records = [_read_bag(str(b), output_topic) for b in bags]
    names = {r.run.get("config") for r in records}
    if config is None and len(names) != 1:
        raise ConfigError(f"the bags ran different configurations ({', '.join(map(str, names))}): pass --config")
    config = config or names.pop()
    cfg = load_configuration(config)
    if cfg.chain.active and channel == "hoqi":
        raise ConfigError(f"{config}: chain.response is 'instrument': its bags hold the HoQI in volts, through its "
                          f"readout's response, and the fit reads metres (identify a run of the ideal chain, or "
                          f"--channel platform)")
    fs = records[0].fs
    if any(r.fs != fs for r in records):
        raise ConfigError(f"the bags ran at different rates ({', '.join(str(r.fs) for r in records)} Hz)")
    closed = any(r.run.get("loop_closed", True) for r in records)
    excited = sorted({c for r in records for c in r.spec.channels})
    if closed and len(excited) < 2:
        raise ConfigError(f"{records[0].path}: with the loop closed the controller drives both actuators, so two "
                          f"channels must be excited (both actuators, or an actuator and a sensor, in this bag or "
                          f"another); only {', '.join(excited)} is")
    inputs = [k for k, c in enumerate(ACTUATORS) if closed or c in excited]

    estimators, per_bag, spectra, responses = [], [], [], {}
    for i, rec in enumerate(records):
        est = estimator_for(rec.spec, fs, cfg.isi, segment_s, settle_s)
        n = len(rec.inputs)
        if est.averages(n) < 2:
            raise ConfigError(f"{rec.path}: {n / fs:.0f} s hold {est.averages(n)} segment(s) of "
                              f"{est.nperseg / fs:g} s after {est.skip / fs:g} s of start-up: too short "
                              f"(at least 2 are needed)")
        estimators.append(est)
        y = np.column_stack([rec.channels[f"{output_topic}:x"], rec.channels[f"{output_topic}:theta"]])
        spectra.append(cross_spectra(rec.excitation, rec.inputs[:, inputs], y, fs, est))
        for j, c in enumerate(rec.spec.channels):
            for key, values in rec.channels.items():
                if key.startswith(EXCITATION):
                    continue
                resp = siso_response(rec.excitation[:, j], values, fs, est)
                tag = f"bag{i}:{c}->{key}"
                responses[f"{tag}:h1"], responses[f"{tag}:h2"] = resp.h1, resp.h2
                responses[f"{tag}:coherence"] = resp.coherence
        per_bag.append({"bag": rec.path, "excited": list(rec.spec.channels), "kind": rec.spec.kind,
                        "amplitude_rms": list(rec.spec.amplitudes()), "band_hz": list(rec.spec.band_hz),
                        "loop_closed": bool(rec.run.get("loop_closed", True)), "estimator": est.describe(),
                        "averages": spectra[-1].averages, "duration_s": n / fs})
    if len({e.nperseg for e in estimators}) != 1:
        raise ConfigError("the bags' segments differ (a sweep's period against another's, or against "
                          "--segment-s): give them one length")
    f = spectra[0].f_hz
    plant, rank, sigma = joint_input_output(spectra)
    # Each element's coherence: the one its random error (the joint estimator's, which in a closed loop also
    # sees a small element found as the difference of two large loop terms) would have with these averages
    averages = min(s.averages for s in spectra)
    coherence = equivalent_coherence(sigma, averages)
    in_band = (f >= band_hz[0]) & (f <= band_hz[1]) & (rank == len(inputs))
    use = in_band[:, None, None] & (coherence > min_coherence)  # (nf, 2, k): per element
    if not np.any(use):
        raise ConfigError(f"no bin of {band_hz[0]:g}-{band_hz[1]:g} Hz has a coherence above {min_coherence:g}: "
                          f"raise --excite-amplitude")
    sel = np.any(use, axis=(1, 2))
    meas = np.where(use, plant, np.nan)[sel]
    fit = fit_platform(f[sel], meas, sigma[sel], cfg.isi, fs, columns=tuple(inputs))
    model_cfg = sampled_actuator_response(cfg.isi, fs, f, tuple(inputs))
    model_fit = sampled_actuator_response(fit.params, fs, f, tuple(inputs))
    err_cfg = response_error(plant, model_cfg, use)
    err_fit = response_error(plant, model_fit, use)
    elements = {}
    for a, out_name in enumerate(("x", "theta")):
        for b, k in enumerate(inputs):
            entry = {}
            for floor in (min_coherence, 0.99):
                u_el = np.zeros_like(use)
                u_el[:, a, b] = use[:, a, b] & (coherence[:, a, b] > floor)
                db, deg = response_error(plant, model_cfg, u_el)
                entry[f"coherence>{floor:g}"] = {"bins": int(u_el.sum()), "worst_db": db, "worst_deg": deg}
            elements[f"{ACTUATORS[k]}->{out_name}"] = entry
    bag_names = ", ".join(Path(r.path).name for r in records)
    summary = {
        "bags": per_bag, "config": cfg.name, "fs_hz": fs, "output": f"{output_topic} (x, theta)",
        "loop_closed": closed, "inputs": [ACTUATORS[k] for k in inputs],
        "method": "joint input-output: P = S_ry S_ru^-1 (Ljung 1999, Sec. 13.5); u = applied command + excitation",
        "band_hz": list(band_hz), "min_coherence": min_coherence, "bins_used": int(sel.sum()),
        "fit": {name: {"value": getattr(fit.params, name), "configured": getattr(cfg.isi, name),
                       "ratio": getattr(fit.params, name) / getattr(cfg.isi, name),
                       "relative_std": fit.relative_std[name]} for name in FITTED},
        "chi2_reduced": fit.chi2_reduced,
        "warnings": ([f"chi2/dof {fit.chi2_reduced:.3g} > {CHI2_TRUSTED:g}: the fitted model does not explain the "
                      f"responses within their stated errors (a biased estimate, or a plant the model does not "
                      f"hold); the values and their errors are not to be trusted"]
                     if fit.chi2_reduced > CHI2_TRUSTED else []),
        "response_vs_configured": {"worst_db": err_cfg[0], "worst_deg": err_cfg[1], "elements": elements},
        "response_vs_fitted": {"worst_db": err_fit[0], "worst_deg": err_fit[1]},
    }
    out.mkdir(parents=True, exist_ok=True)
    import io

    buf = io.BytesIO()
    np.savez_compressed(buf, f_hz=f, plant=plant, rank=rank, element_coherence=coherence, element_sigma=sigma,
                        inputs=np.array([ACTUATORS[k] for k in inputs]), **responses)
    write_bytes_atomic(out / "responses.npz", buf.getvalue(), overwrite=force)
    write_text_atomic(out / "identified.yaml", identified_yaml(cfg, fit, bag_names, summary), overwrite=force)
    write_text_atomic(out / "identify.json", json.dumps(summary, indent=1) + "\n", overwrite=force)
    return summary


def identified_yaml(cfg, fit, bag_names: str, summary: dict) -> str:
    """The configuration's YAML with the fitted ISI values, each with its source naming the bags."""
    import yaml

    from offline_opt.config import read_yaml

    data = read_yaml(cfg.path)
    isi = data["isi"]
    sources = dict(isi.get("sources", {}))
    for name in FITTED:
        value = float(getattr(fit.params, name))
        isi[name] = value
        sources[name] = (f"checked: etiso identify of {bag_names} ({', '.join(summary['inputs'])} excited, loop "
                         f"{'closed' if summary['loop_closed'] else 'open'}, {summary['bins_used']} bins of "
                         f"{summary['band_hz'][0]:g}-{summary['band_hz'][1]:g} Hz): {value:.6g} +- "
                         f"{100 * fit.relative_std[name]:.2g} % (configured {getattr(cfg.isi, name):.6g})")
    isi["sources"] = sources
    data["name"] = f"{cfg.name}_identified"
    ground = data.get("ground", {})
    if ground.get("asd_file") and not Path(ground["asd_file"]).is_absolute():  # still found from another folder
        ground["asd_file"] = str((Path(cfg.path).parent / ground["asd_file"]).resolve())
    header = (f"# {cfg.name}'s configuration with the ISI's parameters identified from {bag_names} (etiso identify).\n"
              "# Floats are written with a dot and an exponent (PyYAML reads 5e-6 as a string).\n")
    return header + yaml.safe_dump(data, sort_keys=False, allow_unicode=True, width=10_000)
