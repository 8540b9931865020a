"""The system configuration (``config/system.yaml``): geometry and noise every node and tool shares.

Required: ``gnss.antenna_lever_arm_m`` and ``gnss.baseline_body_m`` (base_link, metres). Everything
else is optional with the defaults below. Unknown keys, wrong unit suffixes and non-finite numbers
are a :class:`ConfigError` naming the file and key. Sections that a later part of mls adds are
declared here too, so the one file stays checkable.
"""
from __future__ import annotations

import copy
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import yaml

from mls.earth import MapOrigin
from mls.schema import Field, SchemaError, load_yaml, parse_yaml, validate


class ConfigError(SchemaError):
    """The system YAML is missing, malformed or does not match the schema."""


_ORIGIN = {
    "lat_deg": Field("float", min=-90.0, max=90.0),
    "lon_deg": Field("float", min=-180.0, max=180.0),
    "h_m": Field("float", default=0.0),
}

SYSTEM_SCHEMA: dict = {
    "map": {"origin": Field("any", default=None, nullable=True, doc="{lat_deg, lon_deg, h_m}")},
    "gnss": {
        "antenna_lever_arm_m": Field("vec3", doc="primary antenna reference point in base_link"),
        "baseline_body_m": Field("vec3", doc="primary -> secondary antenna in base_link"),
        "phase_centre_offset_m": Field("vec3", default=[0.0, 0.0, 0.0]),
        "datum": Field("str", default="WGS84"),
        "leap_seconds": Field("int", default=18, min=0, max=100),
    },
    "magnetometer": {
        "declination_deg": Field("float", default=0.0, min=-180, max=180),
        "hard_iron_t": Field("vec3", default=[0.0, 0.0, 0.0]),
        "mounting_rpy_deg": Field("vec3", default=[0.0, 0.0, 0.0]),
    },
    "hokuyo": {
        "scs_phase_s": Field("float", default=0.0, min=0.0, max=0.025),
    },
    "imu": {
        "gyro_arw_deg_rth": Field("float", default=0.3, min=0.0),
        "accel_vrw_m_s_rth": Field("float", default=0.03, min=0.0),
        "gyro_bias_instability_deg_h": Field("float", default=5.0, min=0.0),
        "accel_bias_instability_mg": Field("float", default=0.1, min=0.0),
        "gyro_bias_turn_on_deg_h": Field("float", default=5.0, min=0.0),
        "accel_bias_turn_on_mg": Field("float", default=1.0, min=0.0),
        "bias_correlation_time_s": Field("float", default=300.0, min=1.0),
        "latency_s": Field("float", default=0.0, min=0.0, max=1.0),
        "mounting_rpy_deg": Field("vec3", default=[0.0, 0.0, 0.0]),
    },
    "calibration": Field("str", default=None, nullable=True, doc="path relative to this file"),
    "fusion": Field("any", default=None, nullable=True, doc="fusion parameters (mls_fusion)"),
    "georef": Field("any", default=None, nullable=True, doc="georef parameters (mls_georef)"),
    "devices": Field("any", default=None, nullable=True, doc="device connections (drivers)"),
}


@dataclass
class SystemConfig:
    """A validated system configuration. ``data`` is the nested dict with defaults filled in."""

    data: dict
    source: str = "<system>"
    path: Path | None = None

    def __getitem__(self, key: str) -> Any:
        return self.data[key]

    @property
    def map_origin(self) -> MapOrigin | None:
        o = self.data["map"]["origin"]
        return None if o is None else MapOrigin(o["lat_deg"], o["lon_deg"], o["h_m"])

    @property
    def calibration_path(self) -> Path | None:
        rel = self.data.get("calibration")
        if rel is None:
            return None
        base = self.path.parent if self.path is not None else Path.cwd()
        return (base / rel).resolve()

    def to_yaml(self) -> str:
        return yaml.safe_dump(self.data, sort_keys=False)


def _check(doc: Any, source: str) -> dict:
    try:
        data = validate(doc, SYSTEM_SCHEMA, source)
        if data["map"]["origin"] is not None:
            data["map"]["origin"] = validate(data["map"]["origin"], _ORIGIN, source, "map.origin")
    except ConfigError:
        raise
    except SchemaError as exc:
        raise ConfigError(str(exc)) from None
    return data


def load_system(path: str | Path) -> SystemConfig:
    """Load and validate a system YAML file."""
    p = Path(path)
    try:
        doc = load_yaml(p)
    except SchemaError as exc:
        raise ConfigError(str(exc)) from None
    return SystemConfig(_check(doc, str(p)), str(p), p)


def parse_system(text: str, source: str = "<system>") -> SystemConfig:
    """Validate a system YAML document given as text (e.g. from a bag's metadata)."""
    try:
        doc = parse_yaml(text, source)
    except SchemaError as exc:
        raise ConfigError(str(exc)) from None
    return SystemConfig(_check(doc, source), source, None)


def system_from_dict(doc: dict, source: str = "<system>") -> SystemConfig:
    return SystemConfig(_check(copy.deepcopy(doc), source), source, None)


#: The repository's config directory (installed as share/mls/config by colcon).
def config_dir() -> Path:
    here = Path(__file__).resolve().parent.parent / "config"
    if here.is_dir():
        return here
    try:  # installed by colcon / ament
        from ament_index_python.packages import get_package_share_directory  # pragma: no cover

        return Path(get_package_share_directory("mls")) / "config"  # pragma: no cover
    except Exception:  # pragma: no cover - no ament index either
        return here


def default_system_path() -> Path:
    return config_dir() / "system.yaml"
