"""Strict YAML configuration loading into frozen, keyword-only dataclasses.

Every configuration of the project is a YAML file next to the code that reads
it.  It is parsed with :func:`yaml.safe_load` and mapped field by field onto a
frozen dataclass; an unknown key, a missing key or a value of the wrong type
raises :class:`ConfigError`, whose message names the file and the dotted key.

A section whose dataclass has a ``sources`` field (:class:`Sources`) must say
where each of its numbers comes from: ``sources`` maps every numeric field to a
line that begins with ``checked:`` (a public figure that was read, and where) or
``assumed:`` (ours, with the reason).  A number without one, or a source for a
field that does not exist, is an error naming the key.

Examples
--------
>>> import dataclasses
>>> @dataclasses.dataclass(frozen=True, kw_only=True)
... class Mass:
...     m: float
>>> load_mapping(Mass, {"m": 2.0}, where="example.yaml").m
2.0
>>> load_mapping(Mass, {"m": 2.0, "q": 1.0}, where="example.yaml")
Traceback (most recent call last):
...
offline_opt.errors.ConfigError: example.yaml: q: unknown key (allowed: m)
"""
from __future__ import annotations

import dataclasses
import math
import types
import typing
from pathlib import Path

import yaml

from .errors import ConfigError

__all__ = ["ConfigError", "Sources", "load_mapping", "read_yaml", "require_asd_table", "require_positive"]


SOURCE_KINDS = ("checked:", "assumed:")


@dataclasses.dataclass(frozen=True)
class Sources:
    """Where each number of a configuration section comes from: field -> "checked: ..." or "assumed: ..."."""

    items: tuple = ()

    def get(self, key: str, default: str = "") -> str:
        return dict(self.items).get(key, default)

    def as_dict(self) -> dict:
        return dict(self.items)

    def __contains__(self, key) -> bool:
        return key in dict(self.items)


def _sources(value, where: str, key: str) -> Sources:
    if not isinstance(value, dict):
        raise _fail(where, key, f"expected a mapping of field -> source line, got {type(value).__name__}")
    for k, v in value.items():
        if not isinstance(v, str) or not v.startswith(SOURCE_KINDS):
            raise _fail(where, f"{key}.{k}", f"must be a line beginning with 'checked:' or 'assumed:', got {v!r}")
    return Sources(tuple(sorted(value.items())))


def _is_number_like(value) -> bool:
    if isinstance(value, bool):
        return False
    if isinstance(value, (int, float)):
        return True
    return isinstance(value, tuple) and bool(value) and all(_is_number_like(v) for v in value)


def _require_sources(obj, where: str, prefix: str) -> None:
    """Every number of ``obj`` (and every nested section without sources of its own) has a source line."""
    sources = obj.sources
    names = {f.name for f in dataclasses.fields(obj)} - {"sources"}
    dotted = f"{prefix}.sources" if prefix else "sources"
    for key in sources.as_dict():
        if key not in names:
            raise _fail(where, f"{dotted}.{key}", f"no such field to source (fields: {', '.join(sorted(names))})")
    # A value the file does not set takes its default's source from the code (the class's DEFAULT_SOURCES).
    fields = {f.name: f for f in dataclasses.fields(obj)}
    code_sources = getattr(type(obj), "DEFAULT_SOURCES", {})
    for name in sorted(names):
        value = getattr(obj, name)
        nested = dataclasses.is_dataclass(value) and not any(f.name == "sources" for f in dataclasses.fields(value))
        at_default = fields[name].default is not dataclasses.MISSING and value == fields[name].default
        if name in code_sources and at_default:
            continue
        if (_is_number_like(value) or nested) and name not in sources:
            raise _fail(where, f"{dotted}.{name}", "missing: every number says where it comes from ('checked: ...' "
                                                   "with the public figure read, or 'assumed: ...' with the reason)")


def _fail(where: str, key: str, reason: str) -> ConfigError:
    return ConfigError(f"{where}: {key}: {reason}" if key else f"{where}: {reason}")


def _convert(tp, value, where: str, key: str):
    origin = typing.get_origin(tp)
    if tp is Sources:
        return _sources(value, where, key)
    if dataclasses.is_dataclass(tp):
        if not isinstance(value, dict):
            raise _fail(where, key, f"expected a mapping, got {type(value).__name__}")
        return load_mapping(tp, value, where=where, prefix=key)
    if origin in (typing.Union, types.UnionType):
        args = typing.get_args(tp)
        if value is None and type(None) in args:
            return None
        errors: list[ConfigError] = []
        for arg in args:
            if arg is type(None):
                continue
            try:
                return _convert(arg, value, where, key)
            except ConfigError as exc:
                errors.append(exc)
        if len(errors) == 1:
            raise errors[0]
        raise _fail(where, key, f"no allowed type matches {value!r}")
    if origin is tuple:
        args = typing.get_args(tp)
        if not isinstance(value, (list, tuple)):
            raise _fail(where, key, f"expected a list, got {type(value).__name__}")
        if len(args) == 2 and args[1] is Ellipsis:
            return tuple(_convert(args[0], v, where, f"{key}[{i}]") for i, v in enumerate(value))
        if len(args) != len(value):
            raise _fail(where, key, f"expected {len(args)} items, got {len(value)}")
        return tuple(_convert(a, v, where, f"{key}[{i}]") for i, (a, v) in enumerate(zip(args, value)))
    if origin is typing.Literal:
        allowed = typing.get_args(tp)
        if value not in allowed:
            raise _fail(where, key, f"must be one of {list(allowed)}, got {value!r}")
        return value
    if tp is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            hint = " (write floats as 5.0e-6: YAML reads 5e-6 as a string)" if isinstance(value, str) else ""
            raise _fail(where, key, f"expected a number, got {value!r}{hint}")
        value = float(value)
        if not math.isfinite(value):
            raise _fail(where, key, f"must be finite, got {value!r}")
        return value
    if tp is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise _fail(where, key, f"expected an integer, got {value!r}")
        return value
    if tp is str:
        if not isinstance(value, str):
            raise _fail(where, key, f"expected a string, got {value!r}")
        return value
    if tp is bool:
        if not isinstance(value, bool):
            raise _fail(where, key, f"expected true or false, got {value!r}")
        return value
    raise TypeError(f"unsupported config field type {tp!r}")


