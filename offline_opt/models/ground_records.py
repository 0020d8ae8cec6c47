"""Real seismometer records (MiniSEED + response): a percentile ground ASD via obspy's PPSD, and a
displacement series for playback (:func:`miniseed_displacement`).

This is the path the paper took with the GIGS seismometer at LNGS: a
probabilistic PSD (McNamara & Buland 2004) over many windows of the record,
then a percentile of it.  obspy's PPSD returns acceleration PSD in dB re
1 (m/s^2)^2/Hz; we convert to displacement ASD in m/sqrt(Hz).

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
    from obspy.signal import PPSD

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
        raise ConfigError(f"{mseed}: record of {duration:.0f} s is too short for a PPSD")
    try:
        ppsd = PPSD(tr.stats, metadata=inv, ppsd_length=length, overlap=0.5)
        ppsd.add(st)
    except Exception as exc:
        raise ConfigError(f"{response}: does not give a response for {tr.id} ({exc})") from None
    if not ppsd.times_processed:
        raise ConfigError(f"{mseed}: no segment of {tr.id} could be processed")
    periods, psd_db = ppsd.get_percentile(percentile=percentile)
    f = 1.0 / np.asarray(periods)
    order = np.argsort(f)
    f, psd_db = f[order], np.asarray(psd_db)[order]
    disp = 10 ** (psd_db / 20.0) / (2 * np.pi * f) ** 2
    return GroundAsd(tr.id, float(percentile), f, disp, len(ppsd.times_processed), float(length))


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
