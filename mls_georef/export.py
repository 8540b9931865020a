"""Products of a georeferenced cloud: LAS 1.4 (laspy), optional PLY, and a top-view PNG.

LAS (point format 6, version 1.4):
- coordinates in ``map`` (local ENU at the map origin, the default) with a WKT2 of that
  topocentric frame (EPSG method 9837 "Geographic/topocentric conversions" on the datum's
  geographic 3-D CRS), or with ``crs='utm'`` UTM easting/northing and ellipsoidal height with the
  zone's EPSG code (326zz/327zz for WGS84, 258zz for ETRS89) in a WKT;
- scales 0.1 mm and offsets at the floor of the minimum;
- Adjusted Standard GPS time (GPS seconds − 1e9) with the global-encoding bit set;
- intensity (uint16, clipped), scan angle (the laser angle a, 0.006° units), return 1 of 1;
- an extra dimension ``sigma`` (float32, m): the 3-D RMS radius of the point's covariance;
- a VLR (user_id "mls", record 1) with a JSON of the map origin, datum, frame, CRS and counts.
"""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from mls.earth import MapOrigin
from mls.errors import MlsError
from mls.timebase import DEFAULT_LEAP_SECONDS, unix_to_las_gps_time

from mls_georef.georef import Cloud, map_to_utm, utm_epsg

LAS_SCALE = 1e-4
MLS_VLR_USER_ID = "mls"
MLS_VLR_RECORD_ID = 1

#: Geographic 3-D CRS of the datums the GNSS config may name.
DATUM_GEOG3D_EPSG = {"WGS84": 4979, "ETRS89": 4937, "ITRF2014": 7912, "ITRF2020": 9989, "ITRF2008": 7911,
                     "NAD83": 4269, "GDA2020": 7843}


class ExportError(MlsError):
    """A product cannot be written (unknown CRS option, unwritable directory)."""


def _datum_key(datum: str) -> str:
    return datum.upper().replace(" ", "").replace("-", "").replace("_", "")


def geographic_crs(datum: str = "WGS84"):
    """pyproj geographic 3-D CRS of the GNSS datum (WGS84 when the name is not known)."""
    import pyproj

    return pyproj.CRS.from_epsg(DATUM_GEOG3D_EPSG.get(_datum_key(datum), 4979))


def topocentric_crs(origin: MapOrigin, datum: str = "WGS84"):
    """pyproj CRS of ``map``: local ENU (topocentric) at the origin on the datum's ellipsoid."""
    import pyproj

    schema = "https://proj.org/schemas/v0.7/projjson.schema.json"
    base = json.loads(geographic_crs(datum).to_json())
    conv = {"type": "Conversion", "name": "mls map: topocentric ENU",
            "method": {"name": "Geographic/topocentric conversions", "id": {"authority": "EPSG", "code": 9837}},
            "parameters": [
                {"name": "Latitude of topocentric origin", "value": float(origin.lat_deg), "unit": "degree",
                 "id": {"authority": "EPSG", "code": 8834}},
                {"name": "Longitude of topocentric origin", "value": float(origin.lon_deg), "unit": "degree",
                 "id": {"authority": "EPSG", "code": 8835}},
                {"name": "Ellipsoidal height of topocentric origin", "value": float(origin.h_m), "unit": "metre",
                 "id": {"authority": "EPSG", "code": 8836}}]}
    cs = {"type": "CoordinateSystem", "subtype": "Cartesian", "axis": [
        {"name": "topocentric East", "abbreviation": "E", "direction": "east", "unit": "metre"},
        {"name": "topocentric North", "abbreviation": "N", "direction": "north", "unit": "metre"},
        {"name": "topocentric Up", "abbreviation": "U", "direction": "up", "unit": "metre"}]}
    doc = {"$schema": schema, "type": "ProjectedCRS",
           "name": f"mls map: local ENU at lat {origin.lat_deg:.9f} lon {origin.lon_deg:.9f} h {origin.h_m:.4f} "
                   f"({datum})",
           "base_crs": base, "conversion": conv, "coordinate_system": cs}
    return pyproj.CRS.from_json_dict(doc)


def utm_crs_epsg(origin: MapOrigin, datum: str = "WGS84") -> int:
    """EPSG of the UTM zone of the origin on the datum (ETRS89 zones 28-38 N: 258zz, else WGS84 326zz/327zz)."""
    wgs = utm_epsg(origin)
    zone = wgs % 100
    if _datum_key(datum) == "ETRS89" and wgs < 32700 and 28 <= zone <= 38:
        return 25800 + zone
    return wgs


