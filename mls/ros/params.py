"""ROS parameters of the mls nodes: one declaration list per node, checked before rcl sees them.

Every node takes ``system_config`` (the system YAML, default config/system.yaml) and its own
parameters, declared here as :class:`Param` lists in the node modules. A ``--params-file`` is
checked against those declarations before ``rclpy.init`` so that an unknown key, or a type that rcl
would refuse (``rate: 100`` for a float), is one clear error naming the file, node and key —
rcl's own message for these is a long exception.
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import yaml
from rcl_interfaces.msg import ParameterDescriptor

from mls.config import SystemConfig, default_system_path, load_system
from mls.errors import MlsError


class ParameterError(MlsError):
    """A node parameter (file or value) is invalid; the message names the file, node and key."""


@dataclass(frozen=True)
class Param:
    name: str
    default: Any
    description: str
    read_only: bool = False


SYSTEM_CONFIG = Param("system_config", "", "system YAML (empty: config/system.yaml)", read_only=True)


def _kind(v: Any) -> str:
    if isinstance(v, bool):
        return "bool"
    if isinstance(v, int):
        return "int"
    if isinstance(v, float):
        return "float"
    if isinstance(v, str):
        return "str"
    if isinstance(v, list):
        return "list of " + (_kind(v[0]) if v else "any")
    return type(v).__name__


def check_params_file(path: str | Path, node_name: str, params: list[Param]) -> None:
    """Check the sections of a ROS params file that apply to ``node_name`` (and ``/**``)."""
    p = Path(path)
    try:
        doc = yaml.safe_load(p.read_text()) or {}
    except FileNotFoundError:
        raise ParameterError(f"{p}: parameter file not found") from None
    except yaml.YAMLError as exc:
        raise ParameterError(f"{p}: not valid YAML ({exc})") from None
    known = {q.name: q for q in [SYSTEM_CONFIG, *params]}
    for section, body in doc.items():
        name = str(section).strip("/").split("/")[-1]
        if section not in ("/**", "**") and name != node_name:
            continue
        if not isinstance(body, dict) or "ros__parameters" not in body:
            raise ParameterError(f"{p}: section '{section}' needs a 'ros__parameters' mapping")
        for key, value in _flatten(body["ros__parameters"] or {}).items():
            q = known.get(key)
            if q is None:
                if section in ("/**", "**"):
                    continue
                raise ParameterError(f"{p}: unknown parameter '{key}' for node '{node_name}' "
                                     f"(known: {', '.join(sorted(known))})")
            want, got = _kind(q.default), _kind(value)
            if want == "float" and got == "int":
                raise ParameterError(f"{p}: '{node_name}.{key}' must be a float: write {value}.0")
            if want != got and not (want.startswith("list") and got.startswith("list")):
                raise ParameterError(f"{p}: '{node_name}.{key}' must be {want}, got {got} ({value!r})")


def _flatten(d: dict, prefix: str = "") -> dict:
    out = {}
    for k, v in d.items():
        key = f"{prefix}{k}"
        if isinstance(v, dict):
            out.update(_flatten(v, key + "."))
        else:
            out[key] = v
    return out


def params_files(argv: list[str]) -> list[str]:
    out = []
    for i, a in enumerate(argv):
        if a == "--params-file" and i + 1 < len(argv):
            out.append(argv[i + 1])
    return out


def declare(node, params: list[Param]) -> dict[str, Any]:
    """Declare ``system_config`` and ``params`` on the node; return their values."""
    values = {}
    for q in [SYSTEM_CONFIG, *params]:
        try:
            node.declare_parameter(q.name, q.default, ParameterDescriptor(description=q.description,
                                                                          read_only=q.read_only))
        except Exception as exc:  # InvalidParameterTypeException and friends
            raise ParameterError(f"node '{node.get_name()}': parameter '{q.name}': {exc}") from None
        values[q.name] = node.get_parameter(q.name).value
    return values


def system_config(values: dict[str, Any]) -> SystemConfig:
    path = values.get("system_config") or str(default_system_path())
    return load_system(path)


def value_from_args(argv: list[str], node_name: str, key: str, default: Any = None) -> Any:
    """A parameter's value as the command line gives it (``-p key:=v`` wins over --params-file
    sections for the node or ``/**``), before the node exists (e.g. to choose its executor)."""
    value = default
    for f in params_files(argv):
        try:
            doc = yaml.safe_load(Path(f).read_text()) or {}
        except (OSError, yaml.YAMLError):
            continue
        for section, body in doc.items():
            name = str(section).strip("/").split("/")[-1]
            if section in ("/**", "**") or name == node_name:
                flat = _flatten((body or {}).get("ros__parameters") or {})
                if key in flat:
                    value = flat[key]
    for i, a in enumerate(argv):
        if a == "-p" and i + 1 < len(argv):
            k, _, v = argv[i + 1].partition(":=")
            if k in (key, f"{node_name}:{key}"):
                value = yaml.safe_load(v)
    return value
