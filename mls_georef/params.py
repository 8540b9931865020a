"""Parameters of georeferencing: the ``georef:`` section of the system YAML.

Every key is optional (defaults below); unknown keys, wrong unit suffixes and non-finite numbers are
a :class:`GeorefParamsError` naming the file and the key (``georef.<key>``)::

    georef:
      range_min_m: 0.1          # returns closer than this are dropped [m]
      range_max_m: 30.0         # ... and farther than this [m]
      intensity_min: 0.0        # returns with a lower intensity are dropped (when intensities exist)
      edge_filter:              # mixed-pixel filter (range jumps to the neighbours in the same scan)
        enabled: true
        jump_rel: 0.05          # a jump counts when |r_i - r_j| > jump_rel * r_i ...
        jump_min_m: 0.05        # ... and > jump_min_m [m]
        mode: both              # 'both': jumps to both neighbours (a point between two surfaces);
                                # 'either': also drop the edge points themselves
      self_hit:                 # returns that land on the operator or the frame (base_link frame)
        shape: none             # none | box | cylinder
        box_min_m: [-0.5, -0.5, -2.0]
        box_max_m: [0.5, 0.5, 0.5]
        radius_m: 0.4           # cylinder about the base_link z axis through centre_xy_m
        centre_xy_m: [0.0, 0.0]
        z_min_m: -2.0
        z_max_m: 0.5
      noise:                    # the scanner's stochastic model for the per-point sigma
        range_sigma_m: 0.005    # sigma_d below the knee [m]
        range_knee_m: 10.0
        range_slope_ppm: 500.0  # + 0.5 mm per m beyond the knee
        angle_sigma_deg: 0.005  # beam angle noise [deg]
        include_calibration: true
        include_trajectory: true
      pose_buffer_s: 10.0       # node: poses kept (data time) [s]
      pose_timeout_s: 0.5       # node: a scan whose poses have not arrived this long after its end is dropped [s]
      export:
        ply: false
        png: true
        crs: map                # map | utm
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from mls.schema import Field, SchemaError, validate

GEOREF_SCHEMA: dict = {
    "range_min_m": Field("float", default=0.1, min=0.0, doc="minimum range kept [m]"),
    "range_max_m": Field("float", default=30.0, min=0.0, doc="maximum range kept [m]"),
    "intensity_min": Field("float", default=0.0, doc="minimum intensity kept"),
    "edge_filter": {
        "enabled": Field("bool", default=True),
        "jump_rel": Field("float", default=0.05, min=0.0, doc="jump threshold relative to range"),
        "jump_min_m": Field("float", default=0.05, min=0.0, doc="absolute jump threshold [m]"),
        "mode": Field("str", default="both", choices=("both", "either")),
    },
    "self_hit": {
        "shape": Field("str", default="none", choices=("none", "box", "cylinder")),
        "box_min_m": Field("vec3", default=[-0.5, -0.5, -2.0]),
        "box_max_m": Field("vec3", default=[0.5, 0.5, 0.5]),
        "radius_m": Field("float", default=0.4, min=0.0),
        "centre_xy_m": Field("floats", default=[0.0, 0.0]),
        "z_min_m": Field("float", default=-2.0),
        "z_max_m": Field("float", default=0.5),
    },
    "noise": {
        "range_sigma_m": Field("float", default=0.005, min=0.0),
        "range_knee_m": Field("float", default=10.0, min=0.0),
        "range_slope_ppm": Field("float", default=500.0, min=0.0),
        "angle_sigma_deg": Field("float", default=0.005, min=0.0),
        "include_calibration": Field("bool", default=True),
        "include_trajectory": Field("bool", default=True),
    },
    "pose_buffer_s": Field("float", default=10.0, min=0.1),
    "pose_timeout_s": Field("float", default=0.5, min=0.0),
    "export": {
        "ply": Field("bool", default=False),
        "png": Field("bool", default=True),
        "crs": Field("str", default="map", choices=("map", "utm")),
    },
}


class GeorefParamsError(SchemaError):
    """The ``georef:`` section of the system YAML does not match :data:`GEOREF_SCHEMA`."""


@dataclass(frozen=True)
class NoiseModel:
    """The scanner's noise: sigma_d(d) = range_sigma_m (d <= knee), + slope·(d − knee) beyond [m]."""

    range_sigma_m: float = 0.005
    range_knee_m: float = 10.0
    range_slope_ppm: float = 500.0
    angle_sigma_deg: float = 0.005
    include_calibration: bool = True
    include_trajectory: bool = True

    def range_sigma(self, d) -> np.ndarray:
        d = np.asarray(d, float)
        return self.range_sigma_m + self.range_slope_ppm * 1e-6 * np.maximum(d - self.range_knee_m, 0.0)

    @property
    def angle_sigma_rad(self) -> float:
        return float(np.radians(self.angle_sigma_deg))


@dataclass(frozen=True)
class GeorefParams:
    """Validated georef parameters (see the module docstring for keys and units)."""

    data: dict
    source: str = "<georef>"

    def __getitem__(self, key: str) -> Any:
        return self.data[key]

    @property
    def range_min_m(self) -> float:
        return self.data["range_min_m"]

    @property
    def range_max_m(self) -> float:
        return self.data["range_max_m"]

    @property
    def intensity_min(self) -> float:
        return self.data["intensity_min"]

    @property
    def noise(self) -> NoiseModel:
        return NoiseModel(**self.data["noise"])

    def replace(self, **changes: Any) -> "GeorefParams":
        """A copy with top-level or dotted keys changed, e.g. ``replace(**{'edge_filter.enabled': False})``."""
        import copy

        d = copy.deepcopy(self.data)
        for key, value in changes.items():
            node = d
            parts = key.split(".")
            for p in parts[:-1]:
                node = node[p]
            node[parts[-1]] = value
        return georef_params(d, self.source)


def georef_params(section: Any = None, source: str = "<system>") -> GeorefParams:
    """Validate a ``georef:`` section (a dict or None for all defaults)."""
    try:
        data = validate(section, GEOREF_SCHEMA, source, "georef")
    except SchemaError as exc:
        raise GeorefParamsError(str(exc)) from None
    if data["range_max_m"] <= data["range_min_m"]:
        raise GeorefParamsError(f"{source}: 'georef.range_max_m' must exceed 'georef.range_min_m'")
    sh = data["self_hit"]
    if len(sh["centre_xy_m"]) != 2:
        raise GeorefParamsError(f"{source}: 'georef.self_hit.centre_xy_m': expected 2 numbers [x, y]")
    if np.any(np.asarray(sh["box_max_m"]) <= np.asarray(sh["box_min_m"])):
        raise GeorefParamsError(f"{source}: 'georef.self_hit.box_max_m' must exceed box_min_m on every axis")
    if sh["z_max_m"] <= sh["z_min_m"]:
        raise GeorefParamsError(f"{source}: 'georef.self_hit.z_max_m' must exceed z_min_m")
    return GeorefParams(data, source)


def params_from_system(system) -> GeorefParams:
    """The georef parameters of a :class:`mls.config.SystemConfig` (its ``georef`` section)."""
    return georef_params(system.data.get("georef"), system.source)
