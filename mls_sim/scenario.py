"""The scenario YAML of ``mls simulate``: scene, walk, true calibration, map origin, sensor models.

Every key carries its unit as a suffix (``_m``, ``_deg``, ``_s``, ``_hz``, ``_ppm``, ``_ut`` ...),
see config/scenarios/default.yaml for the documented default. :func:`load_scenario` returns a
:class:`Scenario` whose ``data`` is the validated nested dict with defaults filled in; a bad file is a
:class:`ScenarioError` naming the file and the dotted key (unknown key, wrong unit suffix, negative
rate, missing key, bad value).
"""
from __future__ import annotations

import copy
import datetime as _dt
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import yaml

from mls.earth import MapOrigin
from mls.errors import MlsError
from mls.schema import Field, ListOf, SchemaError, load_yaml, parse_yaml, validate
from mls.timebase import NS

from mls_sim.scene import Scene, SceneError


class ScenarioError(MlsError):
    """A scenario file is missing, malformed or does not match the schema (names file and key)."""


def _utc(value: Any) -> str:
    if isinstance(value, _dt.datetime):   # an unquoted YAML timestamp; without a zone it is UTC
        value = (value if value.tzinfo else value.replace(tzinfo=_dt.timezone.utc)).isoformat()
    if not isinstance(value, str):
        raise ValueError(f"expected an ISO 8601 UTC time such as '2026-06-01T10:00:00Z', got {value!r}")
    try:
        t = _dt.datetime.fromisoformat(value.replace("Z", "+00:00"))
    except ValueError:
        raise ValueError(f"not an ISO 8601 time: {value!r} (e.g. '2026-06-01T10:00:00Z')") from None
    if t.tzinfo is None:
        raise ValueError(f"{value!r} has no time zone (append 'Z' for UTC)")
    return value


def _pos(**kw) -> Field:
    return Field("float", min=0.0, **kw)


def _rate(default: float) -> Field:
    return Field("float", default=default, min=1e-6, doc="Hz, > 0")


_LEG = {
    "kind": Field("str", choices=("stand", "straight", "arc", "turn"),
                  doc="stand: still for duration_s; straight: length_m; arc: length_m turning turn_deg; "
                      "turn: turn_deg on the spot over duration_s"),
    "duration_s": Field("float", default=0.0, min=0.0),
    "length_m": Field("float", default=0.0, min=0.0),
    "turn_deg": Field("float", default=0.0),
}

_HARMONIC = {
    "multiple": Field("float", min=0.0, doc="multiple of the stride frequency (step_hz / 2)"),
    "phase_deg": Field("float", default=0.0),
    "z_m": Field("float", default=0.0),
    "lateral_m": Field("float", default=0.0),
    "roll_deg": Field("float", default=0.0),
    "pitch_deg": Field("float", default=0.0),
    "yaw_deg": Field("float", default=0.0),
}

_WINDOW = {"start_s": _pos(), "end_s": _pos()}

_STATION = {
    "name": Field("str", default=""),
    "position_m": Field("vec3", doc="base_link origin while standing, map ENU"),
    "rpy_deg": Field("vec3", doc="roll, pitch, yaw of base_link while standing (R_b^map = Rz Ry Rx)"),
    "dwell_s": Field("float", min=0.1, doc="standing still at this pose"),
    "move_s": Field("float", default=3.0, min=0.1, doc="moving/tilting from the previous station's pose"),
}

