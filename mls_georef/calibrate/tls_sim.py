"""Simulated TLS survey of the reference planes of a simulated scene (``mls calibrate simulate-tls``).

From a simulated bag (its ``mls.scene`` metadata) or a scenario YAML: every ``targets`` entry of the
scene (0.6 m x 0.9 m planar targets) is sampled on a grid of ``spacing_m`` inside its edges shrunk
by ``margin_m``, observed from one georeferenced TLS station (position [m, map ENU], yaw [deg];
the TLS is levelled) as polar observations (slope distance se [m], zenith angle ze [deg],
horizontal angle re [deg]: p = X_t + R_t·se·(sin ze cos re, sin ze sin re, cos ze)) with white
noise of the TLS σ, and written as PLANES.yaml + one CSV per plane (format: bags.py). Targets whose
face points away from the TLS are skipped (named); occlusions are not modelled.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np
import yaml

from mls import contract
from mls.errors import MlsError
from mls.frames import rotation_from_rpy
from mls_georef.calibrate.observations import cart_to_polar
from mls_georef.calibrate.survey import write_csv

#: The paper's TLS σ (Table 1): se [m], ze [deg], re [deg].
PAPER_TLS_SIGMA = (0.0011, 0.0032, 0.0051)


class TlsSimError(MlsError):
    """The scene has no targets, or the source is not a simulated bag / scenario."""


def scene_targets(source: str | Path) -> list[dict]:
    """The validated ``targets`` of a simulated bag's scene (or of a scenario YAML)."""
    from mls_sim.scene import Scene
    p = Path(source)
    if p.is_file() and p.suffix in (".yaml", ".yml"):
        from mls_sim.scenario import load_scenario
        scene = load_scenario(p).scene
    else:
        from mls.bags import open_bag
        with open_bag(p) as bag:
            txt = bag.custom_data.get(contract.META_SCENE)
        if not txt:
            raise TlsSimError(f"{p}: no {contract.META_SCENE} metadata (not a simulated bag)")
        scene = Scene.from_dict(yaml.safe_load(txt), f"{p}: {contract.META_SCENE}")
    targets = scene.spec.get("targets") or []
    if not targets:
        raise TlsSimError(f"{source}: the scene has no targets")
    return targets


def _target_frame(t: dict):
    from mls_sim.scene import _target_vertices
    v = _target_vertices(t["centre_m"], t["normal"], t["rotation_deg"], t["width_m"], t["height_m"])
    c = v.mean(0)
    u = (v[1] - v[0]) / np.linalg.norm(v[1] - v[0])
    w = (v[3] - v[0]) / np.linalg.norm(v[3] - v[0])
    return c, u, w, t["width_m"], t["height_m"], np.cross(u, w)


def write_tls_planes(source: str | Path, out_dir: str | Path, *, position_m=(0.0, 0.0, 1.6), yaw_deg: float = 0.0,
                     spacing_m: float = 0.05, margin_m: float = 0.02, sigma=PAPER_TLS_SIGMA,
                     seed: int = 1) -> Path:
    """Write OUT/planes.yaml and OUT/planes/<target>.csv; returns the path of planes.yaml."""
    targets = scene_targets(source)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    rng = np.random.default_rng(seed)
    pos = np.asarray(position_m, float)
    rot = rotation_from_rpy(0.0, 0.0, np.radians(yaw_deg)).as_matrix()
    s_se, s_ze, s_re = float(sigma[0]), np.radians(sigma[1]), np.radians(sigma[2])
    planes, skipped = [], []
    for i, t in enumerate(targets):
        name = t.get("name") or f"target{i}"
        c, u, w, wid, hei, n = _target_frame(t)
        if n @ (pos - c) <= 1e-6 * np.linalg.norm(pos - c):     # n: the face the scanner sees
            skipped.append(name)
            continue
        hw, hh = wid / 2 - margin_m, hei / 2 - margin_m
        gu, gw = np.meshgrid(np.arange(-hw, hw + 1e-9, spacing_m), np.arange(-hh, hh + 1e-9, spacing_m))
        pts = c + gu.reshape(-1, 1) * u + gw.reshape(-1, 1) * w
        se, ze, re = cart_to_polar((pts - pos) @ rot)
        se = se + rng.normal(0, s_se, se.size)
        ze = ze + rng.normal(0, s_ze, ze.size)
        re = re + rng.normal(0, s_re, re.size)
        write_csv(out / "planes" / f"{name}.csv", {"se_m": se, "ze_deg": np.degrees(ze), "re_deg": np.degrees(re)},
                  "%.10g")
        planes.append({"name": name, "tls_station": "TLS1", "tls_polar": f"planes/{name}.csv"})
    if not planes:
        raise TlsSimError(f"{source}: no target faces the TLS at {list(pos)} (skipped: {', '.join(skipped)})")
    doc = {"mls_reference_planes": {
        "version": 1,
        "sigma": {"tls_se_m": s_se, "tls_ze_deg": float(sigma[1]), "tls_re_deg": float(sigma[2])},
        "tls_stations": [{"name": "TLS1", "position_m": [float(v) for v in pos], "rpy_deg": [0.0, 0.0, float(yaw_deg)]}],
        "planes": planes}}
    head = f"# simulated TLS survey of the targets of {source} (mls calibrate simulate-tls)\n"
    if skipped:
        head += f"# skipped (face away from the TLS): {', '.join(skipped)}\n"
    path = out / "planes.yaml"
    path.write_text(head + yaml.safe_dump(doc, sort_keys=False, default_flow_style=None), encoding="utf-8")
    return path
