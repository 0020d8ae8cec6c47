"""``etiso analyze``: amplitude spectra of a recorded run beside the model's prediction, the open loop and xi.

Method: Welch, one-sided, Hann window, 50 % overlap, linear detrend per
segment, on the second difference of the samples (its gain divided out after:
platform motion is so red that the window's sidelobes would otherwise carry
its low-frequency power into the high frequencies), ``nperseg`` samples per segment (default: 32 s at the bag's fs, or
the power of two that gives 16 averages on a shorter record).  The bag is streamed (memory set by the
segment, not the record).  A 68 % confidence band for an ASD estimated with
N effective averages is the chi-square interval of 2N degrees of freedom,
roughly ASD x (1 +- 1/sqrt(N)) in amplitude.

Prediction: :class:`offline_opt.plant.sampled_graph.SampledGraph`, the graph's own
sampled physics (ZOH platform, Tustin tilt coupling, the filters' SOS as the
controller runs them, a one-sample command delay) driven by the
configuration's noise ASDs, seen through the same Welch window
(:mod:`offline_opt.analysis.welch_expected`).

Agreement: measured against predicted in 1/6-decade bands with at least 50
effective averages, counting half the FFT bins of a band as independent
(adjacent bins of a Hann periodogram are correlated), so that the 1-sigma
spread of a band is about 10/ln10/sqrt(50) = 0.6 dB.
"""
from __future__ import annotations

import collections
import concurrent.futures
import json
from pathlib import Path

import numpy as np

from offline_opt.atomic import write_text_atomic
from offline_opt.config import ConfigError

PLATFORM = "/platform/motion"
MIN_AVERAGES = 50
PREWHITEN = 2  #: Welch on the second difference, undone after (see StreamingWelch)
DB_PER_SIGMA = 10 / np.log(10)


def stream_bag(bag, nperseg: int | None = None, discard_s: float = 0.0, startup: "StartupMeter | None" = None):
    """Welch per channel of every SampleBlock topic: {topic: {channel: StreamingWelch}}, fs, samples per topic.

    ``startup``: fed the platform's motion from its first sample, in the same pass (where the start-up ends)."""
    from .bag_io import BagFormatError, bag_info, stream_sample_blocks
    from .streaming_welch import StreamingWelch

    info = bag_info(bag)
    topics = {t for t, (msgtype, _n) in info["topics"].items() if msgtype.endswith("/SampleBlock")}
    if PLATFORM not in topics:
        raise ConfigError(f"{bag}: no {PLATFORM} topic: the analysis needs the platform's motion "
                          f"(the bag has {sorted(topics) or 'no SampleBlock topic'})")
    welch, expected, fs = {}, {}, None
    pending: dict[str, list] = {}  # samples gathered per topic, fed to Welch in batches (numpy per call)
    batch = 65536  # samples a topic per Welch job (8192 made 8x the hand-overs between the threads: 0.8 s more in 1 h)
    # Welch runs in a thread of its own, beside the reading (numpy's FFT and array arithmetic release the
    # GIL): one thread, so each channel's batches go in their order; a few batches in flight at most.
    in_flight: collections.deque = collections.deque()

    def welch_batch(per_channel, data):
        for i, w in enumerate(per_channel.values()):
            w.feed(data[:, i])

    def feed(topic, blocks):
        in_flight.append(pool.submit(welch_batch, welch[topic], np.concatenate(blocks)))
        while len(in_flight) > 8:
            in_flight.popleft().result()  # a bug in Welch raises here, with its own traceback

    with concurrent.futures.ThreadPoolExecutor(max_workers=1, thread_name_prefix="welch") as pool:
        try:
            for topic, firsts, counts, data, rate, channels in stream_sample_blocks(bag, topics):
                if fs is None:
                    fs = rate
                    seg = nperseg or default_nperseg(fs, total_samples(info, PLATFORM, fs))
                    discard = int(round(discard_s * fs))
                nxt = expected.get(topic, 0)
                starts = np.concatenate([[nxt], firsts[:-1] + counts[:-1]])
                if np.any(firsts != starts):
                    k = int(np.argmax(firsts != starts))
                    raise ConfigError(f"{bag}: {topic}: sample {firsts[k]} where {starts[k]} was expected (a gap)")
                expected[topic] = int(firsts[-1] + counts[-1])
                if startup is not None and topic == PLATFORM:
                    startup.feed(data, fs)
                if expected[topic] <= discard:
                    continue
                if firsts[0] < discard:
                    data = data[discard - firsts[0]:]
                if topic not in welch:
                    welch[topic] = {ch: StreamingWelch(fs, seg, PREWHITEN) for ch in channels}
                    for w in welch[topic].values():
                        w.first_sample = max(discard, int(firsts[0]))  # where its segments start
                    pending[topic] = []
                blocks = pending[topic]
                blocks.append(data)  # stream_sample_blocks gives arrays of their own, never views of a chunk
                if sum(b.shape[0] for b in blocks) >= batch:
                    feed(topic, blocks)
                    blocks.clear()
            for topic, blocks in pending.items():
                if blocks:
                    feed(topic, blocks)
            while in_flight:
                in_flight.popleft().result()
        except BagFormatError as exc:  # a cut or corrupt MCAP; any other error is a bug, and keeps its traceback
            raise ConfigError(f"{bag}: the MCAP data cannot be read to its end ({exc}); a truncated bag?") from None
        finally:
            for job in in_flight:
                job.cancel()
    return welch, fs, expected, info["custom_data"]