SCENARIO_SCHEMA: dict = {
    "name": Field("str", default="scenario"),
    "extends": Field("str", default=None, nullable=True,
                     doc="a base scenario file (relative to this one) that this file overrides key by key"),
    "start_utc": Field(_utc, default="2026-06-01T10:00:00Z", doc="UTC start epoch (GPS-derived)"),
    "duration_s": Field("float", default=None, nullable=True, min=0.1, doc="crop; null = the whole walk"),
    "seed": Field("int", default=1, min=0),
    "leap_seconds": Field("int", default=18, min=0, max=100),
    "map_origin": {
        "lat_deg": Field("float", default=47.3769, min=-89.0, max=89.0),
        "lon_deg": Field("float", default=8.5417, min=-180.0, max=180.0),
        "h_m": Field("float", default=408.0),
    },
    "scene": Field("any", default=None, nullable=True, doc="the scene (mls_sim.scene.SCENE_SCHEMA)"),
    "walk": {
        "start_m": Field("floats", default=[0.0, 0.0]),
        "start_yaw_deg": Field("float", default=0.0),
        "ground_z_m": Field("float", default=0.0),
        "height_m": Field("float", default=1.35, min=0.0, doc="base_link above the ground"),
        "roll_deg": Field("float", default=1.5, doc="static tilt of the backpack"),
        "pitch_deg": Field("float", default=-2.0),
        "speed_mps": Field("float", default=1.2, min=0.01),
        "ramp_s": Field("float", default=1.5, min=0.05),
        "grid_hz": Field("float", default=200.0, min=20.0),
        "stations": ListOf(_STATION, doc="static stations of a calibration survey: when given, the walk is "
                                         "these poses (standing dwell_s each, smooth moves of move_s between "
                                         "them, no gait) and legs are ignored"),
        "legs": ListOf(_LEG, default=lambda: [{"kind": "stand", "duration_s": 20.0},
                                              {"kind": "straight", "length_m": 20.0}], min_items=1),
        "gait": {
            "step_hz": Field("float", default=1.9, min=0.0),
            "bob_m": Field("float", default=0.03),
            "sway_m": Field("float", default=0.02),
            "surge_m": Field("float", default=0.01),
            "roll_deg": Field("float", default=2.5),
            "pitch_deg": Field("float", default=1.5),
            "yaw_deg": Field("float", default=2.0),
            "lean_deg": Field("float", default=3.0, doc="forward lean while walking (+ = nose down)"),
            "harmonics": ListOf(_HARMONIC),
        },
    },
    "calibration": {
        "lever_arm_m": Field("vec3", default=[0.2563, -0.0957, -0.0653], doc="true Δ, laser in base_link"),
        "boresight_deg": Field("vec3", default=[89.53, -0.63, 119.49], doc="true alpha, beta, gamma"),
        "believed_lever_arm_m": Field("vec3", default=None, nullable=True, doc="null = the truth"),
        "believed_boresight_deg": Field("vec3", default=None, nullable=True, doc="null = the truth"),
        "sigma": {
            "x_m": _pos(default=0.0043), "y_m": _pos(default=0.0039), "z_m": _pos(default=0.0041),
            "alpha_deg": _pos(default=0.089), "beta_deg": _pos(default=0.055), "gamma_deg": _pos(default=0.113),
        },
    },
    "hokuyo": {
        "period_s": Field("float", default=0.025, min=0.001, doc="rotation period (40 Hz)"),
        "drift_ppm": Field("float", default=0.0, min=-1000.0, max=1000.0, doc="motor period error"),
        "scs_phase_s": Field("float", default=0.003125, min=0.0, max=0.025, doc="SCS edge -> step 0"),
        "first_scs_s": Field("float", default=0.0113, min=0.0, doc="first SCS edge after the start"),
        "first_rotation": Field("int", default=0, min=0, doc="rotation counter of the first SCS edge"),
        "range_noise_m": _pos(default=0.005, doc="σ below the knee"),
        "range_noise_knee_m": _pos(default=10.0),
        "range_noise_slope_mm_per_m": _pos(default=0.5, doc="σ growth beyond the knee"),
        "min_range_m": _pos(default=0.023),
        "max_range_m": _pos(default=30.0),
        "max_incidence_deg": Field("float", default=85.0, min=0.0, max=90.0),
        "intensity_scale": _pos(default=6000.0, doc="intensity of reflectivity 1 at 1 m, normal incidence"),
        "intensity_noise_pct": _pos(default=2.0),
        "latency_s": _pos(default=0.004, doc="host receive after the last step"),
    },
    "imu": {
        "rate_hz": _rate(200.0),
        "gyro_arw_deg_rth": _pos(default=0.3),
        "accel_vrw_m_s_rth": _pos(default=0.03),
        "gyro_bias_instability_deg_h": _pos(default=5.0),
        "accel_bias_instability_mg": _pos(default=0.1),
        "gyro_bias_turn_on_deg_h": _pos(default=5.0),
        "accel_bias_turn_on_mg": _pos(default=1.0),
        "bias_correlation_time_s": Field("float", default=300.0, min=1.0),
        "latency_s": _pos(default=0.001, doc="host receive after the stamp"),
    },
    "magnetometer": {
        "rate_hz": _rate(50.0),
        "field_ut": _pos(default=48.0, doc="total intensity of the earth field at the site"),
        "inclination_deg": Field("float", default=63.5, min=-90.0, max=90.0),
        "declination_deg": Field("float", default=2.5, min=-180.0, max=180.0),
        "noise_ut": _pos(default=0.2),
        "hard_iron_ut": Field("vec3", default=[3.0, -1.5, 2.0], doc="constant offset, base_link"),
        "position_m": Field("vec3", default=[0.0, 0.30, 0.10], doc="magnetometer on its side arm, base_link"),
        "dipole_am2": Field("vec3", default=[0.05, 0.02, 0.08], doc="the IMU's magnetic moment (at base_link)"),
        "dipole_variation_pct": _pos(default=20.0, doc="slow random variation of the moment (1 σ)"),
        "dipole_variation_time_s": Field("float", default=10.0, min=0.01),
        "latency_s": _pos(default=0.001),
    },
    "gnss": {
        "rate_hz": _rate(10.0),
        "antenna_lever_arm_m": Field("vec3", default=[-0.10, 0.05, 0.55]),
        "baseline_body_m": Field("vec3", default=[0.0, -0.9, 0.0]),
        "sigma_h_m": _pos(default=0.01, doc="white, per horizontal axis"),
        "sigma_v_m": _pos(default=0.02),
        "gm_sigma_h_m": _pos(default=0.0, doc="Gauss-Markov part, per horizontal axis"),
        "gm_sigma_v_m": _pos(default=0.0),
        "gm_time_s": Field("float", default=60.0, min=0.01),
        "latency_min_s": Field("float", default=0.03, min=0.0, max=0.2),
        "latency_max_s": Field("float", default=0.08, min=0.0, max=0.2),
        "float_periods": ListOf({**_WINDOW, "sigma_h_m": _pos(default=0.15), "sigma_v_m": _pos(default=0.3)}),
        "outages": ListOf(_WINDOW),
        "compass_sigma_m": _pos(default=0.003, doc="per ENU component of the baseline"),
        "heading_unobserved_sigma_deg": _pos(default=180.0),
    },
    "timing": {
        "bridge_drift_ppm": Field("float", default=20.0, min=-1000.0, max=1000.0,
                                  doc="bridge oscillator error (IMU sync pulses follow it)"),
        "bridge_latency_s": _pos(default=0.0015, doc="edge -> host receive of the bridge frame (mean)"),
        "bridge_jitter_s": _pos(default=0.0003),
        "transport_latency_s": _pos(default=0.0012, doc="modelled latency the driver subtracts"),
    },
    "output": {
        "truth_points": Field("bool", default=True),
        "truth_rate_hz": Field("float", default=200.0, min=200.0),
    },
}


