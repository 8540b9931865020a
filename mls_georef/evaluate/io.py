"""Readers and writers for evaluation inputs and outputs: triangle meshes (PLY ascii/binary, OBJ,
STL) and point clouds (LAS/LAZ with extra dimensions, PLY, a processed bag's ``/points``).

Coordinates are returned as float64 metres in the file's own frame (``map`` for mls products);
per-point attributes (intensity, sigma, range, LAS extra dimensions, PLY properties) are kept by name.
Every problem is an :class:`EvalInputError` naming the file.
"""
from __future__ import annotations

import re
import struct
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from mls.errors import MlsError

#: The scalar-field name CloudCompare itself writes for C2M (and shows when it loads a PLY).
CC_SF_NAME = "C2M_signed_distances"


class EvalInputError(MlsError):
    """An evaluation input (cloud, reference, control points) that cannot be read; names the file."""


@dataclass
class Cloud:
    """A point cloud: xyz (N, 3) float64 m; fields: per-point arrays by name; las: the laspy
    LasData when read from LAS/LAZ (so outputs can keep every original attribute)."""

    xyz: np.ndarray
    fields: dict[str, np.ndarray] = field(default_factory=dict)
    source: str = ""
    las: Any = None


# ---------------------------------------------------------------------------------------- PLY
_PLY_TYPES = {"char": "i1", "int8": "i1", "uchar": "u1", "uint8": "u1", "short": "i2", "int16": "i2",
              "ushort": "u2", "uint16": "u2", "int": "i4", "int32": "i4", "uint": "u4", "uint32": "u4",
              "float": "f4", "float32": "f4", "double": "f8", "float64": "f8"}


@dataclass
class _PlyElement:
    name: str
    count: int
    props: list  # (name, type) or (name, ("list", count_type, item_type))


def _ply_header(fh, path: Path):
    first = fh.readline()
    if first.strip() != b"ply":
        raise EvalInputError(f"{path}: not a PLY file (first line {first[:20]!r})")
    fmt, elems = None, []
    while True:
        line = fh.readline()
        if not line:
            raise EvalInputError(f"{path}: PLY header has no end_header")
        words = line.decode("ascii", "replace").split()
        if not words or words[0] in ("comment", "obj_info"):
            continue
        if words[0] == "format":
            fmt = words[1]
        elif words[0] == "element":
            elems.append(_PlyElement(words[1], int(words[2]), []))
        elif words[0] == "property":
            if not elems:
                raise EvalInputError(f"{path}: PLY property before any element")
            try:
                if words[1] == "list":
                    elems[-1].props.append((words[4], ("list", _PLY_TYPES[words[2]], _PLY_TYPES[words[3]])))
                else:
                    elems[-1].props.append((words[2], _PLY_TYPES[words[1]]))
            except (KeyError, IndexError):
                raise EvalInputError(f"{path}: PLY header line not understood: {line.strip()!r}") from None
        elif words[0] == "end_header":
            break
    if fmt not in ("ascii", "binary_little_endian", "binary_big_endian"):
        raise EvalInputError(f"{path}: PLY format {fmt!r} not supported")
    return fmt, elems


def read_ply(path: str | Path) -> tuple[dict[str, np.ndarray], np.ndarray | None]:
    """PLY -> (vertex properties by name, faces (M, 3) int64 or None). Polygons are fanned."""
    path = Path(path)
    try:
        with open(path, "rb") as fh:
            fmt, elems = _ply_header(fh, path)
            body = fh.read()
    except OSError as exc:
        raise EvalInputError(f"{path}: cannot read ({exc.strerror})") from None
    try:
        if fmt == "ascii":
            return _ply_ascii(body, elems, path)
        return _ply_binary(body, elems, "<" if fmt == "binary_little_endian" else ">", path)
    except EvalInputError:
        raise
    except (ValueError, IndexError, struct.error) as exc:
        raise EvalInputError(f"{path}: PLY body does not match its header ({exc})") from None


def _fan(polys: list) -> np.ndarray:
    tris = [(p[0], p[i], p[i + 1]) for p in polys for i in range(1, len(p) - 1)]
    return np.array(tris, np.int64).reshape(-1, 3)


