"""Mesh and cloud readers/writers against hand-written files with known content."""
import struct

import numpy as np
import pytest

from mls_georef.evaluate.io import (CC_SF_NAME, Cloud, EvalInputError, read_cloud, read_mesh, read_ply,
                                    write_cloud_with_distance, write_ply)

TRI_V = np.array([[0.0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0.5]])


def test_ply_ascii_with_quad_and_extra_properties(tmp_path):
    p = tmp_path / "m.ply"
    p.write_text("ply\nformat ascii 1.0\ncomment hi\nelement vertex 4\nproperty float x\nproperty float y\n"
                 "property float z\nproperty uchar red\nelement face 1\nproperty list uchar int vertex_indices\n"
                 "end_header\n0 0 0 1\n1 0 0 2\n1 1 0 3\n0 1 0.5 4\n4 0 1 2 3\n")
    V, F = read_mesh(p)
    assert V == pytest.approx(TRI_V)
    assert F.tolist() == [[0, 1, 2], [0, 2, 3]]
    props, _ = read_ply(p)
    assert props["red"].tolist() == [1, 2, 3, 4]


@pytest.mark.parametrize("bo,fmt", [("<", "binary_little_endian"), (">", "binary_big_endian")])
def test_ply_binary_triangles_and_polygons(tmp_path, bo, fmt):
    head = (f"ply\nformat {fmt} 1.0\nelement vertex 4\nproperty double x\nproperty double y\nproperty double z\n"
            "element face 2\nproperty list uchar uint vertex_indices\nend_header\n").encode()
    body = TRI_V.astype(bo + "f8").tobytes()
    body += struct.pack(bo + "B3I", 3, 0, 1, 2) + struct.pack(bo + "B3I", 3, 0, 2, 3)
    (tmp_path / "t.ply").write_bytes(head + body)
    V, F = read_mesh(tmp_path / "t.ply")
    assert V == pytest.approx(TRI_V) and F.tolist() == [[0, 1, 2], [0, 2, 3]]
    body = TRI_V.astype(bo + "f8").tobytes() + struct.pack(bo + "B4I", 4, 0, 1, 2, 3) + struct.pack(bo + "B3I", 3, 0, 1, 3)
    (tmp_path / "q.ply").write_bytes(head + body)
    V, F = read_mesh(tmp_path / "q.ply")
    assert F.tolist() == [[0, 1, 2], [0, 2, 3], [0, 1, 3]]


def test_obj_with_slashes_and_negative_indices(tmp_path):
    p = tmp_path / "m.obj"
    p.write_text("# c\nv 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0.5\nvn 0 0 1\nf 1/1/1 2/2/1 3/3/1\nf -4 -2 -1\n")
    V, F = read_mesh(p)
    assert V == pytest.approx(TRI_V) and F.tolist() == [[0, 1, 2], [0, 2, 3]]


def test_stl_binary_and_ascii(tmp_path):
    tri = TRI_V[[0, 1, 2]]
    b = b"\0" * 80 + struct.pack("<I", 1) + struct.pack("<12fH", 0, 0, 1, *tri.ravel(), 0)
    (tmp_path / "b.stl").write_bytes(b)
    V, F = read_mesh(tmp_path / "b.stl")
    assert V == pytest.approx(tri) and F.tolist() == [[0, 1, 2]]
    (tmp_path / "a.stl").write_text("solid s\nfacet normal 0 0 1\nouter loop\n" +
                                    "".join(f"vertex {x} {y} {z}\n" for x, y, z in tri) + "endloop\nendfacet\nendsolid s\n")
    V, F = read_mesh(tmp_path / "a.stl")
    assert V == pytest.approx(tri) and F.tolist() == [[0, 1, 2]]


def test_ply_cloud_output_carries_the_cloudcompare_scalar_field(tmp_path):
    xyz = np.array([[364000.123456, 5621000.654321, 100.5], [1.0, 2.0, 3.0]])
    cloud = Cloud(xyz, {"intensity": np.array([0.5, 0.25], np.float32)})
    p = write_cloud_with_distance(cloud, np.array([0.001, -0.002]), tmp_path)
    head = p.read_bytes().split(b"end_header")[0].decode()
    assert f"property float scalar_{CC_SF_NAME}" in head and "property double x" in head
    back = read_cloud(p)
    assert np.array_equal(back.xyz, xyz)                     # double coordinates survive
    assert back.fields["scalar_" + CC_SF_NAME] == pytest.approx([0.001, -0.002], rel=1e-6)
    assert back.fields["scalar_intensity"] == pytest.approx([0.5, 0.25])


