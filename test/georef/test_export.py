"""LAS 1.4 round trip (coordinates, GPS time, sigma, WKT, metadata), UTM export, PLY and PNG."""

import laspy
import numpy as np
import pyproj
import pytest

from mls.earth import MapOrigin
from mls.timebase import GPS_UNIX_OFFSET_S
from mls_georef.export import read_las_metadata, topocentric_crs, write_las, write_ply, write_topview_png
from mls_georef.georef import Cloud

ORIGIN = MapOrigin(48.137154, 11.576124, 519.5)


def _cloud(n=5000, seed=0):
    rng = np.random.default_rng(seed)
    xyz = rng.uniform([-200, -150, -5], [300, 250, 40], (n, 3))
    t_ns = 1_700_000_000 * 10**9 + np.sort(rng.integers(0, 60 * 10**9, n))
    return Cloud(xyz, t_ns, rng.uniform(0, 5000, n).astype(np.float32),
                 rng.uniform(-135, 135, n).astype(np.float32), rng.uniform(0.1, 30, n).astype(np.float32),
                 rng.integers(0, 1081, n).astype(np.int32), t_ns, rng.uniform(0.005, 0.03, n).astype(np.float32),
                 ORIGIN, "ETRS89")


def test_las_round_trip(tmp_path):
    c = _cloud()
    write_las(c, tmp_path / "c.las")
    las = laspy.read(tmp_path / "c.las")
    assert str(las.header.version) == "1.4" and las.header.point_format.id == 6
    np.testing.assert_allclose(np.stack([las.x, las.y, las.z], -1), c.xyz, atol=0.6e-4)  # 0.1 mm scale
    np.testing.assert_allclose(las.header.scales, 1e-4)
    # Adjusted Standard GPS time: GPS seconds − 1e9, global-encoding bit 0 set
    assert las.header.global_encoding.gps_time_type == laspy.header.GpsTimeType.STANDARD
    assert las.header.global_encoding.value & 1 == 1
    gps = c.t_ns / 1e9 - GPS_UNIX_OFFSET_S + 18 - 1e9
    np.testing.assert_allclose(las.gps_time, gps, atol=1e-6)
    np.testing.assert_allclose(las.sigma, c.sigma)
    np.testing.assert_allclose(las.scan_angle * 0.006, c.scan_angle_deg, atol=0.0031)
    np.testing.assert_array_equal(las.intensity, np.round(c.intensity).astype(np.uint16))
    # the WKT is the topocentric frame: transforming the geodetic position of map points gives map
    assert las.header.global_encoding.wkt
    crs = las.header.parse_crs()
    assert crs is not None and "topocentric" in crs.to_wkt()
    lat, lon, h = ORIGIN.map_to_geodetic(c.xyz[:10])
    tr = pyproj.Transformer.from_crs(crs.geodetic_crs, crs, always_xy=True)
    np.testing.assert_allclose(np.stack(tr.transform(lon, lat, h), -1), c.xyz[:10], atol=1e-5)
    assert "ETRS89" in crs.geodetic_crs.name
    meta = read_las_metadata(tmp_path / "c.las")
    assert meta["map_origin"] == ORIGIN.as_dict() and meta["datum"] == "ETRS89" and meta["crs"] == "map"


def test_las_utm(tmp_path):
    c = _cloud(500)
    c.datum = "WGS84"
    meta = write_las(c, tmp_path / "u.las", crs="utm")
    assert meta["epsg"] == 32632
    las = laspy.read(tmp_path / "u.las")
    crs = las.header.parse_crs()
    assert crs.to_epsg() in (32632, None) and "32N" in crs.name
    lat, lon, h = ORIGIN.map_to_geodetic(c.xyz)
    e, n = pyproj.Transformer.from_crs("EPSG:4326", "EPSG:32632", always_xy=True).transform(lon, lat)
    np.testing.assert_allclose(las.x, e, atol=1e-4)
    np.testing.assert_allclose(las.y, n, atol=1e-4)
    np.testing.assert_allclose(las.z, h, atol=1e-4)   # ellipsoidal heights


def test_topocentric_crs_origin_is_zero():
    crs = topocentric_crs(ORIGIN)
    tr = pyproj.Transformer.from_crs("EPSG:4979", crs, always_xy=True)
    np.testing.assert_allclose(tr.transform(ORIGIN.lon_deg, ORIGIN.lat_deg, ORIGIN.h_m), 0.0, atol=1e-6)


def test_bad_crs_option(tmp_path):
    from mls_georef.export import ExportError

    with pytest.raises(ExportError, match="utm"):
        write_las(_cloud(10), tmp_path / "x.las", crs="lv95")


def test_ply_and_png(tmp_path):
    c = _cloud(2000)
    write_ply(c, tmp_path / "c.ply")
    raw = (tmp_path / "c.ply").read_bytes()
    head, body = raw.split(b"end_header\n", 1)
    assert b"element vertex 2000" in head and len(body) == 2000 * 40
    a = np.frombuffer(body, dtype=[("x", "<f8"), ("y", "<f8"), ("z", "<f8"), ("i", "<f4"), ("s", "<f4"), ("t", "<f8")])
    np.testing.assert_array_equal(a["x"], c.xyz[:, 0])
    write_topview_png(c, tmp_path / "top.png", trajectory_xy=c.xyz[::100, :2])
    png = (tmp_path / "top.png").read_bytes()
    assert png[:8] == b"\x89PNG\r\n\x1a\n" and len(png) > 10_000
