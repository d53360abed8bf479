"""Vehicles, tires, surfaces and roads from TOML or JSON files, and presets written as files.

A parameter file holds the fields of one dataclass — :class:`~tire_env.params.VehicleParams`
(with its ``[tire]``, ``[wheel]``, ``[brake]``, ``[motor]``, ``[suspension]`` tables),
:class:`~tire_env.params.TireParams`, :class:`~tire_env.surfaces.Surface` or
:class:`~tire_env.surfaces.Road` (``[[segments]]`` of ``start`` and ``surface``) — by their
field names, in SI units. Keys left out keep the class default, or the values of the
preset named by ``base``::

    # my_car.toml
    base = "passenger_car"      # start from this preset
    total_mass = 1800.0
    [tire]
    radius = 0.33

A table may instead name another file (``tire = "my_tire.toml"``, relative to this one);
a road segment's ``surface`` is a catalogue name, a table or a file. The loader walks the
dataclass fields, so every field a class has is a key and a new field is one too.

Every value is checked by the dataclass itself: a bad file raises one
:class:`ValueError` that names the file, the key and the dataclass's own message; an
unknown key is named with the closest valid ones ("did you mean").

Use: ``gym.make("tire_env/ABS-v0", vehicle="my_car.toml", surface="my_ice.toml")``,
``tire-env compare --vehicle my_car.toml`` and ``tire-env params --vehicle passenger_car
--dump my_car.toml`` to start from a preset (see docs/controllers-and-rl.md).
"""

from __future__ import annotations

import dataclasses
import difflib
import json
import math
import os
import sys
import typing
from pathlib import Path
from typing import Any

from tire_env.params import VEHICLES, TireParams, VehicleParams
from tire_env.surfaces import SURFACES, Road, Surface

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover - Python 3.10
    import tomli as tomllib

SUFFIXES = (".toml", ".json")
"""File name endings read as parameter files."""

PathLike = str | os.PathLike

_BASES: dict[type, Any] = {VehicleParams: VEHICLES, Surface: SURFACES}


def is_param_file(value: Any) -> bool:
    """True for an ``os.PathLike`` or a string ending in ``.toml``/``.json``."""
    if isinstance(value, os.PathLike):
        return True
    return isinstance(value, str) and value.lower().endswith(SUFFIXES)


# ---- reading ---------------------------------------------------------------------------------
def read_file(path: PathLike) -> dict[str, Any]:
    """The table a TOML or JSON file holds (by its ending).

    Raises:
        FileNotFoundError: no such file.
        ValueError: not parseable, or not a table at the top level.
    """
    p = Path(path)
    suffix = p.suffix.lower()
    if suffix not in SUFFIXES:
        raise ValueError(f"parameter file {str(p)!r} must end in .toml or .json")
    if not p.is_file():
        raise FileNotFoundError(f"parameter file {str(p)!r} does not exist")
    text = p.read_text(encoding="utf-8")
    try:
        data = tomllib.loads(text) if suffix == ".toml" else json.loads(text)
    except (tomllib.TOMLDecodeError, json.JSONDecodeError) as err:
        kind = "TOML" if suffix == ".toml" else "JSON"
        raise ValueError(f"{p}: not valid {kind}: {err}") from None
    if not isinstance(data, dict):
        raise ValueError(f"{p}: the file must hold a table of keys, got a "
                         f"{type(data).__name__}")
    return data


def _hints(cls: type) -> dict[str, Any]:
    return typing.get_type_hints(cls)


def _dataclass_of(tp: Any) -> type | None:
    """The dataclass a field holds (``X`` or ``X | None``), else None."""
    if dataclasses.is_dataclass(tp) and isinstance(tp, type):
        return tp
    args = [a for a in typing.get_args(tp) if a is not type(None)]
    if len(args) == 1 and dataclasses.is_dataclass(args[0]):
        return args[0]
    return None


def _unknown(key: str, where: str, valid: list[str], source: str) -> ValueError:
    close = difflib.get_close_matches(key, valid, n=3, cutoff=0.6)
    hint = (f"did you mean {' or '.join(repr(c) for c in close)}?" if close
            else f"valid keys: {', '.join(valid)}")
    return ValueError(f"{source}: unknown key {_join(where, key)!r}; {hint}")


def _join(where: str, key: str) -> str:
    return f"{where}.{key}" if where else key


