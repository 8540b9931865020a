"""Where offline tools find their inputs (the contract's lookup order), in one place.

- system YAML: ``--config``, else the bag's ``mls.system``, else a clear error;
- calibration: ``--calibration``, else the system YAML's ``calibration`` path, else the bag's
  ``mls.calibration``, else a clear error;
- map origin: the system YAML's ``map.origin``, else the bag's ``mls.map_origin``, else the first
  ``/gnss/fix`` with horizontal σ ≤ 5 cm (its antenna position).
Each resolver returns the value and a note saying which source was used (stored in products).
"""
from __future__ import annotations

from pathlib import Path

import numpy as np
import yaml

from mls import contract
from mls.bags import Bag
from mls.config import ConfigError, SystemConfig, load_system, parse_system
from mls.earth import MapOrigin
from mls.errors import MlsError


class InputError(MlsError):
    """A needed input (system YAML, calibration, map origin) cannot be found; names what is missing."""


def resolve_system(flag: str | Path | None, bag: Bag) -> tuple[SystemConfig, str]:
    if flag is not None:
        return load_system(flag), str(flag)
    text = bag.custom_data.get(contract.META_SYSTEM)
    if text:
        try:
            return parse_system(text, f"{bag.path} (metadata {contract.META_SYSTEM})"), "bag metadata"
        except ConfigError:
            raise
    raise InputError(f"{bag.path}: no system YAML: pass --config SYSTEM.yaml (the bag has no "
                     f"'{contract.META_SYSTEM}' metadata)")


def resolve_calibration(flag: str | Path | None, system: SystemConfig | None = None, bag: Bag | None = None):
    from mls_georef.calibration import load_calibration, parse_calibration

    if flag is not None:
        return load_calibration(flag), str(flag)
    path = system.calibration_path if system is not None else None
    if path is not None:
        return load_calibration(path), str(path)
    text = bag.custom_data.get(contract.META_CALIBRATION) if bag is not None else None
    if text:
        src = f"{bag.path} (metadata {contract.META_CALIBRATION})"
        return parse_calibration(text, src), src
    where = f"{bag.path}: " if bag is not None else ""
    raise InputError(f"{where}no calibration: pass --calibration CALIB.yaml, set 'calibration' in the "
                     f"system YAML, or use a bag whose metadata holds {contract.META_CALIBRATION}")


def resolve_origin(system: SystemConfig, bag: Bag) -> tuple[MapOrigin, str]:
    if system.map_origin is not None:
        return system.map_origin, "system YAML"
    text = bag.custom_data.get(contract.META_MAP_ORIGIN)
    if text:
        try:
            d = yaml.safe_load(text)
            return MapOrigin(float(d["lat_deg"]), float(d["lon_deg"]), float(d.get("h_m", 0.0))), "bag metadata"
        except (yaml.YAMLError, KeyError, TypeError, ValueError) as exc:
            raise InputError(f"{bag.path}: metadata {contract.META_MAP_ORIGIN} is malformed ({exc})") from None
    for _, _, fix in bag.messages(topics=[contract.GNSS_FIX.name]):
        cov = np.asarray(fix.position_covariance).reshape(3, 3)
        if fix.status.status >= 0 and max(cov[0, 0], cov[1, 1]) <= 0.05**2 and cov[0, 0] > 0:
            return MapOrigin(fix.latitude, fix.longitude, fix.altitude), "first RTK fix (sigma <= 5 cm)"
    raise InputError(f"{bag.path}: no map origin: set map.origin in the system YAML (no metadata and no "
                     f"/gnss/fix with horizontal sigma <= 5 cm)")


def truth_trajectory(bag: Bag, origin: MapOrigin):
    """/truth/odometry of a simulated bag (base_link in map, R_b^map) as a Trajectory, or None."""
    from mls.messages import stamp_ns
    from mls.trajectory import from_odometry_messages

    if contract.TRUTH_ODOMETRY.name not in bag.topics:
        return None
    t, p, q = [], [], []
    for _, _, m in bag.messages(topics=[contract.TRUTH_ODOMETRY.name]):
        t.append(stamp_ns(m))
        pp, oo = m.pose.pose.position, m.pose.pose.orientation
        p.append([pp.x, pp.y, pp.z])
        q.append([oo.x, oo.y, oo.z, oo.w])
    if len(t) < 2:
        return None
    t_arr, idx = np.unique(np.array(t, np.int64), return_index=True)
    return from_odometry_messages(t_arr, np.array(p)[idx], np.array(q)[idx], origin, "truth")