def _utm_coordinates(xyz_map: np.ndarray, origin: MapOrigin, datum: str) -> tuple[np.ndarray, int]:
    import pyproj

    epsg = utm_crs_epsg(origin, datum)
    if epsg == utm_epsg(origin):
        return map_to_utm(xyz_map, origin, epsg)
    crs = pyproj.CRS.from_epsg(epsg).to_3d()
    lat, lon, h = origin.map_to_geodetic(xyz_map)
    tr = pyproj.Transformer.from_crs(crs.geodetic_crs, crs, always_xy=True)
    e, n, hh = tr.transform(lon, lat, h)
    return np.stack([e, n, hh], -1), epsg


def las_metadata(cloud: Cloud, crs_name: str, epsg: int | None) -> dict:
    return {"map_origin": cloud.origin.as_dict(), "datum": cloud.datum, "crs": crs_name, "epsg": epsg,
            "frame": "map (local ENU at map_origin)" if crs_name == "map" else f"UTM EPSG:{epsg}, ellipsoidal heights",
            "time": "Adjusted Standard GPS time (GPS seconds - 1e9)", "points": int(len(cloud)),
            "sigma": "3-D RMS radius sqrt(trace(C)) of the propagated covariance, m",
            "scan_angle": "laser angle a of the return (s-frame, counter-clockwise from x), deg",
            "trajectory": getattr(cloud.trajectory, "label", None) if cloud.trajectory is not None else None}


def write_las(cloud: Cloud, path: str | Path, crs: str = "map", leap_seconds: int = DEFAULT_LEAP_SECONDS) -> dict:
    """Write ``cloud`` as LAS 1.4 (see the module docstring). Returns the metadata written to the VLR."""
    import laspy

    if crs not in ("map", "utm"):
        raise ExportError(f"--crs {crs!r}: expected 'map' or 'utm'")
    path = Path(path)
    if crs == "utm":
        xyz, epsg = _utm_coordinates(cloud.xyz, cloud.origin, cloud.datum)
        import pyproj

        wkt = pyproj.CRS.from_epsg(epsg).to_3d().to_wkt()
    else:
        xyz, epsg = np.asarray(cloud.xyz, float), None
        wkt = topocentric_crs(cloud.origin, cloud.datum).to_wkt()
    header = laspy.LasHeader(point_format=6, version="1.4")
    header.system_identifier = "mls mobile laser scanning"[:32]
    header.generating_software = "mls georef"[:32]
    header.scales = np.array([LAS_SCALE] * 3)
    header.offsets = np.floor(xyz.min(axis=0)) if len(xyz) else np.zeros(3)
    header.global_encoding.gps_time_type = laspy.header.GpsTimeType.STANDARD
    header.add_extra_dim(laspy.ExtraBytesParams(name="sigma", type=np.float32,
                                                description="3-D RMS radius [m]"))
    header.vlrs.append(laspy.vlrs.known.WktCoordinateSystemVlr(wkt))
    header.global_encoding.wkt = True
    meta = las_metadata(cloud, crs, epsg)
    header.vlrs.append(laspy.VLR(user_id=MLS_VLR_USER_ID, record_id=MLS_VLR_RECORD_ID,
                                 description="mls map origin and datum (JSON)",
                                 record_data=json.dumps(meta).encode("utf-8")))
    las = laspy.LasData(header, points=laspy.ScaleAwarePointRecord.zeros(len(xyz), header=header))
    las.x, las.y, las.z = xyz[:, 0], xyz[:, 1], xyz[:, 2]
    las.gps_time = unix_to_las_gps_time(np.asarray(cloud.t_ns, np.int64) / 1e9, leap_seconds)
    inten = np.nan_to_num(np.asarray(cloud.intensity, float), nan=0.0)
    las.intensity = np.clip(np.round(inten), 0, 65535).astype(np.uint16)
    las.scan_angle = np.clip(np.round(np.asarray(cloud.scan_angle_deg, float) / 0.006), -30000, 30000).astype(np.int16)
    las.return_number = np.ones(len(xyz), np.uint8)
    las.number_of_returns = np.ones(len(xyz), np.uint8)
    las.sigma = np.asarray(cloud.sigma, np.float32)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        las.write(str(path))
    except OSError as exc:
        raise ExportError(f"{path}: cannot write LAS ({exc.strerror or exc})") from None
    return meta


