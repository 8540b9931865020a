"""Georeferencing of whole bags (offline, on a smoothed or forward trajectory) and of single scans
(for the live node), on the pure core of :mod:`mls_georef.georef`.

- :func:`georeference_bag`: every ``/scan`` of a bag, read in blocks, filtered, georeferenced with
  its own per-return time and pose, with per-point sigma; a truncated bag is processed up to the
  damage (``Cloud.damage`` says what was lost). When the bag carries ``/truth/points`` (the true hit
  point of every return, matched by scan stamp and ``step``), the 3-D errors are kept too.
- :func:`write_products`: ``cloud.las`` (+ optional ``cloud.ply``), ``cloud_topview.png`` and, with
  truth, ``cloud_truth_errors.png``; returns the figures for ``report.json``.
- :func:`georeference_scan`, :func:`scan_point_arrays`: one LaserScan -> structured arrays in the
  contract's POINT_DTYPE (``/points`` in map, ``/points_laser`` in laser).
"""
from __future__ import annotations

import dataclasses
import sys
from pathlib import Path
from typing import Any, Iterable

import numpy as np

from mls import contract
from mls.bags import Bag, BagError, open_bag
from mls.earth import MapOrigin
from mls.errors import MlsError
from mls.messages import cloud_to_array, stamp_ns
from mls.progress import Progress
from mls.trajectory import Trajectory

from mls_georef.calibration import Calibration
from mls_georef.filters import batch_keep_mask
from mls_georef.georef import (Cloud, GeorefError, PoseTable, Returns, ScanBatch, as_pose_table,
                               georeference_returns, returns_from_batch)
from mls_georef.params import GeorefParams, georef_params
from mls_georef.uncertainty import consistency, point_sigma


from mls.inputs import resolve_calibration  # noqa: E402,F401  (the contract's lookup order)
from mls.inputs import truth_trajectory as truth_trajectory_from_bag  # noqa: E402,F401


class OfflineError(MlsError):
    """A bag cannot be georeferenced (no scans, no overlap with the trajectory)."""


# --------------------------------------------------------------------------------------------
# Per scan (the node)
# --------------------------------------------------------------------------------------------
def _scan_batch(scan: Any) -> ScanBatch:
    if isinstance(scan, ScanBatch):
        return scan
    if isinstance(scan, dict):
        return ScanBatch(scan["stamp_ns"], scan["ranges"][None], None if scan.get("intensities") is None
                         or len(scan["intensities"]) == 0 else scan["intensities"][None],
                         scan.get("angle_min", -0.75 * np.pi), scan.get("angle_increment", 2 * np.pi / 1440),
                         scan.get("time_increment", 0.025 / 1440))
    return ScanBatch.from_messages([scan])


def _to_point_array(xyz: np.ndarray, ret: Returns, sigma: np.ndarray) -> np.ndarray:
    out = np.zeros(len(ret), contract.POINT_DTYPE)
    out["x"], out["y"], out["z"] = xyz[:, 0], xyz[:, 1], xyz[:, 2]
    out["intensity"] = np.nan_to_num(ret.intensity, nan=0.0)
    out["time"] = ((ret.t_ns - ret.stamp_ns[ret.scan]) * 1e-9).astype(np.float32)
    out["ring"] = 0
    out["sigma"] = sigma
    return out