def build(cls: type, data: Any, *, source: str = "<parameters>", where: str = "",
          base_dir: Path | None = None) -> Any:
    """An instance of dataclass ``cls`` from a table (nested tables for nested
    dataclasses), validated by the dataclass.

    Args:
        cls: the dataclass (:class:`VehicleParams`, :class:`TireParams`, :class:`Surface`,
            :class:`Road`, ...).
        data: the table; ``base`` (vehicles and surfaces) names the preset to start from.
        source: the file name, for messages.
        where: the key path of ``data`` in the file, for messages.
        base_dir: directory that file names in ``data`` are relative to.

    Raises:
        ValueError: an unknown key, a wrong kind of value or a value the dataclass refuses;
            the message names ``source`` and the key.
    """
    label = where or cls.__name__
    if cls is Road:
        return _build_road(data, source=source, where=where, base_dir=base_dir)
    if isinstance(data, str) and is_param_file(data):
        sub = _resolve(data, base_dir)
        return build(cls, read_file(sub), source=str(sub), base_dir=sub.parent)
    if not isinstance(data, dict):
        raise ValueError(f"{source}: {label} must be a table of {cls.__name__} fields or a "
                         f".toml/.json file name, got {data!r}")
    data = dict(data)
    fields = {f.name: f for f in dataclasses.fields(cls) if f.init}
    start: Any = None
    if "base" in data and cls in _BASES:
        presets = _BASES[cls]
        name = data.pop("base")
        if name not in presets:
            raise ValueError(f"{source}: {_join(where, 'base')}={name!r} is not valid; choose "
                             f"one of {sorted(presets)}")
        start = presets[name]
    valid = sorted(fields) + (["base"] if cls in _BASES else [])
    for key in data:
        if key not in fields:
            raise _unknown(key, where, valid, source)
    hints = _hints(cls)
    kwargs: dict[str, Any] = {}
    for name, value in data.items():
        sub_cls = _dataclass_of(hints[name])
        if sub_cls is not None and value is not None:
            if isinstance(value, dict) and start is not None:
                value = {**to_dict(getattr(start, name)), **value}
            value = build(sub_cls, value, source=source, where=_join(where, name),
                          base_dir=base_dir)
        elif isinstance(value, list):
            value = tuple(value)
        kwargs[name] = value
    try:
        if start is not None:
            return dataclasses.replace(start, **kwargs)
        return cls(**kwargs)
    except (ValueError, TypeError) as err:
        raise ValueError(f"{source}: {label}: {err}") from None


def _resolve(name: str, base_dir: Path | None) -> Path:
    p = Path(name)
    return p if p.is_absolute() or base_dir is None else base_dir / p


def _build_road(data: Any, *, source: str, where: str, base_dir: Path | None) -> Road:
    label = where or "Road"
    if isinstance(data, str) and is_param_file(data):
        sub = _resolve(data, base_dir)
        return _build_road(read_file(sub), source=str(sub), where="", base_dir=sub.parent)
    if not isinstance(data, dict):
        raise ValueError(f"{source}: {label} must be a table with [[segments]], got {data!r}")
    for key in data:
        if key != "segments":
            raise _unknown(key, where, ["segments"], source)
    segments = data.get("segments")
    if not isinstance(segments, list) or not segments:
        raise ValueError(f"{source}: {_join(where, 'segments')} must be a list of "
                         f"{{start, surface}} tables ([[segments]] in TOML)")
    pairs = []
    for i, seg in enumerate(segments):
        at = f"{_join(where, 'segments')}[{i}]"
        if not isinstance(seg, dict):
            raise ValueError(f"{source}: {at} must be a table of start and surface, got {seg!r}")
        for key in seg:
            if key not in ("start", "surface"):
                raise _unknown(key, at, ["start", "surface"], source)
        if "surface" not in seg:
            raise ValueError(f"{source}: {at}.surface is missing")
        surf = seg["surface"]
        if isinstance(surf, str) and not is_param_file(surf):
            if surf not in SURFACES:
                raise ValueError(f"{source}: {at}.surface={surf!r} is not valid; choose one of "
                                 f"{sorted(SURFACES)}, a table or a file")
            surface = SURFACES[surf]
        else:
            surface = build(Surface, surf, source=source, where=f"{at}.surface",
                            base_dir=base_dir)
        pairs.append((seg.get("start", 0.0), surface))
    try:
        return Road(pairs)
    except (ValueError, TypeError) as err:
        raise ValueError(f"{source}: {label}: {err}") from None


_CACHE: dict[tuple, Any] = {}


def load(cls: type, path: PathLike) -> Any:
    """An instance of ``cls`` from a TOML/JSON file (cached while the file is unchanged).

    A vehicle or surface with neither ``name`` nor ``base`` is named after the file (its
    stem); with ``base`` it keeps the preset's name, so a vehicle finds the preset's
    shipped load network (whose tire check refuses a changed contact geometry).
    """
    p = Path(path)
    try:
        stat = p.stat()
        key = (cls, str(p.resolve()), stat.st_mtime_ns, stat.st_size)
    except OSError:
        key = None
    if key is not None and key in _CACHE:
        return _CACHE[key]
    data = read_file(p)
    if cls in (VehicleParams, Surface) and "name" not in data and "base" not in data:
        data["name"] = p.stem
    obj = build(cls, data, source=str(p), base_dir=p.parent)
    if key is not None:
        _CACHE[key] = obj
    return obj