def total_samples(info: dict, topic: str, fs: float = 0.0) -> int:
    """The record's length in samples, from metadata.yaml: its duration times fs (the topic's message
    count where that is larger: a message may hold one sample or a block)."""
    count = info["topics"].get(topic, ("", 0))[1]
    return max(count, int(round(info["duration_ns"] / 1e9 * fs)) + 1 if fs > 0 else 0)


def default_nperseg(fs: float, n_samples: int) -> int:
    """32 s segments, or shorter (a power of two) so that a short record still gives 16 averages."""
    longest = int(2 ** np.floor(np.log2(max(n_samples, 16) / 16)))
    return int(max(min(2 ** int(np.round(np.log2(32 * fs))), longest), 64))


def run_metadata(bag) -> dict:
    """custom_data of the bag's metadata.yaml (the recorder writes the run's description there)."""
    from .bag_io import bag_info

    return bag_info(bag)["custom_data"]


def bands(f, n_avg: int, f_lo: float = 0.0):
    """1/6-decade bands (lo, hi, mask, effective averages) holding >= MIN_AVERAGES effective averages."""
    edges = 10 ** np.arange(np.log10(f[1]), np.log10(f[-1]), 1 / 6)
    out = []
    for lo, hi in zip(edges[:-1], edges[1:]):
        sel = (f >= lo) & (f < hi)
        eff = 0.5 * sel.sum() * n_avg
        if eff >= MIN_AVERAGES and lo >= f_lo:
            out.append((lo, hi, sel, eff))
    return out


def analyze(bag, out, filters=None, config=None, nperseg=None, discard_s: float | None = None, force: bool = False,
            plot: bool = True, basis: str = "displacement") -> dict:
    """Stream the bag, write asd.json, report.md and the budget plots into ``out``; the result.

    ``discard_s``: the start-up left out; by default :func:`startup_transient_s` of the design.
    """
    from threadpoolctl import threadpool_limits

    # One BLAS thread: the Welch step's small products gain nothing from a second, whose spinning took the
    # core that the bag's reading needs (1 h: 14.5 s of CPU in place of 23, and 1 s less wall time).
    with threadpool_limits(limits=1, user_api="blas"), \
            concurrent.futures.ThreadPoolExecutor(max_workers=1, thread_name_prefix="model") as pool:
        return _analyze(pool, bag, out, filters, config, nperseg, discard_s, force, plot, basis)


def model_spectra(cfg, design, fs: float, nperseg: int) -> dict:
    """The sampled graph's prediction on the Welch grid of ``nperseg`` samples at ``fs`` (its first bin left
    out): each source's share, the converters' rounding, their sum, the open loop, xi of both loops, and the
    Welch estimate the model expects in every 1/6-decade band, keyed by the band's lower edge."""
    from offline_opt.models.noise_models import NoiseModels
    from offline_opt.plant.sampled_graph import SampledGraph

    graph = SampledGraph(cfg, design.sos, fs, design.structure, design.calibration)
    f = np.fft.rfftfreq(nperseg, 1.0 / fs)
    fpos = f[1:]
    shares = graph.source_psd(fpos)  # each source's share of the model on the Welch grid (plots, asd.json)
    # with an instrument chain, each converter's rounding is a source of its own (empty for an ideal chain)
    quantisation = graph.quantisation_psd(fpos)
    pred = shares.sum(axis=1) + sum(quantisation.values()) if quantisation else shares.sum(axis=1)
    models = NoiseModels(cfg)
    every = bands(f, n_avg=np.inf)  # the bands any number of averages can choose from
    expected = _bands_expected(graph, pred, fs, nperseg, fpos, [sel[1:] for _lo, _hi, sel, _eff in every])
    return {"shares": shares, "quantisation": quantisation, "predicted": pred, "open": graph.open_loop_psd(fpos),
            "xi": {loop: models.xi(loop, fpos, weighted=False) for loop in ("x", "theta")},
            "bands_expected": {lo: e for (lo, _hi, _sel, _eff), e in zip(every, expected)}}