def load_mapping(cls, mapping: dict, *, where: str, prefix: str = ""):
    """Build dataclass ``cls`` from ``mapping``, rejecting unknown or missing keys.

    After construction the instance's optional ``validate(where, prefix)``
    method is called so that each class checks its own physical constraints.
    """
    if not isinstance(mapping, dict):
        raise _fail(where, prefix, f"expected a mapping, got {type(mapping).__name__}")
    hints = typing.get_type_hints(cls)
    fields = {f.name: f for f in dataclasses.fields(cls)}
    for key in mapping:
        if key not in fields:
            dotted = f"{prefix}.{key}" if prefix else str(key)
            raise _fail(where, dotted, f"unknown key (allowed: {', '.join(fields)})")
    kwargs = {}
    for name, field in fields.items():
        dotted = f"{prefix}.{name}" if prefix else name
        if name not in mapping:
            if field.default is dataclasses.MISSING and field.default_factory is dataclasses.MISSING:
                raise _fail(where, dotted, "missing required key")
            continue
        kwargs[name] = _convert(hints[name], mapping[name], where, dotted)
    obj = cls(**kwargs)
    if "sources" in fields and fields["sources"].type in (Sources, "Sources"):
        _require_sources(obj, where, prefix)
    validate = getattr(obj, "validate", None)
    if validate is not None:
        validate(where, prefix)
    return obj


def require_positive(where: str, prefix: str, obj, *names: str) -> None:
    """Raise :class:`ConfigError` unless every named attribute of ``obj`` is > 0."""
    for name in names:
        value = getattr(obj, name)
        if not value > 0:
            dotted = f"{prefix}.{name}" if prefix else name
            raise _fail(where, dotted, f"must be > 0, got {value!r}")


def require_asd_table(where: str, prefix: str, freq_name: str, asd_name: str, freq_hz, asd) -> None:
    """Check a table: same length, >= 2 points, increasing positive frequencies, finite positive values."""
    fk = f"{prefix}.{freq_name}" if prefix else freq_name
    ak = f"{prefix}.{asd_name}" if prefix else asd_name
    if len(freq_hz) != len(asd):
        raise _fail(where, ak, f"has {len(asd)} points but {fk} has {len(freq_hz)}")
    if len(freq_hz) < 2:
        raise _fail(where, ak, "needs at least 2 points")
    for i, (f, a) in enumerate(zip(freq_hz, asd)):
        if not (math.isfinite(f) and f > 0):
            raise _fail(where, f"{fk}[{i}]", f"must be a finite positive frequency, got {f!r}")
        if not math.isfinite(a):
            raise _fail(where, f"{ak}[{i}]", f"must be finite, got {a!r}")
        if a <= 0:
            raise _fail(where, f"{ak}[{i}]", f"must be > 0, got {a!r}")
    if any(b <= a for a, b in zip(freq_hz, freq_hz[1:])):
        raise _fail(where, fk, "frequencies must be strictly increasing")


def read_json_table(path, asd_key: str, made_by: str, where: str = "", key: str = ""):
    """The (freq_hz, values) lists of a JSON table file (``freq_hz`` and ``asd_key``) as float arrays.

    ``made_by`` names the command that writes such files, for the message when the keys are not there;
    ``where`` and ``key`` (the configuration file and key that named it) prefix a file that cannot be read.
    The caller checks the values (:func:`require_asd_table`).
    """
    import json

    import numpy as np

    path = Path(path)
    try:
        doc = json.loads(path.read_text())
    except OSError as exc:
        named = f"{where or path}: {key + ': ' if key else ''}"
        raise ConfigError(f"{named}cannot read {path} ({exc.strerror or exc})") from None
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise ConfigError(f"{path}: not valid JSON ({exc})") from None
    if not isinstance(doc, dict) or "freq_hz" not in doc or asd_key not in doc:
        raise ConfigError(f"{path}: expected the JSON of {made_by} (keys freq_hz, {asd_key})")
    try:
        return np.asarray(doc["freq_hz"], float), np.asarray(doc[asd_key], float)
    except (TypeError, ValueError):
        raise ConfigError(f"{path}: freq_hz, {asd_key}: not lists of numbers") from None


def read_yaml(path: str | Path) -> dict:
    """Read a YAML file safely; errors name the file."""
    path = Path(path)
    try:
        text = path.read_text()
    except OSError as exc:
        raise ConfigError(f"{path}: cannot read ({exc.strerror or exc})") from None
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        raise ConfigError(f"{path}: not valid YAML ({exc})") from None
    if not isinstance(data, dict):
        raise ConfigError(f"{path}: expected a mapping at top level, got {type(data).__name__}")
    return data
