"""The transforms mls publishes, as data (no rclpy): the static tree and odom -> base_link.

Static (/tf_static, transient local): map -> odom (identity, switchable off so a SLAM stack can own
it), base_link -> laser (the calibration: translation = lever arm, rotation = R_s^b),
base_link -> gnss (antenna lever arm + phase-centre offset), earth -> map (the origin: translation
= ECEF of the origin, rotation = R_map^e). Frame names are configurable.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation

from mls import contract
from mls import messages as M
from mls.earth import MapOrigin


@dataclass(frozen=True)
class FrameNames:
    earth: str = contract.Frame.EARTH
    map: str = contract.Frame.MAP
    odom: str = contract.Frame.ODOM
    base_link: str = contract.Frame.BASE_LINK
    laser: str = contract.Frame.LASER
    gnss: str = contract.Frame.GNSS


IDENTITY = (0.0, 0.0, 0.0, 1.0)


def static_transforms(t_ns: int, origin: MapOrigin | None, lever_arm_m, r_sb: np.ndarray | None,
                      antenna_lever_arm_m, frames: FrameNames = FrameNames(), map_to_odom: bool = True,
                      include: tuple[str, ...] = ("map_odom", "laser", "gnss", "earth")) -> list:
    """TransformStamped messages of the static tree (what the caller owns, via ``include``)."""
    out = []
    if "map_odom" in include and map_to_odom:
        out.append(M.transform_stamped(t_ns, frames.map, frames.odom, (0, 0, 0), IDENTITY))
    if "laser" in include and r_sb is not None:
        out.append(M.transform_stamped(t_ns, frames.base_link, frames.laser, lever_arm_m,
                                       Rotation.from_matrix(r_sb).as_quat()))
    if "gnss" in include and antenna_lever_arm_m is not None:
        out.append(M.transform_stamped(t_ns, frames.base_link, frames.gnss, antenna_lever_arm_m, IDENTITY))
    if "earth" in include and origin is not None:
        out.append(M.transform_stamped(t_ns, frames.earth, frames.map, origin.ecef,
                                       Rotation.from_matrix(origin.r_enu_to_ecef).as_quat()))
    return out


def odom_transform(t_ns: int, pos_map, quat_bmap_xyzw, frames: FrameNames = FrameNames()):
    return M.transform_stamped(t_ns, frames.odom, frames.base_link, pos_map, quat_bmap_xyzw)
