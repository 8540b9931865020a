"""The contract's calibration YAML (docs/interfaces.md "Calibration YAML"): load, validate, dump.

The file holds the lever arm Δ of the laser origin in base_link [m], the boresight angles
α, β, γ [deg] with R_s^b = Rz(γ)·Ry(β)·Rx(α), their 1-σ, and an optional 6x6 correlation matrix in
the order x, y, z, alpha, beta, gamma::

    mls_calibration:
      version: 1
      lever_arm_m:   {x: 0.2563, y: -0.0957, z: -0.0653}
      boresight_deg: {alpha: 89.53, beta: -0.63, gamma: 119.49}
      sigma:         {x_m: 0.0043, y_m: 0.0039, z_m: 0.0041, alpha_deg: 0.089, beta_deg: 0.055, gamma_deg: 0.113}
      correlation:   null

An unknown key, a missing key, a wrong unit suffix, a non-finite number or a malformed correlation
matrix is a :class:`CalibrationError` naming the file and the key.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from mls.frames import boresight_matrix
from mls.schema import Field, SchemaError, load_yaml, parse_yaml, validate

#: Order of the six calibration parameters (covariance rows/columns).
PARAMETERS = ("x", "y", "z", "alpha", "beta", "gamma")

_XYZ = {k: Field("float") for k in ("x", "y", "z")}
_ABG = {k: Field("float") for k in ("alpha", "beta", "gamma")}
_SIGMA = {**{f"{k}_m": Field("float", min=0.0) for k in ("x", "y", "z")},
          **{f"{k}_deg": Field("float", min=0.0) for k in ("alpha", "beta", "gamma")}}
CALIBRATION_SCHEMA: dict = {
    "mls_calibration": {
        "version": Field("int", min=1, max=1, doc="schema version (1)"),
        "lever_arm_m": _XYZ,
        "boresight_deg": _ABG,
        "sigma": _SIGMA,
        "correlation": Field("any", default=None, nullable=True,
                             doc="6x6 list, order x, y, z, alpha, beta, gamma, or null"),
    }
}


class CalibrationError(SchemaError):
    """A calibration YAML is missing, malformed, or does not match the contract's schema."""


@dataclass(frozen=True)
class Calibration:
    """Extrinsic calibration of the laser in base_link.

    lever_arm_m: Δ (3,) [m], laser origin in base_link. boresight_deg: (α, β, γ) [deg].
    sigma_lever_m (3,) [m], sigma_boresight_deg (3,) [deg]: 1-σ. correlation: (6, 6) or None
    (= identity), order x, y, z, alpha, beta, gamma.
    """

    lever_arm_m: np.ndarray
    boresight_deg: np.ndarray
    sigma_lever_m: np.ndarray = field(default_factory=lambda: np.zeros(3))
    sigma_boresight_deg: np.ndarray = field(default_factory=lambda: np.zeros(3))
    correlation: np.ndarray | None = None
    source: str = "<calibration>"

    def __post_init__(self) -> None:
        for name in ("lever_arm_m", "boresight_deg", "sigma_lever_m", "sigma_boresight_deg"):
            a = np.asarray(getattr(self, name), dtype=float).reshape(3)
            if not np.all(np.isfinite(a)):
                raise CalibrationError(f"{self.source}: '{name}' must be finite, got {a.tolist()}")
            object.__setattr__(self, name, a)
        if self.correlation is not None:
            object.__setattr__(self, "correlation", _check_correlation(self.correlation, self.source))
        r = boresight_matrix(*self.boresight_deg)
        r.setflags(write=False)
        object.__setattr__(self, "_R_sb", r)
        object.__setattr__(self, "_cache", {})   # derived constants (e.g. the uncertainty's)

    @property
    def R_sb(self) -> np.ndarray:
        """R_s^b = Rz(γ)·Ry(β)·Rx(α) (3, 3): laser axes -> base_link axes (read-only)."""
        return self._R_sb

    def laser_transform(self) -> tuple[np.ndarray, np.ndarray]:
        """The static transform base_link -> laser for /tf_static: (translation Δ [m], rotation
        quaternion xyzw of R_s^b), so that p_base_link = Δ + R_s^b · p_laser."""
        from scipy.spatial.transform import Rotation

        return self.lever_arm_m.copy(), Rotation.from_matrix(self.R_sb).as_quat()

    @property
    def sigma(self) -> np.ndarray:
        """(6,) 1-σ in SI units: [m, m, m, rad, rad, rad]."""
        return np.concatenate([self.sigma_lever_m, np.radians(self.sigma_boresight_deg)])

    @property
    def covariance(self) -> np.ndarray:
        """(6, 6) covariance of (Δx, Δy, Δz [m], α, β, γ [rad]) from sigma and correlation."""
        s = self.sigma
        corr = np.eye(6) if self.correlation is None else self.correlation
        return corr * np.outer(s, s)

    def with_values(self, lever_arm_m=None, boresight_deg=None) -> "Calibration":
        return Calibration(self.lever_arm_m if lever_arm_m is None else lever_arm_m,
                           self.boresight_deg if boresight_deg is None else boresight_deg,
                           self.sigma_lever_m, self.sigma_boresight_deg, self.correlation, self.source)


