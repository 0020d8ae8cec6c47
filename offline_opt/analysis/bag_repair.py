"""``etiso bag repair``: make a bag whole again after its recorder was killed.

The recorder writes ``metadata.yaml`` only when it closes the bag, so a bag
cut short by a crash (SIGKILL, power loss) has an MCAP file without its
summary and index and no metadata: it never looks whole.  Its complete
chunks are still there (the recorder flushes every ``flush_s`` = 0.5 s and at
every 1 MiB chunk).  Repair reads the MCAP as a stream (``mcap``'s
StreamReader, no index needed), keeps every message up to the last complete
record, and writes them again with rosbags into a new MCAP with its index
plus ``metadata.yaml``.  The damaged file is kept beside it, renamed
``<name>.mcap.damaged``; nothing is deleted.  What a repaired bag lacks is the
run information (config, filters) that only the closing metadata carried:
give it again with ``--config`` and ``--filters`` (it goes into custom_data),
or to ``etiso analyze``.

Examples
--------
Run from a shell::

    etiso bag repair bags/cut_run --config omnisens --filters out/omnisens/filters.json
"""
from __future__ import annotations

import json
import shutil
import tempfile
from pathlib import Path

from offline_opt.config import ConfigError


def salvage(mcap_path: Path):
    """(schemas, channels, messages, error) read from the start of a possibly truncated MCAP.

    ``messages`` is a list of (channel_id, log_time, data); ``error`` says why
    reading stopped early ('' if the file was read to its end).
    """
    from mcap.records import Channel, Message, Schema
    from mcap.stream_reader import StreamReader

    schemas, channels, messages, error = {}, {}, [], ""
    with open(mcap_path, "rb") as f:
        try:
            for record in StreamReader(f, validate_crcs=True).records:
                if isinstance(record, Schema):
                    schemas[record.id] = record
                elif isinstance(record, Channel):
                    channels[record.id] = record
                elif isinstance(record, Message):
                    messages.append((record.channel_id, record.log_time, bytes(record.data)))
        except Exception as exc:  # a truncated chunk or record: everything before it is kept
            error = f"{type(exc).__name__}: {exc}" if str(exc) else \
                f"{type(exc).__name__}: the file ends inside a record (a write cut short)"
    return schemas, channels, messages, error


def repair(bag, config: str | None = None, filters: str | None = None, force: bool = False) -> dict:
    """Rebuild ``bag``'s MCAP index and metadata.yaml from what the MCAP holds; a report."""
    from rosbags.rosbag2 import StoragePlugin, Writer

    from .bag_io import typestore_with_schema

    bag = Path(bag)
    if not bag.is_dir():
        raise ConfigError(f"{bag}: not a bag folder")
    if (bag / "metadata.yaml").exists() and not force:
        raise ConfigError(f"{bag}: has its metadata.yaml, so it was closed whole; nothing to repair "
                          f"(--force rebuilds it anyway)")
    files = sorted(bag.glob("*.mcap"))
    if len(files) != 1:
        raise ConfigError(f"{bag}: expected one .mcap file, found {len(files)}")
    mcap_path = files[0]
    damaged = mcap_path.with_name(mcap_path.name + ".damaged")
    if damaged.exists():
        raise ConfigError(f"{damaged}: an earlier repair's copy is in the way (move it first)")
    schemas, channels, messages, error = salvage(mcap_path)
    if not channels:
        raise ConfigError(f"{mcap_path}: no channel could be read ({error or 'empty file'})")
    store = typestore_with_schema()
    with tempfile.TemporaryDirectory(prefix=".repair-", dir=bag.parent) as tmp:
        # rosbags names the MCAP after its folder, and metadata.yaml names that file: stage the new bag
        # in a folder named for the MCAP that is there, whatever the bag's own folder is called
        staged = Path(tmp) / mcap_path.stem
        with Writer(staged, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
            if config or filters:
                writer.set_custom_data("et_isolation.run", json.dumps(
                    {"config": config, "filters": str(Path(filters).resolve()) if filters else None,
                     "repaired": True}))
            conns = {}
            for cid, ch in channels.items():
                msgtype = schemas[ch.schema_id].name if ch.schema_id in schemas else None
                if msgtype is None:
                    continue
                conns[cid] = writer.add_connection(ch.topic, msgtype, typestore=store)
            counts: dict[str, int] = {}
            for cid, t, data in messages:
                if cid in conns:
                    writer.write(conns[cid], t, data)
                    counts[channels[cid].topic] = counts.get(channels[cid].topic, 0) + 1
        new_mcap = next(staged.glob("*.mcap"))
        mcap_path.rename(damaged)
        shutil.move(str(new_mcap), str(mcap_path))
        shutil.move(str(staged / "metadata.yaml"), str(bag / "metadata.yaml"))
    last = max((t for _c, t, _d in messages), default=0)
    return {"bag": str(bag), "messages": len(messages), "per_topic": counts, "last_log_time_s": last / 1e9,
            "stopped_because": error or "read to the end", "damaged_copy": str(damaged)}