def scan_point_arrays(scan: Any, poses: PoseTable | Trajectory | None, calibration: Calibration,
                      params: GeorefParams | None = None) -> tuple[np.ndarray | None, np.ndarray, dict]:
    """One scan (a LaserScan message, a one-scan :class:`ScanBatch` or a dict of its fields) ->
    (points in map, points in laser, counts), both in POINT_DTYPE with the same returns.

    The map array is None when ``poses`` is None (laser only). Raises :class:`GeorefError` when the
    poses do not cover the scan's steps (the node waits or drops). ``time`` is seconds after the
    scan's stamp (step 0), ``sigma`` the 3-D RMS radius [m] (in the laser array too)."""
    params = params or georef_params()
    batch = _scan_batch(scan)
    keep, counts = batch_keep_mask(batch, params, calibration)
    ret = returns_from_batch(batch, keep)
    xyz_laser = ret.xyz_laser()
    if poses is None:
        # without a pose: the calibration and scanner terms of sigma only
        pt = PoseTable(np.array([0]), np.zeros((1, 3)), np.array([[0, 0, 0, 1.0]]))
        r0 = Returns(ret.scan, ret.step, np.zeros(len(ret), np.int64), ret.range_m, ret.angle_rad,
                     ret.intensity, ret.stamp_ns)
        sigma = point_sigma(r0, pt, calibration, params.noise).astype(np.float32)
        return None, _to_point_array(xyz_laser, ret, sigma), counts
    pt = as_pose_table(poses)
    if len(ret) and not (pt.covers(ret.t_ns.min()) and pt.covers(ret.t_ns.max())):
        raise GeorefError(f"scan at {batch.stamp_ns[0] / 1e9:.6f} s: poses cover "
                          f"{pt.start_ns / 1e9:.6f}..{pt.end_ns / 1e9:.6f} s only")
    xyz, lev = georeference_returns(ret, pt, calibration, return_lever=True)
    sigma = point_sigma(ret, pt, calibration, params.noise, lever_map=lev).astype(np.float32)
    return _to_point_array(xyz, ret, sigma), _to_point_array(xyz_laser, ret, sigma), counts


def georeference_scan(scan: Any, poses: PoseTable | Trajectory, calibration: Calibration,
                      params: GeorefParams | None = None) -> np.ndarray:
    """One scan -> POINT_DTYPE array in ``map`` (x, y, z float32, intensity, time [s after stamp],
    ring 0, sigma [m]); invalid and filtered returns dropped."""
    pts, _, _ = scan_point_arrays(scan, poses, calibration, params)
    return pts


def georeference_scan_laser(scan: Any, calibration: Calibration, params: GeorefParams | None = None) -> np.ndarray:
    """One scan -> POINT_DTYPE array in ``laser`` (the same returns and fields, no pose needed)."""
    _, pts, _ = scan_point_arrays(scan, None, calibration, params)
    return pts


def pose_table_from_odometry(msgs: Iterable[Any]) -> PoseTable:
    """PoseTable from nav_msgs/Odometry messages (pose of base_link in map/odom, orientation
    R_b^map, 6x6 pose covariance (x, y, z, rotX, rotY, rotZ) in map axes), in stamp order."""
    msgs = sorted(msgs, key=stamp_ns)
    t = np.array([stamp_ns(m) for m in msgs], np.int64)
    t, idx = np.unique(t, return_index=True)
    msgs = [msgs[i] for i in idx]
    pos = np.array([[m.pose.pose.position.x, m.pose.pose.position.y, m.pose.pose.position.z] for m in msgs])
    q = np.array([[m.pose.pose.orientation.x, m.pose.pose.orientation.y, m.pose.pose.orientation.z,
                   m.pose.pose.orientation.w] for m in msgs])
    cov = np.array([np.asarray(m.pose.covariance, float).reshape(6, 6) for m in msgs])
    has_cov = bool(np.any(cov))
    return PoseTable(t, pos, q, cov[:, :3, :3] if has_cov else None, cov[:, 3:, 3:] if has_cov else None)