def test_las_roundtrip_with_range_extra_dim(tmp_path):
    import laspy
    h = laspy.LasHeader(point_format=6, version="1.4")
    h.offsets, h.scales = [364000, 5621000, 100], [0.0001, 0.0001, 0.0001]
    h.add_extra_dim(laspy.ExtraBytesParams(name="range", type=np.float32))
    las = laspy.LasData(h, points=laspy.ScaleAwarePointRecord.zeros(2, header=h))
    las.x = np.array([364001.0, 364002.5])
    las.y = np.array([5621003.0, 5621004.0])
    las.z = np.array([101.0, 102.25])
    las.range = np.array([4.0, 12.5], np.float32)
    las.write(tmp_path / "c.las")
    c = read_cloud(tmp_path / "c.las")
    assert c.xyz == pytest.approx(np.array([[364001.0, 5621003.0, 101.0], [364002.5, 5621004.0, 102.25]]), abs=1e-4)
    assert c.fields["range"].tolist() == [4.0, 12.5]
    out = write_cloud_with_distance(c, np.array([0.0125, -0.5]), tmp_path)
    back = laspy.read(out)
    assert np.asarray(back[CC_SF_NAME]).tolist() == [0.0125, -0.5]
    assert np.asarray(back.range).tolist() == [4.0, 12.5]


def test_bag_points_topic(tmp_path):
    from mls import contract
    from mls.bags import BagWriter
    from mls.messages import point_cloud2
    pts = np.zeros(3, contract.POINT_DTYPE)
    pts["x"], pts["y"], pts["z"], pts["sigma"] = [1, 2, 3], [4, 5, 6], [7, 8, 9], [0.01, 0.02, 0.03]
    with BagWriter(tmp_path / "bag") as w:
        w.add_topic("/points", "sensor_msgs/msg/PointCloud2")
        w.write("/points", 10, point_cloud2(10, pts[:2]))
        w.write("/points", 20, point_cloud2(20, pts[2:]))
    c = read_cloud(tmp_path / "bag")
    assert c.xyz.tolist() == [[1, 4, 7], [2, 5, 8], [3, 6, 9]]
    assert c.fields["sigma"] == pytest.approx([0.01, 0.02, 0.03])
    with pytest.raises(EvalInputError, match="no topic /nope"):
        read_cloud(tmp_path / "bag", topic="/nope")


def test_bad_files_are_named_errors(tmp_path):
    (tmp_path / "x.ply").write_text("not a ply\n")
    with pytest.raises(EvalInputError, match="x.ply: not a PLY"):
        read_mesh(tmp_path / "x.ply")
    write_ply(tmp_path / "c.ply", np.zeros((2, 3)))
    with pytest.raises(EvalInputError, match="no faces"):
        read_mesh(tmp_path / "c.ply")
    (tmp_path / "t.ply").write_bytes(b"ply\nformat binary_little_endian 1.0\nelement vertex 9\nproperty double x\n"
                                     b"property double y\nproperty double z\nend_header\n" + b"\0" * 20)
    with pytest.raises(EvalInputError, match="truncated"):
        read_cloud(tmp_path / "t.ply")
    with pytest.raises(EvalInputError, match="no such"):
        read_cloud(tmp_path / "missing.las")
    (tmp_path / "bad.obj").write_text("v 0 0 zero\n")
    with pytest.raises(EvalInputError, match="line 1"):
        read_mesh(tmp_path / "bad.obj")
    (tmp_path / "bad.las").write_bytes(b"LASF" + b"\0" * 50)
    with pytest.raises(EvalInputError, match="bad.las"):
        read_cloud(tmp_path / "bad.las")


def test_laz_is_read_when_a_backend_is_installed(tmp_path):
    import laspy
    if not laspy.LazBackend.detect_available():
        pytest.skip("no LAZ backend (pip install lazrs)")
    h = laspy.LasHeader(point_format=6, version="1.4")
    h.offsets, h.scales = [0, 0, 0], [0.001, 0.001, 0.001]
    las = laspy.LasData(h, points=laspy.ScaleAwarePointRecord.zeros(3, header=h))
    las.x, las.y, las.z = np.array([1.0, 2, 3]), np.array([4.0, 5, 6]), np.array([7.0, 8, 9])
    las.write(tmp_path / "c.laz")
    assert read_cloud(tmp_path / "c.laz").xyz.tolist() == [[1, 4, 7], [2, 5, 8], [3, 6, 9]]