def _analyze(pool, bag, out, filters, config, nperseg, discard_s, force, plot, basis) -> dict:
    from offline_opt.models.configuration import load_configuration
    from offline_opt.runtime.filter_file import read_filter_file
    from offline_opt.models.run_identity import configuration_name, require_match
    from offline_opt.models.sources import SOURCES

    from .bag_io import bag_info
    bag, out = Path(bag), Path(out)
    targets = [out / "asd.json", out / "report.md"]
    if any(t.exists() for t in targets) and not force:
        raise FileExistsError(f"{out}: an analysis is already there (pass --force to overwrite)")
    run = json.loads(run_metadata(bag).get("et_isolation.run", "{}") or "{}")
    given_config = config
    config = config or run.get("config")
    filters = filters or run.get("filters")
    if not config:
        raise ConfigError(f"{bag}: no run information in metadata.yaml custom_data; pass --config")
    if not filters or not Path(filters).exists():
        raise ConfigError(f"{bag}: the filters file {filters!r} is not there; pass --filters")
    cfg = load_configuration(config)
    # a model other than the run's gives a "disagreement" that is no finding: refuse it unless forced
    if given_config and run.get("config"):
        require_match("--config", cfg.name, f"the bag {bag}'s run", configuration_name(run["config"]), force)
    fs_run = float(run.get("fs_hz", 0.0) or 0.0)
    design = read_filter_file(filters, fs_run) if fs_run > 0 else None  # the file read once, at the run's rate
    if design is not None:
        require_match(str(filters), design.config, f"--config ({config})", cfg.name, force)
    auto_discard = discard_s is None
    discard_how = "given"
    if auto_discard:
        # The engagement kicks modes below 0.1 Hz too, which the model's rule leaves out (a fresh OmniSens bag's
        # theta spread was 5.2e-9 rad over its first 60 s, 6.3e-12 over the next): the end measured on the
        # record's own platform motion as well, whichever is later.
        modes_s = MIN_DISCARD_S
        if design is not None:
            modes_s = startup_transient_s(cfg, design.sos, fs_run, structure=design.structure)
        discard_s = modes_s
    # The model's spectra on the Welch grid that the metadata foretell, in a thread beside the pass (numpy
    # releases the GIL in most of both); recomputed after it if the bag says otherwise.
    model, seg_run = None, None
    if design is not None:
        seg_run = nperseg or default_nperseg(fs_run, total_samples(bag_info(bag), PLATFORM, fs_run))
        model = pool.submit(model_spectra, cfg, design, fs_run, seg_run)
    # One pass: Welch from the modes' rule on, the start-up's end measured on the way; the segments before a
    # later measured end are taken out after (the second half, which the measure needs, is the record's end).
    meter = StartupMeter() if auto_discard else None
    welch, fs, counts, _custom = stream_bag(bag, nperseg, discard_s, startup=meter)
    if auto_discard:
        measured_s = startup_end_s(bag, meter)
        if int(round(measured_s * fs)) > int(round(modes_s * fs)) and PLATFORM in welch:
            ratio = drop_first_segments(bag, welch, int(round(measured_s * fs)))
            discard_s = next(iter(welch[PLATFORM].values())).first_sample / fs
            if ratio > MAX_REMOVED_RATIO:  # a start-up so loud that the difference would lose digits: a new pass
                welch, fs, counts, _custom = stream_bag(bag, nperseg, discard_s)
        discard_how = (f"auto: the later of ten decay times of the slowest closed-loop mode above "
                       f"{TRANSIENT_FLOOR_HZ:g} Hz (at least {MIN_DISCARD_S:g} s: {modes_s:.1f} s) and the start-up's "
                       f"end measured on the platform motion (the last {SETTLE_WINDOW_S:g} s window above "
                       f"{SETTLE_FACTOR:g}x the second half's loudest: {measured_s:.1f} s), up to the first Welch "
                       f"segment from then")
    plat = welch.get(PLATFORM)
    if plat is None:
        raise ConfigError(f"{bag}: {PLATFORM}: too short for the analysis ({counts.get(PLATFORM, 0)} samples, "
                          f"all within the first {discard_s:g} s left out as start-up; record at least "
                          f"{discard_s + 60:g} s, or pass a smaller --discard-s)")
    try:
        f, px = plat["x"].result()
        _, pt = plat["theta"].result()
    except ValueError as exc:
        raise ConfigError(f"{bag}: {PLATFORM}: too short for the analysis ({exc})") from None
    n_avg = plat["x"].averages
    seg = plat["x"].nperseg
    chosen = bands(f, n_avg)
    if not chosen:
        raise ConfigError(f"{bag}: {counts[PLATFORM]} samples give {n_avg} Welch averages of {seg} samples: "
                          f"no 1/6-decade band holds {MIN_AVERAGES} effective averages (record longer)")
    if model is not None and (fs, seg) == (fs_run, seg_run):
        model = model.result()  # computed beside the pass
    else:  # the bag's rate or segment is not what its metadata said: the model on the bag's own
        if design is None or fs != fs_run:  # the structure (tilt subtraction, actuation) the controller ran
            design = read_filter_file(filters, fs)
        model = model_spectra(cfg, design, fs, seg)
    fpos = f[1:]
    shares, quantisation, pred, open_loop = (model[k] for k in ("shares", "quantisation", "predicted", "open"))
    result = {"bag": str(bag), "config": cfg.name, "filters": str(filters), "fs_hz": fs,
              "welch": {"window": "hann", "overlap": 0.5, "detrend": "linear", "nperseg": seg,
                        "segment_s": seg / fs, "averages": n_avg, "discarded_s": discard_s,
                        "discard": discard_how},
              "freq_hz": fpos.tolist()}
    agreement = {}
    expected_by_band = [model["bands_expected"][lo] for lo, _hi, _sel, _eff in chosen]
    for i, loop in enumerate(("x", "theta")):
        meas = (px if loop == "x" else pt)[1:]
        result[f"{loop}_measured"] = np.sqrt(meas).tolist()
        result[f"{loop}_predicted"] = np.sqrt(pred[i]).tolist()
        result[f"{loop}_open"] = np.sqrt(open_loop[i]).tolist()
        result[f"{loop}_xi"] = model["xi"][loop].tolist()  # the physical optimum
        rows = []
        for b, (lo, hi, sel, eff) in enumerate(chosen):
            s = sel[1:]
            expected = expected_by_band[b][i]
            rows.append({"band_hz": [float(lo), float(hi)], "effective_averages": float(eff),
                         "db": float(10 * np.log10(np.mean(meas[s]) / expected))})
        d = np.array([r["db"] for r in rows])
        agreement[loop] = {"median_db": float(np.median(d)), "worst_db": float(d[np.argmax(np.abs(d))]),
                           "band_hz": [rows[0]["band_hz"][0], rows[-1]["band_hz"][1]], "bands": rows,
                           "spread_1sigma_db": float(DB_PER_SIGMA / np.sqrt(min(r["effective_averages"] for r in rows)))}
    result["agreement"] = agreement
    # the noise budget: each independent source's share of x_predicted and theta_predicted (same units), whose
    # power sum is the predicted total
    result["sources"] = {loop: {src.name: np.sqrt(shares[i, j]).tolist() for j, src in enumerate(SOURCES)}
                         | {name: np.sqrt(q[i]).tolist() for name, q in quantisation.items()}
                         for i, loop in enumerate(("x", "theta"))}
    result["source_labels"] = {src.name: src.label for src in SOURCES} | {name: f"{name} quantisation"
                                                                          for name in quantisation}
    result["band_rms"] = platform_band_rms(result)
    result["channels"] = {topic: {ch: {"rms": float(np.sqrt(np.sum(w.result()[1][1:]) * fs / w.nperseg))}
                                  for ch, w in per.items()} for topic, per in welch.items()}
    result["samples"] = counts
    out.mkdir(parents=True, exist_ok=True)
    figures = plot_budget(result, out, force, basis) if plot else []
    result["figures"] = [str(p) for p in figures]
    write_text_atomic(out / "asd.json", json.dumps(result), overwrite=force)
    write_text_atomic(out / "report.md", report_text(result), overwrite=force)
    return result