def load_vehicle(path: PathLike) -> VehicleParams:
    """A :class:`VehicleParams` from a file (see the module docstring)."""
    return load(VehicleParams, path)


def load_tire(path: PathLike) -> TireParams:
    """A :class:`TireParams` from a file."""
    return load(TireParams, path)


def load_surface(path: PathLike) -> Surface:
    """A :class:`Surface` from a file."""
    return load(Surface, path)


def load_road(path: PathLike) -> Road:
    """A :class:`Road` from a file (``[[segments]]`` of ``start`` and ``surface``)."""
    return load(Road, path)


# ---- writing ---------------------------------------------------------------------------------
def to_dict(obj: Any) -> Any:
    """A dataclass (or :class:`Road`) as plain tables, lists and scalars; ``None`` fields
    are left out (TOML has no null). Catalogue surfaces in a road are written by name."""
    if isinstance(obj, Road):
        segs = []
        for start, surf in obj.segments:
            named = SURFACES.get(surf.name) == surf
            segs.append({"start": float(start), "surface": surf.name if named else to_dict(surf)})
        return {"segments": segs}
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        out = {}
        for f in dataclasses.fields(obj):
            if not f.init:
                continue
            value = to_dict(getattr(obj, f.name))
            if value is not None:
                out[f.name] = value
        return out
    if isinstance(obj, tuple | list):
        return [to_dict(v) for v in obj]
    return obj


def _toml_value(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        if math.isnan(value):
            raise ValueError("NaN cannot be written to a parameter file")
        if math.isinf(value):
            return "inf" if value > 0 else "-inf"
        return repr(value)
    if isinstance(value, str):
        return json.dumps(value, ensure_ascii=False)
    if isinstance(value, list) and all(not isinstance(v, dict) for v in value):
        return "[" + ", ".join(_toml_value(v) for v in value) + "]"
    raise ValueError(f"cannot write {value!r} to TOML")


def _is_table_list(value: Any) -> bool:
    return isinstance(value, list) and bool(value) and all(isinstance(v, dict) for v in value)


def field_docs(obj: Any) -> dict[str, Any]:
    """The ``doc`` (unit and meaning) of each field of a dataclass, nested like
    :func:`to_dict` (for the comments of a TOML dump)."""
    if not dataclasses.is_dataclass(obj) or isinstance(obj, type):
        return {}
    out: dict[str, Any] = {}
    for f in dataclasses.fields(obj):
        value = getattr(obj, f.name)
        if dataclasses.is_dataclass(value):
            out[f.name] = field_docs(value)
        elif f.metadata.get("doc"):
            out[f.name] = f.metadata["doc"]
    return out


def to_toml(table: dict[str, Any], prefix: str = "", docs: dict[str, Any] | None = None) -> str:
    """A table as TOML text (scalars first, then sub-tables and arrays of tables); with
    ``docs`` (:func:`field_docs`) each value carries its unit and meaning as a comment."""
    docs = docs or {}
    lines = []
    for k, v in table.items():
        if isinstance(v, dict) or _is_table_list(v):
            continue
        note = docs.get(k)
        lines.append(f"{k} = {_toml_value(v)}" + (f"  # {note}" if isinstance(note, str)
                                                  else ""))
    for k, v in table.items():
        name = f"{prefix}.{k}" if prefix else k
        if isinstance(v, dict):
            sub = docs.get(k) if isinstance(docs.get(k), dict) else None
            lines += ["", f"[{name}]", to_toml(v, name, sub).strip("\n")]
        elif _is_table_list(v):
            for item in v:
                lines += ["", f"[[{name}]]", to_toml(item, name).strip("\n")]
    return "\n".join(lines).strip("\n") + "\n"


def dump(obj: Any, path: PathLike) -> Path:
    """Write a vehicle, tire, surface or road as TOML or JSON (by the file's ending)."""
    p = Path(path)
    suffix = p.suffix.lower()
    if suffix not in SUFFIXES:
        raise ValueError(f"--dump {str(p)!r} must end in .toml or .json")
    data = to_dict(obj)
    if suffix == ".json":
        text = json.dumps(data, indent=2) + "\n"
    else:
        kind = type(obj).__name__
        text = f"# {kind} for tire-env (SI units); load with tire_env.param_files.load\n" + \
            to_toml(data, docs=field_docs(obj))
    p.parent.mkdir(parents=True, exist_ok=True)
    p.write_text(text, encoding="utf-8")
    return p