# --------------------------------------------------------------------------------------------
# Whole bags
# --------------------------------------------------------------------------------------------
def _process_block(scans: list, pt: PoseTable, calibration: Calibration, params: GeorefParams,
                   origin: MapOrigin, datum: str, totals: dict, sigma_random: bool = False) -> Cloud:
    batch = ScanBatch.from_messages(scans)
    keep, counts = batch_keep_mask(batch, params, calibration)
    for k, v in counts.items():
        totals[k] = totals.get(k, 0) + v
    ret = returns_from_batch(batch, keep)
    cov = pt.covers(ret.t_ns)
    if not cov.all():
        totals["no_pose"] = totals.get("no_pose", 0) + int((~cov).sum())
        ret = ret.subset(cov)
    totals["georeferenced"] = totals.get("georeferenced", 0) + len(ret)
    if not len(ret):
        return Cloud.empty(origin, datum)
    xyz, lev = georeference_returns(ret, pt, calibration, return_lever=True)
    sigma = point_sigma(ret, pt, calibration, params.noise, lever_map=lev)
    cloud = Cloud.from_returns(xyz, ret, sigma, origin, datum)
    if sigma_random:
        nm = dataclasses.replace(params.noise, include_calibration=False)
        cloud.extra["sigma_without_calibration"] = point_sigma(ret, pt, calibration, nm, lever_map=lev).astype(np.float32)
    return cloud


def georeference_bag(bag: str | Path | Bag, trajectory: Trajectory | PoseTable, calibration: Calibration,
                     params: GeorefParams | None = None, progress: bool = True, origin: MapOrigin | None = None,
                     datum: str = "WGS84", block_scans: int = 40, truth: bool = True) -> Cloud:
    """Georeference every ``/scan`` of ``bag`` on ``trajectory``.

    Returns a :class:`Cloud` in map (the trajectory's origin) with per-point sigma. Returns outside
    the trajectory are dropped and counted (``counts['no_pose']``). A truncated bag is processed up
    to the damage; ``cloud.damage`` holds the message (also printed when ``progress``). With
    ``truth`` and ``/truth/points`` in the bag, ``cloud.extra['truth_error']`` (N, 3) holds
    georeferenced − true point [m] (NaN where unmatched)."""
    params = params or georef_params()
    own = not isinstance(bag, Bag)
    b = open_bag(bag) if own else bag
    try:
        if contract.SCAN.name not in b.topics:
            raise OfflineError(f"{b.path}: no {contract.SCAN.name} topic in the bag")
        pt = as_pose_table(trajectory)
        if origin is None:
            origin = getattr(trajectory, "origin", None)
            if origin is None:
                raise OfflineError("georeference_bag: a PoseTable needs the map origin (origin=...)")
        want_truth = truth and contract.TRUTH_POINTS.name in b.topics
        topics = [contract.SCAN.name] + ([contract.TRUTH_POINTS.name] if want_truth else [])
        totals: dict = {"scans": 0}
        sig_rand = bool(want_truth and params.noise.include_calibration)
        parts: list[Cloud] = []
        truth_map: dict[int, tuple[np.ndarray, np.ndarray]] = {}
        block: list = []
        dur = max((b.end_ns - b.start_ns) / 1e9, 1e-9)
        with Progress("georeferencing", total=dur, unit="s of data", enabled=progress) as prog:
            try:
                for topic, t_rx, msg in b.messages(topics=topics):
                    if topic == contract.TRUTH_POINTS.name:
                        arr = cloud_to_array(msg)
                        names = arr.dtype.names or ()
                        if "step" not in names:
                            want_truth = False
                            continue
                        extra = {k: np.asarray(arr[k]) for k in ("incidence", "surface_id", "range_true")
                                 if k in names}
                        truth_map[stamp_ns(msg)] = (np.asarray(arr["step"], np.int64),
                                                    np.stack([arr["x"], arr["y"], arr["z"]], -1).astype(float),
                                                    extra)
                        continue
                    totals["scans"] += 1
                    if block and len(msg.ranges) != len(block[0].ranges):
                        parts.append(_process_block(block, pt, calibration, params, origin, datum, totals, sig_rand))
                        block = []
                    block.append(msg)
                    if len(block) >= block_scans:
                        parts.append(_process_block(block, pt, calibration, params, origin, datum, totals, sig_rand))
                        block = []
                        prog.update((t_rx - b.start_ns) / 1e9)
            except BagError as exc:
                b.damage = (b.damage + "; " if b.damage else "") + str(exc)
            if block:
                parts.append(_process_block(block, pt, calibration, params, origin, datum, totals, sig_rand))
            prog.update(dur)
        cloud = Cloud.concatenate(parts, origin, datum)
        cloud.counts = totals
        cloud.trajectory = trajectory if isinstance(trajectory, Trajectory) else None
        cloud.damage = b.damage
        if b.damage and progress:
            print(f"warning: {b.path}: {b.damage}; the cloud covers the data up to the damage "
                  f"({totals['scans']} scans)", file=sys.stderr)
        if totals["scans"] == 0:
            raise OfflineError(f"{b.path}: no readable {contract.SCAN.name} message"
                               + (f" ({b.damage})" if b.damage else ""))
        if totals.get("georeferenced", 0) == 0 and totals.get("no_pose", 0) > 0:
            raise OfflineError(f"{b.path}: no scan lies within the trajectory ({pt.start_ns / 1e9:.3f}.."
                               f"{pt.end_ns / 1e9:.3f} s); scans span {b.start_ns / 1e9:.3f}..{b.end_ns / 1e9:.3f} s "
                               "(receive times)")
        if want_truth and truth_map:
            cloud.extra.update(_truth_match(cloud, truth_map))
            cloud.extra["calibration_is_truth"] = _calibration_is_truth(b, calibration)
            if sig_rand:
                # the random part of sigma (without the calibration term): what a single simulated
                # bag can check against its truth when its calibration has no error
                cloud.extra["sigma_without_calibration"] = np.concatenate(
                    [p.extra["sigma_without_calibration"] for p in parts if len(p)] or [np.zeros(0, np.float32)])
        return cloud
    finally:
        if own:
            b.close()


