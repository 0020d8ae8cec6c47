"""Real seismometer records (MiniSEED + response): a percentile ground ASD, and a displacement series for
playback (:func:`miniseed_displacement`).

This is the path the paper took with the GIGS seismometer at LNGS: a PSD of
each of many windows of the record (McNamara & Buland 2004: one-hour windows,
half overlapping, each a Welch average of 13 quarter-length segments, the
response divided out, one-octave smoothing in 1/8-octave steps), then a
percentile over the windows, converted to displacement ASD in m/sqrt(Hz).

It follows obspy's PPSD in everything but two points, both of which matter to
a noise budget: the octave smoothing averages *power* (PPSD averages dB,
which on IU.ANMO's microseism flanks, where the PSD changes by 20 dB within
an octave, reads up to 10 dB low), and the percentile is exact (PPSD's is a
1 dB histogram bin edge).

Examples
--------
>>> import obspy, pathlib
>>> data = pathlib.Path(obspy.__file__).parent / "signal" / "tests" / "data"
>>> res = percentile_ground_asd(data / "IUANMO.seed", data / "IUANMO.xml", percentile=90)
>>> res.trace_id, res.n_segments
('IU.ANMO.00.LHZ', 47)
"""
from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np

from offline_opt.config import ConfigError


@dataclasses.dataclass(frozen=True)
class GroundAsd:
    trace_id: str
    percentile: float
    freq_hz: np.ndarray
    displacement_asd: np.ndarray  #: m/sqrt(Hz)
    n_segments: int
    segment_s: float

    @property
    def component(self) -> str:
        """"vertical", "horizontal" or "unknown", from the SEED channel code's orientation letter."""
        orientation = self.trace_id.rsplit(".", 1)[-1][-1:].upper()
        return {"Z": "vertical", "N": "horizontal", "E": "horizontal", "1": "horizontal",
                "2": "horizontal"}.get(orientation, "unknown")

    @property
    def note(self) -> str:
        """What a design should know of the channel ("" for a horizontal one)."""
        if self.component == "vertical":
            return ("a vertical channel: as a configuration's ground (ground: {asd_file: ...}) it stands in for the "
                    "horizontal translation the designs need (Rayleigh waves move the ground both ways, with "
                    "amplitudes of the same order in the microseism); a horizontal channel (..N, ..E, ..1, ..2) is better")
        if self.component == "unknown":
            return "the channel's orientation is not known from its code: check that it is horizontal"
        return ""

    def to_json_dict(self) -> dict:
        return {
            "trace_id": self.trace_id,
            "component": self.component,
            "note": self.note,
            "percentile": self.percentile,
            "units": {"freq_hz": "Hz", "displacement_asd": "m/sqrt(Hz)"},
            "n_segments": self.n_segments,
            "segment_s": self.segment_s,
            "freq_hz": self.freq_hz.tolist(),
            "displacement_asd": self.displacement_asd.tolist(),
        }


def percentile_ground_asd(mseed, response, percentile: float = 90.0, channel: str | None = None,
                          segment_s: float | None = None) -> GroundAsd:
    """Percentile displacement ASD of one channel of a MiniSEED file.

    ``response`` is anything :func:`obspy.read_inventory` reads (StationXML,
    dataless SEED, RESP).  ``segment_s`` defaults to obspy's PPSD length
    (3600 s), shortened to a quarter of the record when the record is shorter.
    """
    from obspy import read, read_inventory

    mseed, response = Path(mseed), Path(response)
    if not 0 < percentile < 100:
        raise ConfigError(f"--percentile: must be in (0, 100), got {percentile}")
    for p, what in ((mseed, "MiniSEED"), (response, "response")):
        if not p.is_file():
            raise ConfigError(f"{p}: {what} file not found")
    try:
        st = read(str(mseed))
    except Exception as exc:  # obspy raises many types for a bad file
        raise ConfigError(f"{mseed}: not readable as seismic data ({exc})") from None
    try:
        inv = read_inventory(str(response))
    except Exception as exc:
        raise ConfigError(f"{response}: not readable as an instrument response ({exc})") from None
    ids = sorted({tr.id for tr in st})
    if channel is not None:
        st = st.select(id=channel)
        if not len(st):
            raise ConfigError(f"{mseed}: no trace {channel!r} (has {', '.join(ids)})")
    elif len(ids) > 1:
        raise ConfigError(f"{mseed}: several channels ({', '.join(ids)}); choose one with --channel")
    st.merge()
    tr = st[0]
    duration = tr.stats.npts * tr.stats.delta
    length = segment_s or min(3600.0, duration / 4)
    if duration < 2 * length or tr.stats.npts < 64:
        raise ConfigError(f"{mseed}: record of {duration:.0f} s is too short for two windows of {length:.0f} s")
    f, windows = _window_psds(st, inv, length, response)
    if not windows:
        raise ConfigError(f"{mseed}: no gap-free window of {length:.0f} s in {tr.id}")
    centres, smoothed = _octave_smoothed(f, np.array(windows), tr.stats.sampling_rate)
    acc_psd = np.percentile(smoothed, percentile, axis=0)
    disp = np.sqrt(acc_psd) / (2 * np.pi * centres) ** 2
    return GroundAsd(tr.id, float(percentile), centres, disp, len(windows), float(length))