def read_las_metadata(path: str | Path) -> dict:
    """The mls JSON VLR of a LAS file written by :func:`write_las`."""
    import laspy

    with laspy.open(str(path)) as f:
        for v in f.header.vlrs:
            if v.user_id == MLS_VLR_USER_ID and v.record_id == MLS_VLR_RECORD_ID:
                return json.loads(bytes(v.record_data).decode("utf-8"))
    raise ExportError(f"{path}: no mls metadata VLR")


def write_ply(cloud: Cloud, path: str | Path, leap_seconds: int = DEFAULT_LEAP_SECONDS) -> None:
    """Binary little-endian PLY: x, y, z (float64, map), intensity, sigma (float32), gps_time (float64)."""
    n = len(cloud)
    dt = np.dtype([("x", "<f8"), ("y", "<f8"), ("z", "<f8"), ("intensity", "<f4"), ("sigma", "<f4"),
                   ("gps_time", "<f8")])
    a = np.empty(n, dt)
    a["x"], a["y"], a["z"] = cloud.xyz[:, 0], cloud.xyz[:, 1], cloud.xyz[:, 2]
    a["intensity"] = cloud.intensity
    a["sigma"] = cloud.sigma
    a["gps_time"] = unix_to_las_gps_time(np.asarray(cloud.t_ns) / 1e9, leap_seconds)
    o = cloud.origin
    head = ("ply\nformat binary_little_endian 1.0\n"
            f"comment mls map: local ENU at lat {o.lat_deg:.9f} lon {o.lon_deg:.9f} h {o.h_m:.4f} ({cloud.datum})\n"
            "comment gps_time: Adjusted Standard GPS time (GPS seconds - 1e9); sigma: 3-D RMS radius m\n"
            f"element vertex {n}\nproperty double x\nproperty double y\nproperty double z\n"
            "property float intensity\nproperty float sigma\nproperty double gps_time\nend_header\n")
    try:
        with open(path, "wb") as f:
            f.write(head.encode("ascii"))
            f.write(a.tobytes())
    except OSError as exc:
        raise ExportError(f"{path}: cannot write PLY ({exc.strerror})") from None


def write_topview_png(cloud: Cloud, path: str | Path, trajectory_xy: np.ndarray | None = None,
                      cell_m: float | None = None, title: str | None = None) -> None:
    """Top view of the cloud (map E/N) coloured by the highest point per cell, trajectory in black."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    xyz = cloud.xyz
    fig, ax = plt.subplots(figsize=(9, 8), dpi=110)
    if len(xyz):
        lo, hi = xyz[:, :2].min(0), xyz[:, :2].max(0)
        span = float(max(hi - lo))
        cell = cell_m or max(span / 1200.0, 0.02)
        nx = int((hi[0] - lo[0]) / cell) + 1
        ny = int((hi[1] - lo[1]) / cell) + 1
        ix = ((xyz[:, 0] - lo[0]) / cell).astype(np.int64)
        iy = ((xyz[:, 1] - lo[1]) / cell).astype(np.int64)
        img = np.full(nx * ny, -np.inf)
        np.maximum.at(img, iy * nx + ix, xyz[:, 2])
        img = img.reshape(ny, nx)
        img[~np.isfinite(img)] = np.nan
        vmin, vmax = np.nanpercentile(img, [2, 98])
        im = ax.imshow(img, origin="lower", extent=(lo[0], lo[0] + nx * cell, lo[1], lo[1] + ny * cell),
                       cmap="viridis", vmin=vmin, vmax=vmax if vmax > vmin else vmin + 1, interpolation="nearest")
        fig.colorbar(im, ax=ax, shrink=0.8, label="height in map (up) [m]")
    if trajectory_xy is not None and len(trajectory_xy):
        ax.plot(trajectory_xy[:, 0], trajectory_xy[:, 1], "k-", lw=1.0, label="trajectory (base_link)")
        ax.legend(loc="upper right")
    ax.set_xlabel("East [m]")
    ax.set_ylabel("North [m]")
    ax.set_aspect("equal")
    o = cloud.origin
    ax.set_title(title or f"{len(xyz):,} points, map origin {o.lat_deg:.6f}°, {o.lon_deg:.6f}°, {o.h_m:.2f} m")
    fig.tight_layout()
    try:
        fig.savefig(path)
    except OSError as exc:
        raise ExportError(f"{path}: cannot write PNG ({exc.strerror})") from None
    finally:
        plt.close(fig)