def _ply_ascii(body: bytes, elems, path: Path):
    lines = body.decode("ascii", "replace").splitlines()
    pos, verts, faces = 0, {}, None
    for el in elems:
        rows = lines[pos:pos + el.count]
        if len(rows) < el.count:
            raise EvalInputError(f"{path}: PLY element {el.name!r} has {len(rows)} of {el.count} lines")
        pos += el.count
        has_list = any(isinstance(t, tuple) for _, t in el.props)
        if el.name == "vertex":
            if has_list:
                raise EvalInputError(f"{path}: PLY vertex element with a list property is not supported")
            arr = np.array(" ".join(rows).split(), dtype=np.float64).reshape(el.count, len(el.props))
            verts = {name: arr[:, i].astype(t) if t[0] in "iu" else arr[:, i] for i, (name, t) in enumerate(el.props)}
        elif el.name == "face":
            polys = []
            li = [i for i, (_, t) in enumerate(el.props) if isinstance(t, tuple)]
            if not li:
                continue
            for r in rows:
                w = r.split()
                j = 0
                for i, (_, t) in enumerate(el.props):
                    if isinstance(t, tuple):
                        n = int(w[j])
                        if i == li[0]:
                            polys.append([int(x) for x in w[j + 1:j + 1 + n]])
                        j += 1 + n
                    else:
                        j += 1
            faces = _fan(polys)
    return verts, faces


def _ply_binary(body: bytes, elems, bo: str, path: Path):
    pos, verts, faces = 0, {}, None
    for el in elems:
        has_list = any(isinstance(t, tuple) for _, t in el.props)
        if not has_list:
            dt = np.dtype([(n, bo + t) for n, t in el.props])
            need = dt.itemsize * el.count
            if pos + need > len(body):
                raise EvalInputError(f"{path}: PLY element {el.name!r} truncated")
            arr = np.frombuffer(body, dt, el.count, pos)
            pos += need
            if el.name == "vertex":
                verts = {n: arr[n].astype(arr[n].dtype.newbyteorder("=")) for n in dt.names}
            continue
        # a list element: try the fixed layout "every list has 3 entries" first, else walk it
        fixed = []
        for n, t in el.props:
            fixed += [(n + "_n", bo + t[1]), (n, bo + t[2], (3,))] if isinstance(t, tuple) else [(n, bo + t)]
        dt = np.dtype(fixed)
        arr = None
        if pos + dt.itemsize * el.count <= len(body):
            arr = np.frombuffer(body, dt, el.count, pos)
            lists = [n for n, t in el.props if isinstance(t, tuple)]
            if not all(np.all(arr[n + "_n"] == 3) for n in lists):
                arr = None
        if arr is not None:
            pos += dt.itemsize * el.count
            if el.name == "face":
                key = "vertex_indices" if "vertex_indices" in arr.dtype.names else \
                      ("vertex_index" if "vertex_index" in arr.dtype.names else
                       [n for n, t in el.props if isinstance(t, tuple)][0])
                faces = arr[key].astype(np.int64)
            continue
        polys = []
        for _ in range(el.count):
            first = True
            for n, t in el.props:
                if isinstance(t, tuple):
                    cdt, idt = np.dtype(bo + t[1]), np.dtype(bo + t[2])
                    cnt = int(np.frombuffer(body, cdt, 1, pos)[0])
                    pos += cdt.itemsize
                    items = np.frombuffer(body, idt, cnt, pos)
                    pos += idt.itemsize * cnt
                    if first:
                        polys.append(items.astype(np.int64).tolist())
                        first = False
                else:
                    pos += np.dtype(t).itemsize
        if el.name == "face":
            faces = _fan(polys)
    return verts, faces


def write_ply(path: str | Path, xyz: np.ndarray, fields: dict[str, np.ndarray] | None = None,
              faces: np.ndarray | None = None) -> None:
    """Binary little-endian PLY: double x, y, z, then each field (int for integer arrays, double
    for float64, float otherwise)."""
    fields = fields or {}
    n = len(xyz)
    cols = [("x", "<f8"), ("y", "<f8"), ("z", "<f8")]
    for name, arr in fields.items():
        a = np.asarray(arr)
        cols.append((name, "<i4" if a.dtype.kind in "iub" else ("<f8" if a.dtype == np.float64 else "<f4")))
    rec = np.empty(n, dtype=cols)
    rec["x"], rec["y"], rec["z"] = xyz[:, 0], xyz[:, 1], xyz[:, 2]
    for name, arr in fields.items():
        rec[name] = arr
    tname = {"<f8": "double", "<f4": "float", "<i4": "int"}
    head = ["ply", "format binary_little_endian 1.0", "comment written by mls evaluate", f"element vertex {n}"]
    head += [f"property {tname[t]} {name}" for name, t in cols]
    if faces is not None:
        head += [f"element face {len(faces)}", "property list uchar int vertex_indices"]
    head.append("end_header")
    with open(path, "wb") as fh:
        fh.write(("\n".join(head) + "\n").encode("ascii"))
        fh.write(rec.tobytes())
        if faces is not None:
            fr = np.zeros(len(faces), dtype=[("n", "u1"), ("v", "<i4", (3,))])
            fr["n"], fr["v"] = 3, faces
            fh.write(fr.tobytes())