@dataclass
class Scenario:
    """A validated scenario; ``data`` holds every key (defaults filled in)."""

    data: dict
    source: str = "<scenario>"
    path: Path | None = None

    def __getitem__(self, key: str) -> Any:
        return self.data[key]

    @property
    def origin(self) -> MapOrigin:
        o = self.data["map_origin"]
        return MapOrigin(o["lat_deg"], o["lon_deg"], o["h_m"])

    @property
    def start_ns(self) -> int:
        t = _dt.datetime.fromisoformat(self.data["start_utc"].replace("Z", "+00:00"))
        d = t - _dt.datetime(1970, 1, 1, tzinfo=_dt.timezone.utc)
        return (d.days * 86400 + d.seconds) * NS + d.microseconds * 1000

    @property
    def scene(self) -> Scene:
        return Scene.from_dict(self.data["scene"], f"{self.source}: scene")

    def to_yaml(self) -> str:
        return yaml.safe_dump(self.data, sort_keys=False)

    def with_overrides(self, duration_s: float | None = None, seed: int | None = None) -> "Scenario":
        d = copy.deepcopy(self.data)
        if duration_s is not None:
            if not duration_s > 0:
                raise ScenarioError(f"{self.source}: 'duration_s': must be positive, got {duration_s}")
            d["duration_s"] = float(duration_s)
        if seed is not None:
            if seed < 0:
                raise ScenarioError(f"{self.source}: 'seed': must not be negative, got {seed}")
            d["seed"] = int(seed)
        return Scenario(d, self.source, self.path)