MIN_DISCARD_S = 8.0
#: a start-up whose segments, taken out of the sums after the pass, held more than this times the power left in
#: a bin (the difference's relative rounding: this times 2.2e-16) is analysed again in a pass of its own
MAX_REMOVED_RATIO = 1.0e6
#: modes below the design band's bottom (decay times of 80-1600 s in the designs) are drifts across a segment that
#: its linear detrend removes; every mode from here up is seen by the analysis's bands (a design's heavily damped
#: 0.02 Hz mode, decay time 7.7 s, reaches the first 0.03 Hz bins).  It was 0.1 Hz, and left that mode in.
TRANSIENT_FLOOR_HZ = 0.01


def platform_band_rms(result: dict) -> dict:
    """The platform's RMS over the reporting bands (PLATFORM_BANDS) on the Welch grid: measured, the graph's
    prediction, the open loop and xi (the physical one), and the isolation engineer's two ratios, closed loop
    over xi and over open loop.  Each bin counts with the part of its width inside the band
    (``band_rms_binned``).  A band whose lower edge lies below the grid's first bin (32 s segments: bins from
    0.031 Hz, the first covering 0.016-0.047 Hz) is integrated from that bin's lower edge, recorded as
    ``from_hz``; a band the grid starts above is left out, named in ``not_covered``.
    """
    from offline_opt.models.spectra import PLATFORM_BANDS, band_rms_binned

    f = np.asarray(result["freq_hz"])
    df = float(f[1] - f[0])
    first, last = float(f[0]) - df / 2, float(f[-1]) + df / 2
    out = {"units": {"x": "m", "theta": "rad"}, "grid": "Welch bins (each bin's PSD times its width in the band)",
           "not_covered": []}
    for loop in ("x", "theta"):
        rows = {}
        for name, (lo, hi) in PLATFORM_BANDS.items():
            if first >= hi or last < hi:
                if name not in out["not_covered"]:
                    out["not_covered"].append(name)
                continue
            r = {kind: band_rms_binned(f, np.asarray(result[f"{loop}_{kind}"]), lo, hi)
                 for kind in ("measured", "predicted", "open", "xi")}
            r["from_hz"] = max(lo, first)
            r["measured_over_xi"] = r["measured"] / r["xi"]
            r["measured_over_open"] = r["measured"] / r["open"]
            rows[name] = r
        out[loop] = rows
    return out