# ---------------------------------------------------------------------------------------- OBJ / STL
def read_obj(path: str | Path) -> tuple[np.ndarray, np.ndarray]:
    """Wavefront OBJ: ``v x y z`` and ``f i j k ...`` (1-based, negative = relative, ``i/t/n`` forms)."""
    path = Path(path)
    verts, polys = [], []
    try:
        with open(path, encoding="utf-8", errors="replace") as fh:
            for lineno, line in enumerate(fh, 1):
                if line.startswith("v "):
                    w = line.split()
                    verts.append((float(w[1]), float(w[2]), float(w[3])))
                elif line.startswith("f "):
                    idx = []
                    for tok in line.split()[1:]:
                        i = int(tok.split("/")[0])
                        idx.append(i - 1 if i > 0 else len(verts) + i)
                    polys.append(idx)
    except OSError as exc:
        raise EvalInputError(f"{path}: cannot read ({exc.strerror})") from None
    except (ValueError, IndexError):
        raise EvalInputError(f"{path}: line {lineno}: not a valid OBJ vertex or face") from None
    if not verts or not polys:
        raise EvalInputError(f"{path}: OBJ has no vertices or no faces")
    return np.array(verts, np.float64), _fan(polys)


def read_stl(path: str | Path) -> tuple[np.ndarray, np.ndarray]:
    """STL, binary or ASCII. Vertices are per facet (coincident ones are merged for the sign)."""
    path = Path(path)
    try:
        data = path.read_bytes()
    except OSError as exc:
        raise EvalInputError(f"{path}: cannot read ({exc.strerror})") from None
    if len(data) >= 84:
        n = struct.unpack_from("<I", data, 80)[0]
        if len(data) == 84 + 50 * n:
            rec = np.frombuffer(data, dtype=[("n", "<f4", (3,)), ("v", "<f4", (3, 3)), ("a", "<u2")], count=n, offset=84)
            V = rec["v"].reshape(-1, 3).astype(np.float64)
            return V, np.arange(len(V), dtype=np.int64).reshape(-1, 3)
    text = data.decode("ascii", "replace")
    if not text.lstrip().startswith("solid"):
        raise EvalInputError(f"{path}: neither a binary STL (size mismatch) nor an ASCII STL")
    nums = re.findall(r"vertex\s+(\S+)\s+(\S+)\s+(\S+)", text)
    if not nums or len(nums) % 3:
        raise EvalInputError(f"{path}: ASCII STL without complete facets")
    try:
        V = np.array(nums, dtype=np.float64)
    except ValueError:
        raise EvalInputError(f"{path}: ASCII STL vertex is not a number") from None
    return V, np.arange(len(V), dtype=np.int64).reshape(-1, 3)


def read_mesh(path: str | Path) -> tuple[np.ndarray, np.ndarray]:
    """A triangle mesh (vertices (N, 3) float64 m, faces (M, 3) int64) from PLY, OBJ or STL."""
    path = Path(path)
    if not path.is_file():
        raise EvalInputError(f"{path}: no such file")
    ext = path.suffix.lower()
    if ext == ".ply":
        props, faces = read_ply(path)
        if faces is None or len(faces) == 0:
            raise EvalInputError(f"{path}: PLY has no faces (a point cloud, not a mesh)")
        return _xyz(props, path), faces
    if ext == ".obj":
        return read_obj(path)
    if ext == ".stl":
        return read_stl(path)
    raise EvalInputError(f"{path}: unknown mesh format {ext!r} (PLY, OBJ or STL)")


def _xyz(props: dict, path: Path) -> np.ndarray:
    if not all(k in props for k in "xyz"):
        raise EvalInputError(f"{path}: PLY vertices have no x, y, z properties")
    return np.column_stack([props["x"], props["y"], props["z"]]).astype(np.float64)


# ---------------------------------------------------------------------------------------- clouds
def is_bag(path: Path) -> bool:
    return path.suffix.lower() == ".mcap" or (path.is_dir() and (path / "metadata.yaml").exists()
                                              or (path.is_dir() and any(path.glob("*.mcap"))))