def _check(doc: Any, source: str) -> dict:
    try:
        data = validate(doc, SCENARIO_SCHEMA, source)
    except SchemaError as exc:
        raise ScenarioError(str(exc)) from None
    w = data["walk"]
    if len(w["start_m"]) != 2:
        raise ScenarioError(f"{source}: 'walk.start_m': expected [x, y]")
    for i, leg in enumerate(w["legs"]):
        k = leg["kind"]
        if k in ("stand", "turn") and leg["duration_s"] <= 0:
            raise ScenarioError(f"{source}: 'walk.legs[{i}].duration_s': a {k} leg needs a positive duration")
        if k in ("straight", "arc") and leg["length_m"] <= 0:
            raise ScenarioError(f"{source}: 'walk.legs[{i}].length_m': a {k} leg needs a positive length")
    g = data["gnss"]
    if sum(v * v for v in g["baseline_body_m"]) < 0.01:
        raise ScenarioError(f"{source}: 'gnss.baseline_body_m': the compass baseline must be at least 0.1 m long")
    if g["latency_max_s"] < g["latency_min_s"]:
        raise ScenarioError(f"{source}: 'gnss.latency_max_s': below gnss.latency_min_s")
    for key in ("float_periods", "outages"):
        for i, win in enumerate(g[key]):
            if win["end_s"] <= win["start_s"]:
                raise ScenarioError(f"{source}: 'gnss.{key}[{i}].end_s': must be after start_s")
    try:
        Scene.from_dict(data["scene"], f"{source}: scene")
    except SceneError as exc:
        raise ScenarioError(str(exc)) from None
    return data


def scenario_from_dict(doc: dict, source: str = "<scenario>") -> Scenario:
    return Scenario(_check(copy.deepcopy(doc), source), source, None)


def parse_scenario(text: str, source: str = "<scenario>") -> Scenario:
    try:
        doc = parse_yaml(text, source)
    except SchemaError as exc:
        raise ScenarioError(str(exc)) from None
    return Scenario(_check(doc, source), source, None)


def merge(base: dict, over: dict) -> dict:
    """Deep merge: mappings merge key by key, anything else (lists too) is replaced by ``over``."""
    out = copy.deepcopy(base)
    for k, v in over.items():
        out[k] = merge(out[k], v) if isinstance(v, dict) and isinstance(out.get(k), dict) else copy.deepcopy(v)
    return out


def _read(p: Path, seen: tuple = ()) -> Any:
    try:
        doc = load_yaml(p)
    except SchemaError as exc:
        raise ScenarioError(str(exc)) from None
    if isinstance(doc, dict) and doc.get("extends") is not None:
        ext = doc["extends"]
        if not isinstance(ext, str):
            raise ScenarioError(f"{p}: 'extends': expected a file name, got {ext!r}")
        base_path = (p.parent / ext).resolve()
        if base_path in seen:
            raise ScenarioError(f"{p}: 'extends': {ext} extends itself (a cycle)")
        base = _read(base_path, seen + (base_path,))
        if not isinstance(base, dict):
            raise ScenarioError(f"{base_path}: expected a mapping of keys")
        doc = merge(base, {k: v for k, v in doc.items() if k != "extends"})
        doc["extends"] = None
    return doc


def load_scenario(path: str | Path | None = None) -> Scenario:
    """Load and validate a scenario YAML (default: config/scenarios/default.yaml). A file with
    ``extends: base.yaml`` overrides that base key by key (lists are replaced whole)."""
    p = Path(path) if path is not None else default_scenario_path()
    doc = _read(p, (p.resolve(),))
    return Scenario(_check(doc, str(p)), str(p), p)


def default_scenario_path() -> Path:
    from mls.config import config_dir

    return config_dir() / "scenarios" / "default.yaml"