SETTLE_WINDOW_S = 8.0  #: the platform's spread is measured in windows of this length for the start-up's end
#: a window is still start-up while its spread is above this times the loudest window of the record's second half
#: (the settled record's own variability: in a demo bag's first half, 8 s windows of x in the microseism reached
#: 1.6x the second half's loudest, theta's 0.7x; its first window 30x and 720x)
SETTLE_FACTOR = 3.0


def window_spreads(samples, fs: float, window_s: float = SETTLE_WINDOW_S) -> np.ndarray:
    """The standard deviation about a straight line of each channel in consecutive windows: shape (windows, channels).

    >>> t = np.arange(4096) / 512.0
    >>> np.round(window_spreads(np.c_[t, np.sin(2 * np.pi * 4 * t)], 512.0, 4.0), 3)
    array([[0.   , 0.706],
           [0.   , 0.706]])
    """
    samples = np.asarray(samples, float)
    n = int(round(window_s * fs))
    k = samples.shape[0] // n
    if k == 0:
        return np.zeros((0, samples.shape[1]))
    w = samples[:k * n].reshape(k, n, -1)
    t = np.arange(n) - (n - 1) / 2
    w = w - w.mean(axis=1, keepdims=True)
    resid = w - (np.einsum("i,kic->kc", t, w) / np.sum(t * t))[:, None, :] * t[None, :, None]
    return np.sqrt(np.mean(resid**2, axis=1))