def _check_correlation(value: Any, source: str) -> np.ndarray:
    key = "mls_calibration.correlation"
    try:
        c = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise CalibrationError(f"{source}: '{key}': expected a 6x6 list of numbers or null") from None
    if c.shape != (6, 6):
        raise CalibrationError(f"{source}: '{key}': expected a 6x6 matrix (order {', '.join(PARAMETERS)}),"
                               f" got shape {c.shape}")
    if not np.all(np.isfinite(c)):
        raise CalibrationError(f"{source}: '{key}': must be finite numbers")
    if not np.allclose(c, c.T, atol=1e-9):
        raise CalibrationError(f"{source}: '{key}': must be symmetric")
    if not np.allclose(np.diag(c), 1.0, atol=1e-6):
        raise CalibrationError(f"{source}: '{key}': the diagonal must be 1")
    if np.any(np.abs(c) > 1.0 + 1e-9):
        raise CalibrationError(f"{source}: '{key}': entries must lie in [-1, 1]")
    if np.linalg.eigvalsh(c).min() < -1e-6:
        raise CalibrationError(f"{source}: '{key}': not positive semi-definite")
    return c


def calibration_from_doc(doc: Any, source: str = "<calibration>") -> Calibration:
    """Validate a parsed YAML document and build a :class:`Calibration`."""
    try:
        data = validate(doc, CALIBRATION_SCHEMA, source)["mls_calibration"]
    except SchemaError as exc:
        raise CalibrationError(str(exc)) from None
    la, bs, sg = data["lever_arm_m"], data["boresight_deg"], data["sigma"]
    corr = data["correlation"]
    if corr is not None:
        if isinstance(corr, list):
            for i, row in enumerate(corr):
                for j, v in enumerate(row if isinstance(row, list) else []):
                    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
                        raise CalibrationError(
                            f"{source}: 'mls_calibration.correlation[{i}][{j}]': must be a finite number, got {v!r}")
        corr = _check_correlation(corr, source)
    return Calibration(
        np.array([la["x"], la["y"], la["z"]]), np.array([bs["alpha"], bs["beta"], bs["gamma"]]),
        np.array([sg["x_m"], sg["y_m"], sg["z_m"]]),
        np.array([sg["alpha_deg"], sg["beta_deg"], sg["gamma_deg"]]), corr, source)


def parse_calibration(text: str, source: str = "<calibration>") -> Calibration:
    """Calibration from YAML text (e.g. a bag's ``mls.calibration`` metadata)."""
    try:
        doc = parse_yaml(text, source)
    except SchemaError as exc:
        raise CalibrationError(str(exc)) from None
    return calibration_from_doc(doc, source)


def load_calibration(path: str | Path) -> Calibration:
    """Load and validate a calibration YAML file."""
    try:
        doc = load_yaml(path)
    except SchemaError as exc:
        raise CalibrationError(str(exc)) from None
    return calibration_from_doc(doc, str(path))


def calibration_to_doc(cal: Calibration) -> dict:
    la, bs = cal.lever_arm_m, cal.boresight_deg
    sl, sb = cal.sigma_lever_m, cal.sigma_boresight_deg
    return {"mls_calibration": {
        "version": 1,
        "lever_arm_m": {"x": float(la[0]), "y": float(la[1]), "z": float(la[2])},
        "boresight_deg": {"alpha": float(bs[0]), "beta": float(bs[1]), "gamma": float(bs[2])},
        "sigma": {"x_m": float(sl[0]), "y_m": float(sl[1]), "z_m": float(sl[2]),
                  "alpha_deg": float(sb[0]), "beta_deg": float(sb[1]), "gamma_deg": float(sb[2])},
        "correlation": None if cal.correlation is None else [[float(v) for v in row] for row in cal.correlation],
    }}


def dump_calibration(cal: Calibration, path: str | Path | None = None, comment: str | None = None) -> str:
    """The calibration as the contract's YAML text (values, sigma, correlation); written to
    ``path`` when given. ``comment`` becomes leading ``#`` lines (e.g. how it was estimated)."""
    doc = calibration_to_doc(cal)
    m = doc["mls_calibration"]
    lines = [f"# {c}" for c in (comment.splitlines() if comment else [])]
    lines.append("mls_calibration:")
    lines.append("  version: 1")
    for key in ("lever_arm_m", "boresight_deg", "sigma"):
        inner = ", ".join(f"{k}: {v!r}" for k, v in m[key].items())
        lines.append(f"  {key}: {{{inner}}}")
    if m["correlation"] is None:
        lines.append("  correlation: null")
    else:
        lines.append("  correlation:   # order x, y, z, alpha, beta, gamma")
        for row in m["correlation"]:
            lines.append("    - [" + ", ".join(f"{v:.6f}" for v in row) + "]")
    text = "\n".join(lines) + "\n"
    assert yaml.safe_load(text) is not None
    if path is not None:
        try:
            Path(path).write_text(text, encoding="utf-8")
        except OSError as exc:
            raise CalibrationError(f"{path}: cannot write calibration ({exc.strerror})") from None
    return text


def default_calibration_path() -> Path:
    """config/calibration.yaml of the repository (the paper's Table 1)."""
    from mls.config import config_dir

    return config_dir() / "calibration.yaml"