def _calibration_is_truth(bag: Bag, calibration: Calibration) -> bool | None:
    """True when the bag's true calibration (mls.truth_calibration) equals the one used."""
    from mls_georef.calibration import CalibrationError, parse_calibration

    text = bag.custom_data.get(contract.META_TRUTH_CALIBRATION)
    if not text:
        return None
    try:
        tc = parse_calibration(text, contract.META_TRUTH_CALIBRATION)
    except CalibrationError:
        return None
    return bool(np.allclose(tc.lever_arm_m, calibration.lever_arm_m, atol=1e-9, rtol=0)
                and np.allclose(tc.boresight_deg, calibration.boresight_deg, atol=1e-9, rtol=0))


def _truth_match(cloud: Cloud, truth_map: dict) -> dict:
    """Match the cloud's points to the true hit points by scan stamp and step.

    Returns {'truth_error': georeferenced − true point (N, 3) [m], NaN where unmatched} and, when
    /truth/points carries them, 'truth_incidence' [rad], 'truth_surface_id', 'truth_range' (N,)."""
    n = len(cloud)
    err = np.full((n, 3), np.nan)
    if not n or not truth_map:
        return {"truth_error": err}
    stamps = np.array(sorted(truth_map), np.int64)
    steps = np.concatenate([truth_map[s][0] for s in stamps])
    xyz = np.concatenate([truth_map[s][1] for s in stamps])
    scan_of = np.repeat(np.arange(len(stamps)), [len(truth_map[s][0]) for s in stamps])
    key_t = scan_of.astype(np.int64) * 65536 + steps
    order = np.argsort(key_t, kind="stable")
    key_t = key_t[order]
    si = np.clip(np.searchsorted(stamps, cloud.scan_stamp_ns), 0, len(stamps) - 1)
    known = stamps[si] == cloud.scan_stamp_ns
    key_c = si.astype(np.int64) * 65536 + cloud.step
    pos = np.clip(np.searchsorted(key_t, key_c), 0, len(key_t) - 1)
    hit = known & (key_t[pos] == key_c)
    sel = order[pos[hit]]
    err[hit] = cloud.xyz[hit] - xyz[sel]
    out = {"truth_error": err}
    names = set.intersection(*[set(truth_map[s][2]) for s in stamps])
    for k in sorted(names):
        v = np.concatenate([truth_map[s][2][k] for s in stamps])
        col = np.full(n, np.nan) if v.dtype.kind == "f" else np.full(n, -1, np.int64)
        col[hit] = v[sel]
        out["truth_" + ("range" if k == "range_true" else k)] = col
    return out