def _window_psds(st, inv, length: float, response) -> tuple[np.ndarray, list[np.ndarray]]:
    """Acceleration PSD ((m/s^2)^2/Hz, one-sided) of every gap-free window of ``length`` s, half overlapping:
    a Welch average of Hann-windowed, linearly detrended segments of a quarter window (a power of two, 75 %
    overlap: 13 of them), divided by the response's |R_acc(f)|^2 (obspy's evalresp)."""
    import scipy.signal

    psds, f, responses = [], None, {}
    for piece in st.split():  # a merged trace with gaps splits into its gap-free pieces
        fs = piece.stats.sampling_rate
        n = int(round(length * fs))
        nperseg = 2 ** int(np.floor(np.log2(n / 4)))
        data = np.asarray(piece.data, float)
        for start in range(0, data.size - n + 1, n // 2):
            t0 = piece.stats.starttime + start / fs
            try:
                resp = inv.get_response(piece.id, t0)
            except Exception as exc:
                raise ConfigError(f"{response}: does not give a response for {piece.id} at {t0} ({exc})") from None
            f, p = scipy.signal.welch(data[start:start + n], fs=fs, nperseg=nperseg, noverlap=3 * nperseg // 4,
                                      detrend="linear", window="hann")
            key = (id(resp), f.size)
            if key not in responses:
                r = np.abs(resp.get_evalresp_response_for_frequencies(f[1:], output="ACC")) ** 2
                responses[key] = np.concatenate([[np.inf], r])
            psds.append(p / responses[key])
    return f, psds


def _octave_smoothed(f: np.ndarray, psds: np.ndarray, fs: float) -> tuple[np.ndarray, np.ndarray]:
    """Mean *power* over one octave [fc/sqrt 2, fc sqrt 2] at centres fc = 2^(k/8) Hz: those whose octave holds
    at least four bins above the lowest and ends below Nyquist."""
    df = f[1] - f[0]
    k = np.arange(np.ceil(8 * np.log2(4 * df * np.sqrt(2))), np.floor(8 * np.log2(fs / 2 / np.sqrt(2))) + 1)
    centres = 2.0 ** (k / 8)
    out = np.empty((psds.shape[0], centres.size))
    for i, fc in enumerate(centres):
        sel = (f >= fc / np.sqrt(2)) & (f <= fc * np.sqrt(2))
        out[:, i] = psds[:, sel].mean(axis=1)
    return centres, out


MAX_RECORD_S = 7200.0  #: at most this much of the record is used (a day at 1024 Hz would be 700 MB)


def miniseed_displacement(path, response: str, fs: float, max_s: float = MAX_RECORD_S) -> np.ndarray:
    """Displacement (m) at fs from the first trace of a MiniSEED file, response removed (its first max_s s)."""
    import obspy

    try:
        st = obspy.read(str(path))
    except Exception as exc:
        raise ConfigError(f"{path}: not a readable MiniSEED file ({exc})") from None
    if len(st) == 0:
        raise ConfigError(f"{path}: no trace in the file")
    tr = st.merge(fill_value="interpolate")[0]
    tr.trim(tr.stats.starttime, tr.stats.starttime + max_s)
    if response:
        try:
            inv = obspy.read_inventory(str(response))
        except Exception as exc:
            raise ConfigError(f"{response}: not a readable response file ({exc})") from None
        tr.remove_response(inventory=inv, output="DISP", pre_filt=[0.002, 0.004, 0.45 * tr.stats.sampling_rate,
                                                                     0.5 * tr.stats.sampling_rate])
    tr.detrend("linear")
    if tr.stats.sampling_rate != fs:
        tr.resample(fs) if fs > tr.stats.sampling_rate else tr.resample(fs, no_filter=False)
    return np.asarray(tr.data, float)