def settled_after_s(spreads: np.ndarray, window_s: float = SETTLE_WINDOW_S, factor: float = SETTLE_FACTOR) -> float:
    """The end of the start-up measured in the record: the end of the last window of the first half whose spread,
    in any channel, is above ``factor`` times that channel's largest over the record's second half (the settled
    record's own variability).  ValueError when the first half is loud to its end (the record is too short to
    see the start-up end).

    A guard against a start-up that dominates the record's spread; the spectral leftover of a ring below that
    is bounded by the closed-loop modes' rule (:func:`startup_transient_s`), not by this.

    >>> spreads = np.r_[[[1000.0], [50.0], [3.0]], np.ones((7, 1))]
    >>> settled_after_s(spreads, 8.0)
    16.0
    """
    spreads = np.asarray(spreads, float)
    k = spreads.shape[0]
    if k < 4:
        raise ValueError(f"too short to see where the start-up ends: {k} windows of {window_s:g} s")
    settled = np.max(spreads[k // 2:], axis=0)
    loud = np.flatnonzero(np.any(spreads[:k // 2] > factor * settled, axis=1))
    end = (int(loud[-1]) + 1) * window_s if loud.size else 0.0
    if loud.size and loud[-1] == k // 2 - 1:
        raise ValueError(f"the platform's motion is still above {factor:g}x its settled spread at "
                         f"{end:g} s, half of the record: too short to see the start-up end")
    return end


class StartupMeter:
    """:func:`window_spreads` of the platform's motion fed block by block, and from them the start-up's end
    (:func:`settled_after_s`): what the analysis measures in its one pass over the bag.

    >>> rng = np.random.default_rng(0)
    >>> x = rng.standard_normal((40 * 64, 2)) * np.where(np.arange(40 * 64) < 3 * 64, 100.0, 1.0)[:, None]
    >>> meter = StartupMeter(window_s=8.0)
    >>> for part in np.array_split(x, 7):
    ...     meter.feed(part, 8.0)
    >>> bool(np.array_equal(meter.spreads(), window_spreads(x, 8.0, 8.0))), meter.end_s(), meter.length_s
    (True, 24.0, 320.0)
    """

    def __init__(self, window_s: float = SETTLE_WINDOW_S):
        self.window_s, self.fs = float(window_s), None
        self._pending: list = []
        self._pending_n = 0
        self._spreads: list = []
        self.samples = 0

    def feed(self, data, fs: float) -> None:
        """The next samples, shape (n, channels), at ``fs`` (the rate of the first call holds)."""
        self.fs = self.fs or float(fs)
        data = np.asarray(data, float)
        self._pending.append(data)
        self._pending_n += data.shape[0]
        self.samples += data.shape[0]
        if self._pending_n >= 64 * self._window_n:
            self._flush()

    @property
    def _window_n(self) -> int:
        return int(round(self.window_s * self.fs))

    @property
    def length_s(self) -> float:
        return self.samples / self.fs if self.fs else 0.0

    def _flush(self) -> None:
        if not self._pending:
            return
        buf = np.concatenate(self._pending)
        whole = buf.shape[0] // self._window_n * self._window_n
        if whole:
            self._spreads.append(window_spreads(buf[:whole], self.fs, self.window_s))
        rest = buf[whole:]
        self._pending, self._pending_n = ([rest], rest.shape[0]) if rest.shape[0] else ([], 0)

    def spreads(self) -> np.ndarray:
        """Every whole window's spread so far: shape (windows, channels)."""
        self._flush()
        return np.concatenate(self._spreads) if self._spreads else np.zeros((0, 0))

    def end_s(self) -> float:
        """The start-up's end (s); ValueError where :func:`settled_after_s` cannot see it."""
        return settled_after_s(self.spreads(), self.window_s)


def measured_startup_s(bag, window_s: float = SETTLE_WINDOW_S) -> tuple[float, float]:
    """(the start-up's end measured on the bag's platform motion, the record's length), both in s."""
    from .bag_io import BagFormatError, stream_sample_blocks

    meter = StartupMeter(window_s)
    try:
        for _topic, _firsts, _counts, data, rate, _channels in stream_sample_blocks(bag, {PLATFORM}):
            meter.feed(data, rate)
    except BagFormatError as exc:  # the same bad bag that stream_bag would name; anything else is a bug
        raise ConfigError(f"{bag}: the MCAP data cannot be read to its end ({exc}); a truncated bag?") from None
    return startup_end_s(bag, meter), meter.length_s


def startup_end_s(bag, meter: StartupMeter) -> float:
    """The meter's start-up end, or a ConfigError naming the bag."""
    if meter.fs is None:
        raise ConfigError(f"{bag}: no {PLATFORM} samples")
    try:
        return meter.end_s()
    except ValueError as exc:
        raise ConfigError(f"{bag}: {PLATFORM}: {exc} ({meter.length_s:g} s recorded); record longer, "
                          f"or pass --discard-s") from None


def drop_first_segments(bag, welch: dict, before_sample: int) -> float:
    """Take out of each channel's Welch (stream_bag's, whose segments start at its ``first_sample``) the segments
    that start before ``before_sample``: their samples read again from the bag's start, as far as they reach.
    Each estimate's ``first_sample`` moves to its first segment left.  Returns the largest ratio of the power
    taken out to the power left (:meth:`StreamingWelch.remove`)."""
    import contextlib

    from .bag_io import BagFormatError, stream_sample_blocks
    from .streaming_welch import StreamingWelch

    head, stops = {}, {}
    for topic, per in welch.items():
        w = next(iter(per.values()))
        k = -(-(before_sample - w.first_sample) // w.step)  # segments from first_sample that start too early
        if k > 0:
            head[topic] = {ch: StreamingWelch(w.fs, w.nperseg, w.prewhiten) for ch in per}
            # the k segments' samples, and the difference's history before the last one
            stops[topic] = (w.first_sample, w.first_sample + (k - 1) * w.step + w.nperseg + w.prewhiten, k)
    if not head:
        return 0.0
    reached = set()
    try:
        with contextlib.closing(stream_sample_blocks(bag, set(head))) as blocks:
            for topic, firsts, counts, data, _rate, _channels in blocks:
                start, stop, _k = stops[topic]
                end = int(firsts[-1] + counts[-1])
                lo, hi = max(start, int(firsts[0])), min(stop, end)
                if hi > lo:
                    part = data[lo - int(firsts[0]):hi - int(firsts[0])]
                    for i, w in enumerate(head[topic].values()):
                        w.feed(part[:, i])
                if end >= stop:
                    reached.add(topic)
                    if len(reached) == len(head):
                        break
    except BagFormatError as exc:
        raise ConfigError(f"{bag}: the MCAP data cannot be read to its end ({exc}); a truncated bag?") from None
    ratio = 0.0
    for topic, per in head.items():
        for ch, first in per.items():
            w = welch[topic][ch]
            ratio = max(ratio, w.remove(first))
            w.first_sample += stops[topic][2] * w.step
    return ratio


def startup_transient_s(cfg, sos: dict, fs: float, decay_times: float = 10.0, floor_hz: float = TRANSIENT_FLOOR_HZ,
                        structure=None) -> float:
    """How long the run's start-up rings: ``decay_times`` decay times of the slowest closed-loop mode above
    ``floor_hz`` (the graph's sampled loop, :func:`sim_model.sampled_graph_poles`), at least MIN_DISCARD_S.

    The graph starts at rest and the gain ramps in, which kicks every mode.  A
    lightly damped one (an optimised OmniSens design has zeta = 0.003 at 21 Hz,
    a 2.5 s decay time) still rings after 8 s; left in, it raised one band by
    15 dB over a 300 s record.  After ten decay times its power is down e^-20.
    """
    from offline_opt.plant.sampled_graph import sampled_graph_poles

    z = sampled_graph_poles(cfg, sos, fs, structure=structure)
    z = z[np.abs(z) > 0]
    s = np.log(z.astype(complex)) * fs
    fast = s[(np.abs(s) >= 2 * np.pi * floor_hz) & (s.real < 0)]
    slowest = float(np.max(-1.0 / fast.real)) if fast.size else 0.0
    return max(MIN_DISCARD_S, decay_times * slowest)


NARROW_BAND_BINS = 1024  #: bands of up to this many bins go through the window's kernel (welch_expected)


def _bands_expected(graph, pred, fs: float, seg: int, fpos, selections) -> list:
    """Per band, the mean over its bins of the Welch estimate the model predicts: [[x, theta], ...].

    Bands of up to NARROW_BAND_BINS bins through the window's kernel, bin by
    bin (:class:`welch_expected.WelchKernel`: the model evaluated once, on the
    kernel's grid, for every such band and both loops); wider ones as the mean
    of the model ``pred`` at every bin, where the kernel's few-bin smoothing
    only touches the edges.  What the window sees is the pre-whitened spectrum.
    """
    from .streaming_welch import difference_gain
    from .welch_expected import WelchKernel

    narrow = [s for s in selections if 0 < np.count_nonzero(s) <= NARROW_BAND_BINS]
    kernel = white = None
    if narrow:
        kernel = WelchKernel(fs, seg, max(float(fpos[s].max()) for s in narrow))
        white = graph.platform_psd(kernel.grid_hz) * difference_gain(kernel.grid_hz, fs, PREWHITEN)
    out = []
    for s in selections:
        if 0 < np.count_nonzero(s) <= NARROW_BAND_BINS:
            e = kernel.expected(white, fpos[s]) / difference_gain(fpos[s], fs, PREWHITEN)
            out.append([float(np.mean(e[0])), float(np.mean(e[1]))])
        else:
            out.append([float(np.mean(pred[0][s])), float(np.mean(pred[1][s]))])
    return out


def report_text(r: dict) -> str:
    from offline_opt.models.spectra import PLATFORM_BANDS

    w = r["welch"]
    lines = [f"# Analysis of {r['bag']}", "",
             f"Configuration `{r['config']}`, filters `{r['filters']}`, fs {r['fs_hz']:g} Hz.", "",
             f"Welch: Hann window, {w['nperseg']} samples ({w['segment_s']:g} s) per segment, 50 % overlap, linear "
             f"detrend, {w['averages']} averages; the first {w['discarded_s']:.1f} s (the start-up transient; "
             f"{w.get('discard', 'given')}) left out. "
             "68 % confidence band of an ASD with N effective averages: about x(1 +- 1/sqrt(N)).", "",
             "Agreement of the measured platform ASD with the prediction of the sampled graph, in 1/6-decade bands "
             f"with >= {MIN_AVERAGES} effective averages (half the band's bins x the averages):", "",
             "| loop | bands | range (Hz) | median (dB) | worst (dB) | 1-sigma spread of the weakest band (dB) |",
             "|---|---|---|---|---|---|"]
    for loop, a in r["agreement"].items():
        lines.append(f"| {loop} | {len(a['bands'])} | {a['band_hz'][0]:.3g}-{a['band_hz'][1]:.3g} | "
                     f"{a['median_db']:+.2f} | {a['worst_db']:+.2f} | {a['spread_1sigma_db']:.2f} |")
    b = r.get("band_rms")
    if b:
        lines += ["", "The platform's RMS per band (Welch grid; m, rad), the graph's prediction, the open loop, the "
                  "physical acausal optimum xi, and the closed loop over xi and over the open loop"
                  + (f" (bands {', '.join(b['not_covered'])} Hz: below the Welch grid)" if b["not_covered"] else "")
                  + ":", "",
                  "| loop | band (Hz) | measured | predicted (graph) | open loop | xi | measured / xi | measured / open |",
                  "|---|---|---|---|---|---|---|---|"]
        for loop in ("x", "theta"):
            for name, v in b[loop].items():
                band = name if v["from_hz"] <= PLATFORM_BANDS[name][0] else f"{v['from_hz']:.3g}-{name.split('-')[1]}"
                lines.append(f"| {loop} | {band} | {v['measured']:.3e} | {v['predicted']:.3e} | {v['open']:.3e} | "
                             f"{v['xi']:.3e} | {v['measured_over_xi']:.3g} | {v['measured_over_open']:.3g} |")
    lines += ["", "| topic | channel | RMS |", "|---|---|---|"]
    for topic, per in r["channels"].items():
        for ch, v in per.items():
            lines.append(f"| {topic} | {ch} | {v['rms']:.4g} |")
    lines += [""] + [f"![{Path(p).stem}]({Path(p).name})" for p in r.get("figures", [])]
    return "\n".join(lines) + "\n"


#: One colour a source, none of them the grey of the open loop or the colours of measured and predicted.
SOURCE_COLOURS = ("C2", "C3", "C4", "C5", "C6", "C8")
#: The bases a noise budget can be drawn in: the power of 2 pi f that multiplies the displacement ASD.
BUDGET_BASES = {"displacement": (0, ""), "velocity": (1, "/s"), "acceleration": (2, "/s^2")}


def plot_budget(r: dict, out: Path, overwrite: bool, basis: str = "displacement") -> list[Path]:
    """budget_x.png and budget_theta.png: each source's share of the platform motion on the graph model, the
    total predicted, the measured (bag), the open loop and xi, in ``basis`` (displacement by default)."""
    from offline_opt.plotting import _pyplot, _save

    if basis not in BUDGET_BASES:
        raise ConfigError(f"--basis: {basis!r} is not one of {', '.join(BUDGET_BASES)}")
    power, per = BUDGET_BASES[basis]
    plt = _pyplot()
    f = np.array(r["freq_hz"])
    conv = (2 * np.pi * f) ** power
    paths = []
    for loop, unit in (("x", "m"), ("theta", "rad")):
        # margins fixed for this size and these labels, in place of a tight layout (which draws the figure twice)
        fig, ax = plt.subplots(figsize=(9.5, 5.5), gridspec_kw=dict(left=0.085, right=0.985, bottom=0.09, top=0.945))
        for k, (name, asd) in enumerate(r["sources"][loop].items()):
            # a converter's rounding (an instrument chain's) dashed: the colours would repeat past ten sources
            ax.loglog(f, np.array(asd) * conv, lw=0.9, color=SOURCE_COLOURS[k % len(SOURCE_COLOURS)],
                      ls="--" if name.startswith(("adc ", "dac ")) else "-", label=r["source_labels"][name])
        for key, style, label in ((f"{loop}_open", dict(color="0.6", lw=1.2), "open loop"),
                                  (f"{loop}_measured", dict(color="C0", lw=1.4), "measured (bag)"),
                                  (f"{loop}_predicted", dict(color="C1", ls="--", lw=1.4), "total predicted (sampled graph)"),
                                  (f"{loop}_xi", dict(color="k", ls=":", lw=1.4), "xi (acausal optimum)")):
            ax.loglog(f, np.array(r[key]) * conv, label=label, **style)
        ax.set_xlim(f[0], f[-1])
        top = max(np.max(np.array(r[f"{loop}_open"]) * conv), np.max(np.array(r[f"{loop}_measured"]) * conv))
        ax.set_ylim(top * 1e-9, top * 3)  # sources far below everything else would flatten the plot
        ax.set_xlabel("frequency [Hz]")
        ax.set_ylabel(f"platform {loop} {basis} ASD [{unit}{per}/sqrt(Hz)]")
        ax.grid(True, which="major", alpha=0.3)
        ax.grid(True, which="minor", axis="x", alpha=0.3)
        ax.legend(fontsize=8, ncol=2)
        a = r["agreement"][loop]
        ax.set_title(f"{r['config']}: noise budget of platform {loop}; measured/predicted median {a['median_db']:+.2f} dB, "
                     f"worst {a['worst_db']:+.2f} dB over {a['band_hz'][0]:.2g}-{a['band_hz'][1]:.2g} Hz", fontsize=9)
        paths.append(_save(plt, fig, out / f"budget_{loop}.png", overwrite, tight=False))
    return paths