def truth_summary(cloud: Cloud, bins_m=(0.0, 2.0, 5.0, 10.0, 20.0, 30.0)) -> dict | None:
    """Error figures of a cloud with ``extra['truth_error']``: 3-D error RMS/mean/median/p95 [m],
    the matched count and the sigma consistency (RMS error / RMS sigma, overall and per range bin)."""
    err = cloud.extra.get("truth_error")
    if err is None:
        return None
    ok = np.all(np.isfinite(err), axis=1)
    if not ok.any():
        return {"matched": 0}
    e3 = np.linalg.norm(err[ok], axis=1)
    out = {"matched": int(ok.sum()), "points": int(len(cloud)),
           "error_3d_m": {"mean": float(e3.mean()), "median": float(np.median(e3)),
                          "rms": float(np.sqrt(np.mean(e3**2))), "p95": float(np.percentile(e3, 95))}}
    if np.all(np.isfinite(cloud.sigma[ok])):
        out["sigma_consistency"] = consistency(err[ok], cloud.sigma[ok], cloud.range_m[ok], bins_m)
    s_rand = cloud.extra.get("sigma_without_calibration")
    if s_rand is not None:
        out["sigma_consistency_without_calibration"] = consistency(err[ok], s_rand[ok], cloud.range_m[ok], bins_m)
    cal_truth = cloud.extra.get("calibration_is_truth")
    out["calibration_is_truth"] = cal_truth
    # which check is meaningful: with an error-free calibration the calibration term of sigma
    # is not realised in the errors (one bag is one draw of a systematic error)
    out["sigma_check"] = ("sigma_consistency_without_calibration" if cal_truth and s_rand is not None
                          else "sigma_consistency")
    return out


def write_products(cloud: Cloud, outdir: str | Path, origin: MapOrigin | None = None, crs: str = "map",
                   ply: bool = False, png: bool = True, leap_seconds: int = 18) -> dict:
    """Write ``cloud.las`` (+ ``cloud.ply``), ``cloud_topview.png`` and, with truth,
    ``cloud_truth_errors.png`` into ``outdir``; returns the figures for report.json."""
    from mls_georef.export import write_las, write_ply, write_topview_png

    out = Path(outdir)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise OfflineError(f"{out}: cannot create the output directory ({exc.strerror})") from None
    if origin is not None and origin != cloud.origin:
        raise OfflineError("write_products: the cloud is in a different map origin than the one given")
    files = {}
    meta = write_las(cloud, out / "cloud.las", crs=crs, leap_seconds=leap_seconds)
    files["las"] = str(out / "cloud.las")
    if ply:
        write_ply(cloud, out / "cloud.ply", leap_seconds=leap_seconds)
        files["ply"] = str(out / "cloud.ply")
    if png:
        traj_xy = cloud.trajectory.pos_map[:, :2] if cloud.trajectory is not None else None
        write_topview_png(cloud, out / "cloud_topview.png", traj_xy)
        files["topview_png"] = str(out / "cloud_topview.png")
    summary: dict[str, Any] = {"points": int(len(cloud)), "counts": dict(cloud.counts), "files": files,
                               "crs": meta["crs"], "epsg": meta["epsg"], "map_origin": cloud.origin.as_dict(),
                               "datum": cloud.datum, "damage": cloud.damage}
    if len(cloud) and np.isfinite(cloud.sigma).any():
        s = cloud.sigma[np.isfinite(cloud.sigma)]
        summary["sigma_m"] = {"mean": float(s.mean()), "rms": float(np.sqrt(np.mean(s.astype(float) ** 2))),
                              "p95": float(np.percentile(s, 95))}
    ts = truth_summary(cloud)
    if ts is not None:
        summary["truth_points"] = ts
        if png and ts.get("matched"):
            write_truth_figure(cloud, out / "cloud_truth_errors.png")
            files["truth_errors_png"] = str(out / "cloud_truth_errors.png")
    return summary