def read_cloud(path: str | Path, topic: str = "/points") -> Cloud:
    """A point cloud from LAS/LAZ, PLY (vertices; faces ignored) or a processed bag's ``topic``."""
    path = Path(path)
    if not path.exists():
        raise EvalInputError(f"{path}: no such file or bag")
    if is_bag(path):
        return _read_bag_cloud(path, topic)
    ext = path.suffix.lower()
    if ext in (".las", ".laz"):
        return _read_las(path)
    if ext == ".ply":
        props, _ = read_ply(path)
        xyz = _xyz(props, path)
        fields = {k: np.asarray(v) for k, v in props.items() if k not in ("x", "y", "z")}
        return Cloud(xyz, fields, str(path))
    raise EvalInputError(f"{path}: unknown cloud format {ext!r} (LAS, LAZ, PLY or a bag)")


def _read_las(path: Path) -> Cloud:
    import laspy
    try:
        las = laspy.read(path)
    except laspy.errors.LaspyException as exc:
        msg = str(exc)
        if path.suffix.lower() == ".laz" and "backend" in msg.lower():
            raise EvalInputError(f"{path}: LAZ needs a decompressor: pip install lazrs") from None
        raise EvalInputError(f"{path}: not a readable LAS file ({msg})") from None
    except (OSError, ValueError) as exc:
        raise EvalInputError(f"{path}: not a readable LAS file ({exc})") from None
    xyz = np.column_stack([np.asarray(las.x), np.asarray(las.y), np.asarray(las.z)]).astype(np.float64)
    fields: dict[str, np.ndarray] = {}
    names = list(las.point_format.dimension_names)
    for name in names:
        if name in ("X", "Y", "Z"):
            continue
        if name in ("intensity", "gps_time", "scan_angle", "scan_angle_rank", "return_number",
                    "classification", "point_source_id") or name in las.point_format.extra_dimension_names:
            fields[name] = np.asarray(las[name])
    return Cloud(xyz, fields, str(path), las)


def _read_bag_cloud(path: Path, topic: str) -> Cloud:
    from mls.bags import open_bag
    from mls.messages import cloud_to_array
    parts = []
    with open_bag(path) as bag:
        if topic not in bag.topics:
            raise EvalInputError(f"{path}: bag has no topic {topic} (has {', '.join(sorted(bag.topics)) or 'none'})")
        for _, _, msg in bag.messages([topic]):
            a = cloud_to_array(msg)
            if len(a):
                parts.append(np.array(a))
    if not parts:
        raise EvalInputError(f"{path}: topic {topic} holds no points")
    names = parts[0].dtype.names
    xyz = np.concatenate([np.column_stack([p["x"], p["y"], p["z"]]).astype(np.float64) for p in parts])
    fields = {n: np.concatenate([p[n] for p in parts]) for n in names if n not in ("x", "y", "z")}
    return Cloud(xyz, fields, str(path))


def write_las_with_distance(cloud: Cloud, distance_m: np.ndarray, path: str | Path,
                            name: str = CC_SF_NAME) -> None:
    """The input LAS with the distance added as a float64 extra dimension (CloudCompare shows it
    as a scalar field). NaN marks points without a reference. (Adds the dimension to cloud.las.)"""
    import laspy
    las = cloud.las
    if name not in las.point_format.extra_dimension_names:
        las.add_extra_dim(laspy.ExtraBytesParams(name=name, type=np.float64, description="signed C2M distance m"))
    las[name] = np.asarray(distance_m, np.float64)
    las.write(str(path))


def write_cloud_with_distance(cloud: Cloud, distance_m: np.ndarray, out_dir: Path) -> Path:
    """Write the cloud with the distance scalar field: LAS in -> LAS out (extra dimension
    ``C2M_signed_distances``), else binary PLY with ``scalar_C2M_signed_distances`` (the name
    CloudCompare itself uses, so it loads as a scalar field). Returns the written path."""
    if cloud.las is not None:
        p = out_dir / "cloud_c2m.las"
        write_las_with_distance(cloud, distance_m, p)
        return p
    p = out_dir / "cloud_c2m.ply"
    fields = {}
    for k, v in cloud.fields.items():
        v = np.asarray(v)
        if v.ndim == 1 and v.dtype.kind in "fiub" and len(v) == len(cloud.xyz):
            fields[k if k.startswith("scalar_") else "scalar_" + k] = v
    fields["scalar_" + CC_SF_NAME] = np.asarray(distance_m, np.float32)   # float, as CloudCompare writes it
    write_ply(p, cloud.xyz, fields)
    return p
