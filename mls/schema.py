"""Declarative validation of the project's YAML files (system, scenario, calibration, fields).

Every key carries its unit as a suffix (``_m``, ``_deg``, ``_s``, ``_hz``, ...). A schema is a
nested dict of :class:`Field` (a leaf) and dicts (sections). :func:`validate` returns a plain nested
dict with defaults filled in, or raises :class:`SchemaError` whose message names the file and the
dotted key: an unknown key, a key whose unit suffix is wrong (``rate_khz`` where ``rate_hz`` is
meant), a missing required key, a wrong type, a non-finite number or a value out of range.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable

import yaml

from mls.errors import MlsError

#: Unit suffixes the project uses in key names; a key stem with another suffix is a unit error.
UNIT_SUFFIXES = (
    "m", "mm", "cm", "km", "deg", "rad", "s", "ms", "us", "ns", "hz", "khz", "mps", "m_s",
    "mps2", "ppm", "t", "ut", "nt", "g", "mg", "dps", "dph", "deg_s", "deg_h", "deg_rth",
    "deg_rthz", "m_s_rth", "mps_rth", "m_s2", "pct", "min", "h", "lsb",
)

_MISSING = object()


class SchemaError(MlsError, ValueError):
    """A YAML document does not match its schema; the message names the file and key."""


@dataclass(frozen=True)
class Field:
    """One leaf of a schema.

    kind: 'float', 'int', 'bool', 'str', 'vec3' (three floats), 'list' (any list),
    'floats' (list of floats), 'any', or a callable that converts/validates and raises ValueError.
    """

    kind: str | Callable[[Any], Any]
    default: Any = _MISSING
    min: float | None = None
    max: float | None = None
    choices: tuple | None = None
    doc: str = ""
    nullable: bool = False

    @property
    def required(self) -> bool:
        return self.default is _MISSING


@dataclass(frozen=True)
class ListOf:
    """A list whose items each follow a sub-schema (a dict of Fields/sections)."""

    schema: dict
    default: Any = field(default_factory=list)
    min_items: int = 0
    doc: str = ""


@dataclass(frozen=True)
class MapOf:
    """A mapping of free names to items that follow a sub-schema."""

    schema: dict
    default: Any = field(default_factory=dict)
    doc: str = ""


def _stem(key: str) -> str:
    for suf in sorted(UNIT_SUFFIXES, key=len, reverse=True):
        if key.endswith("_" + suf):
            return key[: -len(suf) - 1]
    return key


def _where(source: str, path: str) -> str:
    return f"{source}: '{path}'" if path else source


def _check_number(value: Any, f: Field, source: str, path: str, integer: bool) -> float | int:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        if isinstance(value, str):
            raise SchemaError(
                f"{_where(source, path)}: expected a number, got the text {value!r}"
                " (units belong in the key name, not the value)"
            )
        raise SchemaError(f"{_where(source, path)}: expected a number, got {type(value).__name__}")
    if integer and not float(value).is_integer():
        raise SchemaError(f"{_where(source, path)}: expected an integer, got {value!r}")
    if not math.isfinite(float(value)):
        raise SchemaError(f"{_where(source, path)}: must be a finite number, got {value!r}")
    if f.min is not None and value < f.min:
        raise SchemaError(f"{_where(source, path)}: {value!r} is below the minimum {f.min}")
    if f.max is not None and value > f.max:
        raise SchemaError(f"{_where(source, path)}: {value!r} is above the maximum {f.max}")
    return int(value) if integer else float(value)


def _leaf(value: Any, f: Field, source: str, path: str) -> Any:
    if value is None and f.nullable:
        return None
    kind = f.kind
    if callable(kind):
        try:
            return kind(value)
        except (ValueError, TypeError) as exc:
            raise SchemaError(f"{_where(source, path)}: {exc}") from None
    if kind == "float":
        return _check_number(value, f, source, path, integer=False)
    if kind == "int":
        return _check_number(value, f, source, path, integer=True)
    if kind == "bool":
        if not isinstance(value, bool):
            raise SchemaError(f"{_where(source, path)}: expected true or false, got {value!r}")
        return value
    if kind == "str":
        if not isinstance(value, str):
            raise SchemaError(f"{_where(source, path)}: expected text, got {value!r}")
        if f.choices and value not in f.choices:
            raise SchemaError(
                f"{_where(source, path)}: {value!r} is not one of {', '.join(map(str, f.choices))}"
            )
        return value
    if kind in ("vec3", "floats"):
        if not isinstance(value, (list, tuple)):
            raise SchemaError(f"{_where(source, path)}: expected a list of numbers, got {value!r}")
        if kind == "vec3" and len(value) != 3:
            raise SchemaError(f"{_where(source, path)}: expected 3 numbers [x, y, z], got {len(value)}")
        plain = Field("float", min=f.min, max=f.max)
        return [_check_number(v, plain, source, f"{path}[{i}]", False) for i, v in enumerate(value)]
    if kind == "list":
        if not isinstance(value, list):
            raise SchemaError(f"{_where(source, path)}: expected a list, got {value!r}")
        return value
    if kind == "any":
        return value
    raise AssertionError(f"unknown schema kind {kind!r}")


def _defaults(schema: dict) -> dict:
    out: dict = {}
    for key, spec in schema.items():
        if isinstance(spec, dict):
            out[key] = _defaults(spec)
        elif isinstance(spec, (ListOf, MapOf)):
            out[key] = spec.default() if callable(spec.default) else spec.default
        elif not spec.required:
            out[key] = spec.default
    return out


def validate(doc: Any, schema: dict, source: str = "<yaml>", path: str = "") -> dict:
    """Check ``doc`` against ``schema`` and return it with defaults filled in."""
    if doc is None:
        doc = {}
    if not isinstance(doc, dict):
        raise SchemaError(f"{_where(source, path)}: expected a mapping of keys, got {type(doc).__name__}")
    out: dict = {}
    for key in doc:
        if key not in schema:
            full = f"{path}.{key}" if path else str(key)
            near = [k for k in schema if _stem(k) == _stem(str(key))]
            if near:
                raise SchemaError(
                    f"{source}: '{full}' has the wrong unit: expected '{near[0]}'"
                )
            known = ", ".join(sorted(schema)) or "(none)"
            raise SchemaError(f"{source}: unknown key '{full}' (known here: {known})")
    for key, spec in schema.items():
        full = f"{path}.{key}" if path else key
        value = doc.get(key, _MISSING)
        if isinstance(spec, dict):
            out[key] = validate(value if value is not _MISSING else {}, spec, source, full)
        elif isinstance(spec, ListOf):
            if value is _MISSING:
                out[key] = spec.default() if callable(spec.default) else list(spec.default)
                continue
            if not isinstance(value, list):
                raise SchemaError(f"{_where(source, full)}: expected a list, got {type(value).__name__}")
            if len(value) < spec.min_items:
                raise SchemaError(f"{_where(source, full)}: needs at least {spec.min_items} entries")
            out[key] = [validate(item, spec.schema, source, f"{full}[{i}]") for i, item in enumerate(value)]
        elif isinstance(spec, MapOf):
            if value is _MISSING:
                out[key] = spec.default() if callable(spec.default) else dict(spec.default)
                continue
            if not isinstance(value, dict):
                raise SchemaError(f"{_where(source, full)}: expected a mapping, got {type(value).__name__}")
            out[key] = {name: validate(item, spec.schema, source, f"{full}.{name}") for name, item in value.items()}
        else:
            if value is _MISSING:
                if spec.required:
                    raise SchemaError(f"{source}: missing required key '{full}'")
                out[key] = spec.default
            else:
                out[key] = _leaf(value, spec, source, full)
    return out


def defaults(schema: dict) -> dict:
    """The document a schema gives when every optional key takes its default."""
    return _defaults(schema)


def load_yaml(path: str | Path) -> Any:
    """Read a YAML file; a missing file or a syntax error is a :class:`SchemaError` naming it."""
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise SchemaError(f"{p}: file not found") from None
    except OSError as exc:
        raise SchemaError(f"{p}: cannot read ({exc.strerror})") from None
    return parse_yaml(text, str(p))


def parse_yaml(text: str, source: str = "<yaml>") -> Any:
    try:
        return yaml.safe_load(text)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f" line {mark.line + 1}" if mark is not None else ""
        raise SchemaError(f"{source}:{where} is not valid YAML ({getattr(exc, 'problem', exc)})") from None