def write_truth_figure(cloud: Cloud, path: str | Path, max_points: int = 500_000) -> None:
    """Per-point truth errors: histogram of the 3-D error and error/sigma against range."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    err = cloud.extra["truth_error"]
    ok = np.flatnonzero(np.all(np.isfinite(err), axis=1))
    if len(ok) > max_points:   # a fixed subset is plenty for histograms and bin RMS
        ok = np.sort(np.random.default_rng(0).choice(ok, max_points, replace=False))
    e3 = np.linalg.norm(err[ok], axis=1)
    r = cloud.range_m[ok]
    s = cloud.sigma[ok].astype(float)
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(12, 4.5), dpi=100)
    a1.hist(e3 * 100, bins=100, range=(0, np.percentile(e3 * 100, 99.5)), color="C0")
    a1.set_xlabel("3-D error against the true hit point [cm]")
    a1.set_ylabel("points")
    a1.set_title(f"RMS {np.sqrt(np.mean(e3**2)) * 100:.2f} cm, median {np.median(e3) * 100:.2f} cm")
    edges = np.linspace(0, max(float(r.max()), 1.0), 16)
    idx = np.digitize(r, edges) - 1
    cen, rms_e, rms_s = [], [], []
    for i in range(len(edges) - 1):
        m = idx == i
        if m.sum() > 20:
            cen.append(0.5 * (edges[i] + edges[i + 1]))
            rms_e.append(np.sqrt(np.mean(e3[m] ** 2)))
            rms_s.append(np.sqrt(np.mean(s[m] ** 2)))
    a2.plot(cen, np.array(rms_e) * 100, "o-", label="RMS 3-D error")
    a2.plot(cen, np.array(rms_s) * 100, "s--", label="RMS sigma (propagated)")
    a2.set_xlabel("range [m]")
    a2.set_ylabel("[cm]")
    a2.legend()
    a2.set_title("error and propagated sigma per range bin")
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


# --------------------------------------------------------------------------------------------
# Inputs for `mls process` (lookup order of the contract) and truth helpers
# --------------------------------------------------------------------------------------------
def _stats(x: np.ndarray) -> dict:
    a = np.abs(x)
    return {"points": int(len(x)), "mean_m": float(np.mean(x)), "median_m": float(np.median(x)),
            "rms_m": float(np.sqrt(np.mean(x**2))), "p95_abs_m": float(np.percentile(a, 95))}


def scene_distance_summary(cloud: Cloud, scene: Any, max_points: int = 200_000, seed: int = 0) -> dict:
    """Signed distance of the points to the true scene surfaces (``scene.distance(points)`` of
    mls_sim): mean, median, RMS, p95 of |d| [m], overall and per surface kind. At most
    ``max_points`` (a fixed random subset) are evaluated."""
    n = len(cloud)
    idx = np.arange(n)
    if n > max_points:
        idx = np.sort(np.random.default_rng(seed).choice(n, max_points, replace=False))
    if not len(idx):
        return {"points": 0}
    dist, sid = scene.distance(cloud.xyz[idx])
    out = _stats(dist)
    out["evaluated_of"] = int(n)
    kinds = scene.kinds() if hasattr(scene, "kinds") else None
    if kinds is not None and len(kinds):
        k = kinds[np.clip(sid, 0, len(kinds) - 1)]
        out["by_kind"] = {str(kind): _stats(dist[k == kind]) for kind in np.unique(k) if (k == kind).sum() >= 10}
    return out


def scene_from_bag(bag: Bag) -> Any | None:
    """The simulator's scene from the bag metadata (``mls.scene``), or None (no scene, no mls_sim)."""
    text = bag.custom_data.get(contract.META_SCENE)
    if not text:
        return None
    try:
        from mls_sim.scene import scene_from_yaml
    except ImportError:  # pragma: no cover - the simulator is part of the package
        return None
    return scene_from_yaml(text, f"{bag.path} (metadata {contract.META_SCENE})")
