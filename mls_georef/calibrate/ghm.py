"""Gauss-Helmert adjustment of the plane-based extrinsic calibration (the paper's Section 3).

Unknowns x (in this order):
  1. the calibration: lever arm Δ = (Δx, Δy, Δz) [m] of the laser origin in base_link and the
     boresight angles (α, β, γ) [rad], R_s^b = Rz(γ)Ry(β)Rx(α);
  2. per reference plane j: unit normal n_j (3) and distance d_j [m], plane n_j·x = d_j (ENU),
     with the constraint n_jᵀn_j − 1 = 0;
  3. per station k: the base_link pose X_k [m, ENU] and (φ, θ, ψ)_k [rad], R_b^n = Rz(ψ)Ry(θ)Rx(φ).
     The station pose is an unknown *with pseudo-observations* (the averaged trajectory pose), so
     that every condition involves its own observations only and M = (B Q_ll Bᵀ)⁻¹ is diagonal
     (the station poses would otherwise couple all conditions of a station).

Conditions ψ(x, l) = 0 (one per observed point / pose component):
  g1  TLS point on its plane:  n_jᵀ (X_t + R_t · se·u(ze, re)) − d_j = 0, or n_jᵀ p − d_j = 0 for
      Cartesian points with a covariance;
  g2  laser point on its plane, through the georeferencing equation in the field's ENU frame
      (R_n^e left out, see observations.py):
      n_jᵀ (X_k + R_b^n(φ,θ,ψ)_k (Δ + R_s^b(α,β,γ)·(d cos a, d sin a, 0))) − d_j = 0;
  g3  pose pseudo-observation: x_pose − l_pose = 0.

Iteration (strict GHM, Lenzmann & Lenzmann 2004): linearise at x⁰ and l⁰ = l + v⁰ with the
misclosure referred to the ORIGINAL observations, w = ψ(x⁰, l⁰) + B(l − l⁰); solve the bordered
normal equations [[AᵀMA, Cᵀ], [C, 0]] [Δx; k_c] = [−AᵀMw; −γ(x⁰)]; k = −M(AΔx + w);
v = Q_ll Bᵀ k. All per-condition work is vectorised over chunks of conditions that share their
parameter columns (one station and plane), so the normal matrix is accumulated with small dense
products and millions of returns stream through in blocks.

Statistics: Q_xx (upper-left block of the bordered inverse), (Q_kk)_kk = M_k − M_k² a_kᵀQ_xx a_k,
partial redundancies r_i = (Q_ll b_k)_i b_ki (Q_kk)_kk (Σ r_i = b − u + c), Baarda's normalised
residuals |v_i| / √(q_vv,ii), the global test of σ̂0² = vᵀPv / f.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import scipy.linalg
from scipy import stats as _stats

from mls.errors import MlsError
from mls_georef.calibrate.observations import CALIB_NAMES, CalibrationProblem, polar_unit

#: Normalised-residual threshold (two-sided α = 0.1 %) for outlier flags.
OUTLIER_THRESHOLD = 3.29


class DegenerateGeometryError(MlsError):
    """The field/station geometry does not determine some parameters; the message names them."""


class AdjustmentError(MlsError):
    """The adjustment did not converge or produced non-finite numbers."""


# --------------------------------------------------------------------------------------------
# rotations and their derivatives
_KX = np.array([[0, 0, 0], [0, 0, -1], [0, 1, 0]], float)
_KY = np.array([[0, 0, 1], [0, 0, 0], [-1, 0, 0]], float)
_KZ = np.array([[0, -1, 0], [1, 0, 0], [0, 0, 0]], float)


def _r3(a: float, axis: int) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    if axis == 0:
        return np.array([[1, 0, 0], [0, c, -s], [0, s, c]])
    if axis == 1:
        return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])


def rot_xyz(a: float, b: float, c: float) -> tuple[np.ndarray, np.ndarray]:
    """R = Rz(c)Ry(b)Rx(a) and its derivatives (3, 3, 3) with respect to a, b, c."""
    rx, ry, rz = _r3(a, 0), _r3(b, 1), _r3(c, 2)
    r = rz @ ry @ rx
    d = np.stack([r @ _KX, rz @ ry @ _KY @ rx, _KZ @ r])
    return r, d


def _context(x: np.ndarray, lay: "Layout") -> dict:
    """Rotations (and derivatives) of the boresight and of every station at x."""
    return {"rs": rot_xyz(*x[3:6]),
            "rb": [rot_xyz(*x[lay.pose_cols(k)[3:6]]) for k in range(lay.n_stations)]}


def _wrap(a):
    return (np.asarray(a) + np.pi) % (2 * np.pi) - np.pi


# --------------------------------------------------------------------------------------------
@dataclass
class Layout:
    """Column layout of the unknowns."""

    n_planes: int
    n_stations: int
    plane_names: list[str]
    station_names: list[str]

    @property
    def u(self) -> int:
        return 6 + 4 * self.n_planes + 6 * self.n_stations

    def plane_cols(self, j: int) -> np.ndarray:
        return 6 + 4 * j + np.arange(4)

    def pose_cols(self, k: int) -> np.ndarray:
        return 6 + 4 * self.n_planes + 6 * k + np.arange(6)

    @property
    def names(self) -> list[str]:
        out = list(CALIB_NAMES)
        for p in self.plane_names:
            out += [f"{p}.nx", f"{p}.ny", f"{p}.nz", f"{p}.d"]
        for s in self.station_names:
            out += [f"{s}.x", f"{s}.y", f"{s}.z", f"{s}.roll", f"{s}.pitch", f"{s}.yaw"]
        return out


@dataclass
class _Lin:
    """Linearisation of one chunk of conditions sharing the columns ``cols``."""

    A: np.ndarray     # (n, m)
    w: np.ndarray     # (n,)
    B: np.ndarray     # (n, o) ∂ψ/∂l
    Bq: np.ndarray    # (n, o) Q_ll bᵀ (row k: Q_l,k b_k)
    M: np.ndarray     # (n,)  1 / (b Q bᵀ)


class _Block:
    """A set of conditions with o observations each. ``l``: original observations (n, o);
    ``l0``: current linearisation point; ``groups``: group of each observation column."""

    groups: tuple[str, ...]
    kind: str

    def __init__(self, l: np.ndarray, sigma: np.ndarray) -> None:
        self.l = np.ascontiguousarray(l, float)
        self.l0 = self.l.copy()
        self.sigma = np.ascontiguousarray(sigma, float)
        self.chunk_list: list[tuple[slice, np.ndarray, tuple]] = []

    @property
    def n(self) -> int:
        return self.l.shape[0]

    def q(self, rows: slice, factors: dict[str, float]) -> np.ndarray:
        f = np.array([factors.get(g, 1.0) for g in self.groups])
        return self.sigma[rows] ** 2 * f

    def linearize(self, x: np.ndarray, chunk, factors) -> _Lin:  # pragma: no cover - abstract
        raise NotImplementedError

    def residual_fix(self, v: np.ndarray) -> np.ndarray:
        return v


def _segments(keys: np.ndarray, max_rows: int):
    """Contiguous runs of equal keys (keys sorted), split at ``max_rows``."""
    if keys.size == 0:
        return []
    cuts = np.flatnonzero(np.diff(keys)) + 1
    starts = np.concatenate([[0], cuts])
    ends = np.concatenate([cuts, [keys.size]])
    out = []
    for s, e in zip(starts, ends):
        for b in range(s, e, max_rows):
            out.append((b, min(e, b + max_rows)))
    return out


class LaserBlock(_Block):
    """g2: laser returns (d, a) on plane j from station k."""

    groups = ("laser_d", "laser_a")
    kind = "laser"

    def __init__(self, prob: CalibrationProblem, lay: Layout, max_rows: int) -> None:
        las = prob.laser
        key = las.station * max(lay.n_planes, 1) + las.plane
        self.order = np.argsort(key, kind="stable")
        super().__init__(np.stack([las.d, las.a], 1)[self.order],
                         np.stack([las.sigma_d, las.sigma_a], 1)[self.order])
        self.station = las.station[self.order]
        self.plane = las.plane[self.order]
        self.lay = lay
        for s, e in _segments(key[self.order], max_rows):
            k, j = int(self.station[s]), int(self.plane[s])
            cols = np.concatenate([np.arange(6), lay.plane_cols(j), lay.pose_cols(k)])
            self.chunk_list.append((slice(s, e), cols, (k, j)))

    def linearize(self, x, chunk, factors, ctx=None) -> _Lin:
        rows, cols, (k, j) = chunk
        lay = self.lay
        ctx = ctx if ctx is not None else _context(x, lay)
        delta = x[0:3]
        rs, drs = ctx["rs"]
        pc = lay.plane_cols(j)
        nrm, dj = x[pc[:3]], x[pc[3]]
        qc = lay.pose_cols(k)
        xk = x[qc[:3]]
        rb, drb = ctx["rb"][k]
        d0, a0 = self.l0[rows, 0], self.l0[rows, 1]
        ca, sa = np.cos(a0), np.sin(a0)
        xs = np.stack([d0 * ca, d0 * sa, np.zeros_like(d0)], 1)
        y = xs @ rs.T
        z = delta + y
        p = xk + z @ rb.T
        m = rb.T @ nrm                         # plane normal in base_link
        g = p @ nrm - dj
        n = d0.size
        A = np.empty((n, 16))
        A[:, 0:3] = m
        for i in range(3):
            A[:, 3 + i] = xs @ (drs[i].T @ m)
        A[:, 6:9] = p
        A[:, 9] = -1.0
        A[:, 10:13] = nrm
        for i in range(3):
            A[:, 13 + i] = z @ (drb[i].T @ nrm)
        ms = rs.T @ m                          # plane normal in the laser frame
        B = np.empty((n, 2))
        B[:, 0] = ca * ms[0] + sa * ms[1]
        B[:, 1] = d0 * (-sa * ms[0] + ca * ms[1])
        q = self.q(rows, factors)
        Bq = B * q
        w = g + np.sum(B * (self.l[rows] - self.l0[rows]), 1)
        return _Lin(A, w, B, Bq, 1.0 / np.sum(B * Bq, 1))


class TlsPolarBlock(_Block):
    """g1 with polar TLS observations (se, ze, re) from a fixed georeferenced TLS station."""

    groups = ("tls_se", "tls_ze", "tls_re")
    kind = "tls_polar"

    def __init__(self, prob: CalibrationProblem, lay: Layout, max_rows: int) -> None:
        t = prob.tls_polar
        key = t.plane * (t.tls_station.max() + 1 if t.n else 1) + t.tls_station
        self.order = np.argsort(key, kind="stable")
        super().__init__(np.stack([t.se, t.ze, t.re], 1)[self.order],
                         np.stack([t.sigma_se, t.sigma_ze, t.sigma_re], 1)[self.order])
        self.plane = t.plane[self.order]
        self.station = t.tls_station[self.order]
        self.pos, self.rot = t.tls_position, t.tls_rotation
        self.lay = lay
        for s, e in _segments(key[self.order], max_rows):
            j, ts = int(self.plane[s]), int(self.station[s])
            self.chunk_list.append((slice(s, e), lay.plane_cols(j), (j, ts)))

    def linearize(self, x, chunk, factors, ctx=None) -> _Lin:
        rows, cols, (j, ts) = chunk
        nrm, dj = x[cols[:3]], x[cols[3]]
        se, ze, re = self.l0[rows, 0], self.l0[rows, 1], self.l0[rows, 2]
        u = polar_unit(ze, re)
        p = self.pos[ts] + (u * se[:, None]) @ self.rot[ts].T
        mt = self.rot[ts].T @ nrm
        sz, cz, sr, cr = np.sin(ze), np.cos(ze), np.sin(re), np.cos(re)
        B = np.empty((se.size, 3))
        B[:, 0] = u @ mt
        B[:, 1] = se * (cz * cr * mt[0] + cz * sr * mt[1] - sz * mt[2])
        B[:, 2] = se * (-sz * sr * mt[0] + sz * cr * mt[1])
        A = np.empty((se.size, 4))
        A[:, 0:3] = p
        A[:, 3] = -1.0
        q = self.q(rows, factors)
        Bq = B * q
        w = p @ nrm - dj + np.sum(B * (self.l[rows] - self.l0[rows]), 1)
        return _Lin(A, w, B, Bq, 1.0 / np.sum(B * Bq, 1))


class TlsCartesianBlock(_Block):
    """g1 with Cartesian points p (3) and a full 3x3 covariance per point (group tls_xyz)."""

    groups = ("tls_xyz", "tls_xyz", "tls_xyz")
    kind = "tls_cart"

    def __init__(self, prob: CalibrationProblem, lay: Layout, max_rows: int) -> None:
        t = prob.tls_cart
        self.order = np.argsort(t.plane, kind="stable")
        cov = t.cov[self.order]
        super().__init__(t.xyz[self.order], np.sqrt(np.einsum("nii->ni", cov)))
        self.cov = cov
        self.plane = t.plane[self.order]
        self.lay = lay
        for s, e in _segments(self.plane, max_rows):
            j = int(self.plane[s])
            self.chunk_list.append((slice(s, e), lay.plane_cols(j), (j,)))

    def linearize(self, x, chunk, factors, ctx=None) -> _Lin:
        rows, cols, (j,) = chunk
        nrm, dj = x[cols[:3]], x[cols[3]]
        p = self.l0[rows]
        A = np.empty((p.shape[0], 4))
        A[:, 0:3] = p
        A[:, 3] = -1.0
        B = np.broadcast_to(nrm, p.shape).copy()
        Bq = (self.cov[rows] @ nrm) * factors.get("tls_xyz", 1.0)
        w = p @ nrm - dj + np.sum(B * (self.l[rows] - self.l0[rows]), 1)
        return _Lin(A, w, B, Bq, 1.0 / np.sum(B * Bq, 1))


class PoseBlock(_Block):
    """g3: the pose pseudo-observations, one condition per pose component."""

    kind = "pose"

    def __init__(self, prob: CalibrationProblem, lay: Layout) -> None:
        ps = prob.poses
        l = np.concatenate([ps.xyz, ps.rpy], 1).reshape(-1, 1)
        sig = np.concatenate([ps.sigma_xyz, ps.sigma_rpy], 1).reshape(-1, 1)
        super().__init__(l, sig)
        self.lay = lay
        att = ("pose_att",) * 3 if prob.tie_yaw else ("pose_rp", "pose_rp", "pose_yaw")
        self.row_groups = np.array((("pose_xyz",) * 3 + att) * ps.n)
        self.is_angle = np.tile([False] * 3 + [True] * 3, ps.n)
        for k in range(ps.n):
            self.chunk_list.append((slice(6 * k, 6 * k + 6), lay.pose_cols(k), (k,)))

    @property
    def groups(self):  # one column; group per row
        return ("pose",)

    def q(self, rows, factors):
        f = np.array([factors.get(g, 1.0) for g in self.row_groups[rows]])
        return self.sigma[rows] ** 2 * f[:, None]

    def linearize(self, x, chunk, factors, ctx=None) -> _Lin:
        rows, cols, _ = chunk
        diff = x[cols] - self.l[rows, 0]
        ang = self.is_angle[rows]
        diff[ang] = _wrap(diff[ang])
        A = np.eye(6)
        B = -np.ones((6, 1))
        q = self.q(rows, factors)
        Bq = B * q
        return _Lin(A, diff, B, Bq, 1.0 / q[:, 0])


# --------------------------------------------------------------------------------------------
@dataclass
class GroupStats:
    """Per observation group: count, redundancy r_j = Σ r_i, vᵀPv (Ω_j), variance factor used."""

    name: str
    n_obs: int
    redundancy: float
    omega: float
    factor: float
    n_outliers: int
    max_nres: float

    @property
    def sigma2_ratio(self) -> float:
        """Förstner's estimate σ̂_j²/σ_j² = Ω_j / r_j (NaN when r_j ≈ 0)."""
        return self.omega / self.redundancy if self.redundancy > 1e-9 else float("nan")


@dataclass
class ObsStats:
    """Per-observation statistics of one block, in the caller's original row order."""

    kind: str
    columns: tuple[str, ...]
    v: np.ndarray          # (n, o) residuals v̂ = l̂ − l
    r: np.ndarray          # (n, o) partial redundancies
    nres: np.ndarray       # (n, o) Baarda's normalised residuals (a-priori σ0 = 1)
    groups: np.ndarray     # group name per entry, broadcastable to (n, o)


@dataclass
class AdjustmentResult:
    """Outcome of :func:`adjust`. Units: m and rad. ``Qxx`` is the cofactor matrix (a-priori
    σ0 = 1); ``cov_calib`` = σ̂0²·Q_xx[:6, :6] (a-posteriori, the real-data estimate)."""

    x: np.ndarray
    names: list[str]
    Qxx: np.ndarray
    omega: float
    redundancy: int
    iterations: int
    max_misclosure: float
    groups: dict[str, GroupStats]
    obs: dict[str, ObsStats]
    points_per_plane_station: np.ndarray     # (P, S) laser returns used
    tls_points_per_plane: np.ndarray         # (P,)
    factors: dict[str, float]
    warnings: list[str] = field(default_factory=list)
    layout: Layout | None = None
    sensitivity: np.ndarray | None = None    # (P, 6) share of each plane in N_pp of the calibration
    design: dict | None = None               # dense A, M, group parts D of B Q Bᵀ, k (small problems)
    l0: dict | None = None                   # adjusted observations per block (internal order), for restarts

    @property
    def sigma0_sq(self) -> float:
        return self.omega / self.redundancy if self.redundancy > 0 else float("nan")

    @property
    def calib(self) -> np.ndarray:
        return self.x[:6].copy()

    def cov_calib(self, aposteriori: bool = True) -> np.ndarray:
        s = self.sigma0_sq if aposteriori else 1.0
        return s * self.Qxx[:6, :6]

    def sigma_calib(self, aposteriori: bool = True) -> np.ndarray:
        return np.sqrt(np.diag(self.cov_calib(aposteriori)))

    def correlation(self, n: int = 6) -> np.ndarray:
        q = self.Qxx[:n, :n]
        s = np.sqrt(np.diag(q))
        return q / np.outer(s, s)

    def global_test(self, alpha: float = 0.05) -> dict:
        """χ² test of σ̂0² against the a-priori σ0² = 1: T = Ω ~ χ²(f)."""
        f = self.redundancy
        lo, hi = _stats.chi2.ppf([alpha / 2, 1 - alpha / 2], f)
        return {"sigma0_sq": self.sigma0_sq, "T": self.omega, "f": f, "lower": float(lo),
                "upper": float(hi), "accepted": bool(lo <= self.omega <= hi),
                "p_value": float(2 * min(_stats.chi2.cdf(self.omega, f), _stats.chi2.sf(self.omega, f)))}

    @property
    def sum_partial_redundancies(self) -> float:
        return float(sum(g.redundancy for g in self.groups.values()))


# --------------------------------------------------------------------------------------------
def _blocks(prob: CalibrationProblem, lay: Layout, max_rows: int) -> list[_Block]:
    out: list[_Block] = [LaserBlock(prob, lay, max_rows)]
    if prob.tls_polar is not None and prob.tls_polar.n:
        out.append(TlsPolarBlock(prob, lay, max_rows))
    if prob.tls_cart is not None and prob.tls_cart.n:
        out.append(TlsCartesianBlock(prob, lay, max_rows))
    out.append(PoseBlock(prob, lay))
    return out


def _constraints(x: np.ndarray, lay: Layout) -> tuple[np.ndarray, np.ndarray]:
    C = np.zeros((lay.n_planes, lay.u))
    wc = np.zeros(lay.n_planes)
    for j in range(lay.n_planes):
        c = lay.plane_cols(j)[:3]
        C[j, c] = 2 * x[c]
        wc[j] = x[c] @ x[c] - 1.0
    return C, wc


def precheck(prob: CalibrationProblem, min_points: int = 3) -> None:
    """Geometry checks before the solve; raise :class:`DegenerateGeometryError` naming the cause."""
    s_used = np.unique(prob.laser.station) if prob.laser.n else np.array([], int)
    names = prob.poses.names
    if s_used.size < 2:
        which = ", ".join(names[i] for i in s_used) or "none"
        raise DegenerateGeometryError(
            f"only one station with laser returns ({which}): the lever arms dx, dy, dz and the "
            "boresight angles alpha, beta, gamma cannot be separated from that station's pose "
            "(its whole pose error would pass into them, pose redundancy 0); scan from >= 2 "
            "stations with different attitudes")
    unused = [names[k] for k in range(prob.n_stations) if k not in set(s_used.tolist())]
    if unused:
        raise DegenerateGeometryError(
            f"stations {', '.join(unused)} have no laser returns on any plane: their poses are "
            "not determinable from the field; drop them")
    counts = np.zeros(prob.n_planes, int)
    np.add.at(counts, prob.laser.plane, 1)
    for t in (prob.tls_polar, prob.tls_cart):
        if t is not None and t.n:
            np.add.at(counts, t.plane, 1)
    bad = [prob.plane_names[j] for j in range(prob.n_planes) if counts[j] < min_points]
    if bad:
        raise DegenerateGeometryError(
            f"too few points on plane(s) {', '.join(bad)} (< {min_points} TLS + laser points): "
            f"their normal and distance (e.g. {bad[0]}.nx, {bad[0]}.d) are not determinable; "
            "drop the plane or add points")


def _rank_check(N: np.ndarray, C: np.ndarray, lay: Layout, prob: CalibrationProblem,
                tol: float = 1e-14) -> list[str]:
    """Rank/condition analysis of the normal matrix restricted to the constraint manifold.
    Raises a named error for a rank deficiency; returns warnings for weak directions."""
    names = lay.names
    Z = scipy.linalg.null_space(C) if C.shape[0] else np.eye(lay.u)
    Nz = Z.T @ N @ Z
    dz = np.sqrt(np.clip(np.diag(Nz), 0, None))
    scale = np.where(dz > 0, dz, 1.0)
    S = Nz / np.outer(scale, scale)
    lam, vec = np.linalg.eigh(S)
    lmax = max(lam[-1], 1e-300)
    bad = np.flatnonzero(lam < tol * lmax)
    if dz.min() <= 0 or bad.size:
        described = []
        for b in bad[:3] if bad.size else [int(np.argmin(lam))]:
            dirx = Z @ (vec[:, b] / scale)
            wgt = np.abs(dirx) * np.sqrt(np.clip(np.diag(N), 1e-300, None))
            wgt /= wgt.max()
            top = [names[i] for i in np.argsort(-wgt) if wgt[i] > 0.25][:8]
            described.append("{" + ", ".join(top) + "}")
        why = _why_degenerate(prob)
        raise DegenerateGeometryError(
            f"rank-deficient normal matrix ({max(bad.size, 1)} null direction(s)): not determinable "
            f"are the combinations of {'; '.join(described)}{why}")
    warn = []
    for b in np.flatnonzero(lam < 1e-9 * lmax)[:3]:
        dirx = Z @ (vec[:, b] / scale)
        wgt = np.abs(dirx) * np.sqrt(np.clip(np.diag(N), 1e-300, None))
        wgt /= wgt.max()
        top = [names[i] for i in np.argsort(-wgt) if wgt[i] > 0.25][:6]
        warn.append(f"weakly determined (scaled eigenvalue {lam[b] / lmax:.1e}): {', '.join(top)}")
    return warn


def _why_degenerate(prob: CalibrationProblem) -> str:
    n = prob.planes_n0 / np.linalg.norm(prob.planes_n0, axis=1, keepdims=True)
    if n.shape[0] and np.all(np.abs(n @ n.T) > 0.995):
        return (" — all reference planes are parallel: the laser points only fix the scanner's "
                "offset along their common normal and its tilt, translations parallel to the planes "
                "and the rotation about their normal are not observed")
    rpy = prob.poses.rpy
    if np.ptp(rpy[:, 0]) < 1e-3 and np.ptp(rpy[:, 1]) < 1e-3 and np.ptp(_wrap(rpy[:, 2] - rpy[0, 2])) < 1e-3:
        return " — all stations have the same attitude, so the calibration cannot be separated from it"
    return ""


def _accumulate(blocks, x, factors, u):
    N = np.zeros((u, u))
    nv = np.zeros(u)
    ctx = _context(x, blocks[0].lay)
    for blk in blocks:
        for ch in blk.chunk_list:
            lin = blk.linearize(x, ch, factors, ctx)
            cols = ch[1]
            AM = lin.A * lin.M[:, None]
            N[np.ix_(cols, cols)] += AM.T @ lin.A
            nv[cols] += AM.T @ lin.w
    return N, nv


def _bordered(N: np.ndarray, C: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The bordered matrix [[N, Cᵀ], [C, 0]] symmetrically equilibrated: (S K S, S)."""
    u, c = N.shape[0], C.shape[0]
    dn = np.sqrt(np.abs(np.diag(N)))
    sx = 1.0 / np.where(dn > 0, dn, 1.0)
    Cs = C * sx
    nc = np.linalg.norm(Cs, axis=1) if c else np.zeros(0)
    sc = 1.0 / np.where(nc > 0, nc, 1.0)
    s = np.concatenate([sx, sc])
    K = np.zeros((u + c, u + c))
    K[:u, :u] = N * np.outer(sx, sx)
    K[:u, u:] = (Cs * sc[:, None]).T
    K[u:, :u] = Cs * sc[:, None]
    return K, s


def _solve_bordered(N, C, rhs_n, rhs_c):
    u = N.shape[0]
    K, s = _bordered(N, C)
    sol = scipy.linalg.solve(K, s * np.concatenate([rhs_n, rhs_c]), assume_a="sym")
    return (s * sol)[:u], K


def initial_x(prob: CalibrationProblem) -> np.ndarray:
    x = [prob.calib0]
    for j in range(prob.n_planes):
        nn = np.linalg.norm(prob.planes_n0[j])
        x.append(np.concatenate([prob.planes_n0[j] / nn, [prob.planes_d0[j] / nn]]))
    x.append(np.concatenate([prob.poses.xyz, prob.poses.rpy], 1).ravel())
    return np.concatenate(x)


def adjust(prob: CalibrationProblem, factors: dict[str, float] | None = None, *,
           max_iter: int = 30, tol: float = 1e-8, max_rows: int = 262144,
           x_start: np.ndarray | None = None, l0_start: dict | None = None,
           check: bool = True, statistics: bool = True, design: bool = False,
           rel_tol: float = 1e-3, reuse_rows: int = 2_000_000) -> AdjustmentResult:
    """Run the Gauss-Helmert adjustment; ``factors``: variance factor per group (σ² multiplier of
    the a-priori σ, default 1). Iterates until every update is below ``rel_tol`` of its
    parameter's σ (or below ``tol`` in m/rad). Raises DegenerateGeometryError / AdjustmentError."""
    factors = dict(factors or {})
    if check:
        precheck(prob)
    lay = Layout(prob.n_planes, prob.n_stations, list(prob.plane_names), list(prob.poses.names))
    blocks = _blocks(prob, lay, max_rows)
    x = initial_x(prob) if x_start is None else np.array(x_start, float)
    if l0_start:
        for blk in blocks:
            if blk.kind in l0_start:
                blk.l0[:] = l0_start[blk.kind]
    u = lay.u
    warnings: list[str] = []
    it = 0
    for it in range(1, max_iter + 1):
        N, nv = _accumulate(blocks, x, factors, u)
        C, wc = _constraints(x, lay)
        if it == 1 and check:
            warnings += _rank_check(N, C, lay, prob)
        try:
            dx, K = _solve_bordered(N, C, -nv, -wc)
            sk = _bordered(N, C)[1][:u]
            qd = np.abs(np.diag(scipy.linalg.inv(K))[:u]) * sk ** 2   # diag Q_xx (a-priori σ²)
        except (np.linalg.LinAlgError, ValueError) as exc:
            _rank_check(N, C, lay, prob)
            raise AdjustmentError(f"normal equations could not be solved ({exc})") from None
        if not np.all(np.isfinite(dx)):
            raise AdjustmentError("non-finite parameter update; check the approximate values")
        ctx = _context(x, lay)
        for blk in blocks:
            for ch in blk.chunk_list:
                lin = blk.linearize(x, ch, factors, ctx)
                kk = -lin.M * (lin.A @ dx[ch[1]] + lin.w)
                blk.l0[ch[0]] = blk.l[ch[0]] + lin.Bq * kk[:, None]
        x = x + dx
        # converged when the update is below rel_tol of every parameter's σ (or below tol)
        if np.max(np.abs(dx)) < tol or np.max(np.abs(dx) / np.sqrt(np.maximum(qd, 1e-300))) < rel_tol:
            break
    else:
        if np.max(np.abs(dx)) > 1e-6:
            raise AdjustmentError(f"no convergence after {max_iter} iterations (max |dx| = "
                                  f"{np.max(np.abs(dx)):.2e}); check approximate values and outliers")
    # large (streamed) problems: reuse the last normal matrix (at x − dx, |dx| < rel_tol·σ) for
    # Q_xx instead of another pass over the data; Σ r_i = f then holds to ~rel_tol
    reuse = N if sum(blk.n for blk in blocks) > reuse_rows else None
    return _finish(prob, lay, blocks, x, factors, it, warnings, statistics, design, reuse)


def _finish(prob, lay, blocks, x, factors, it, warnings, statistics, design=False, N=None) -> AdjustmentResult:
    u = lay.u
    if N is None:
        N, _ = _accumulate(blocks, x, factors, u)
    C, _ = _constraints(x, lay)
    K, sk = _bordered(N, C)
    try:
        Kinv = scipy.linalg.inv(K) * np.outer(sk, sk)
    except (np.linalg.LinAlgError, ValueError):
        _rank_check(N, C, lay, prob)
        raise AdjustmentError("normal matrix not invertible at the solution") from None
    Qxx = Kinv[:u, :u]
    Qxx = 0.5 * (Qxx + Qxx.T)
    omega = 0.0
    gstat: dict[str, list] = {}
    obs: dict[str, ObsStats] = {}
    max_mis = 0.0
    sens = np.zeros((lay.n_planes, 6))
    b_all = sum(blk.n for blk in blocks)
    keep = statistics and design and b_all * u <= 4e7
    if keep:
        gnames = sorted({str(g) for blk in blocks for g in
                         (blk.row_groups if blk.kind == "pose" else blk.groups)})
        gi = {g: i for i, g in enumerate(gnames)}
        A_g = np.zeros((b_all, u))
        M_g = np.zeros(b_all)
        D_g = np.zeros((b_all, len(gnames)))
        k_g = np.zeros(b_all)
        off = 0
    ctx = _context(x, lay)
    for blk in blocks:
        V = blk.l0 - blk.l
        R = np.zeros_like(V)
        NR = np.zeros_like(V)
        OM = np.zeros_like(V)
        for ch in blk.chunk_list:
            rows, cols, meta = ch
            lin = blk.linearize(x, ch, factors, ctx)
            # Hauptprobe: the conditions at the adjusted values (w at l0 = l̂ has no B(l − l0) part)
            mis = lin.w - np.sum(lin.B * (blk.l[rows] - blk.l0[rows]), 1)
            max_mis = max(max_mis, float(np.max(np.abs(mis))) if mis.size else 0.0)
            if not statistics:
                continue
            Qc = Qxx[np.ix_(cols, cols)]
            aqa = np.einsum("ij,ij->i", lin.A @ Qc, lin.A)
            qkk = lin.M - lin.M ** 2 * aqa
            kk = -(lin.M * lin.w)   # at convergence Δx = 0
            R[rows] = lin.Bq * lin.B * qkk[:, None]
            qvv = lin.Bq ** 2 * qkk[:, None]
            NR[rows] = np.abs(V[rows]) / np.sqrt(np.clip(qvv, 1e-300, None))
            OM[rows] = (kk ** 2)[:, None] * lin.B * lin.Bq
            if keep:
                rr = np.arange(rows.start, rows.stop) + off
                A_g[np.ix_(rr, cols)] = lin.A
                M_g[rr] = lin.M
                k_g[rr] = kk
                BB = lin.B * lin.Bq
                if blk.kind == "pose":
                    for c, (i, g) in enumerate(zip(rr, blk.row_groups[rows])):
                        D_g[i, gi[str(g)]] += BB[c, 0]
                else:
                    for c, g in enumerate(blk.groups):
                        D_g[rr, gi[g]] += BB[:, c]
            if blk.kind == "laser":
                j = meta[1]
                sens[j] += np.sum(lin.A[:, :6] ** 2 * lin.M[:, None], 0)
        omega += float(OM.sum())
        if keep:
            off += blk.n
        inv = None
        if hasattr(blk, "order"):
            inv = np.empty_like(blk.order)
            inv[blk.order] = np.arange(blk.order.size)
        Vo, Ro, NRo = (V, R, NR) if inv is None else (V[inv], R[inv], NR[inv])
        if blk.kind == "pose":
            masks = [(str(g), (blk.row_groups == g)[:, None]) for g in np.unique(blk.row_groups)]
            obs[blk.kind] = ObsStats(blk.kind, ("value",), Vo, Ro, NRo, blk.row_groups[:, None].copy())
        else:
            # one group per observation column: per-column sums, no per-entry label array
            masks = [(g, c) for c, g in enumerate(blk.groups)]
            obs[blk.kind] = ObsStats(blk.kind, blk.groups, Vo, Ro, NRo, np.array(blk.groups)[None, :])
        for g, msk in masks:
            if isinstance(msk, int):
                sl = (slice(None), msk)
                vals = (R[sl], OM[sl], NR[sl])
                cnt = V.shape[0]
            else:
                m2 = np.broadcast_to(msk, V.shape)
                vals = (R[m2], OM[m2], NR[m2])
                cnt = int(m2.sum())
            e = gstat.setdefault(g, [0, 0.0, 0.0, 0, 0.0])
            e[0] += cnt
            e[1] += float(vals[0].sum())
            e[2] += float(vals[1].sum())
            e[3] += int((vals[2] > OUTLIER_THRESHOLD).sum())
            e[4] = max(e[4], float(vals[2].max()) if vals[2].size else 0.0)
    groups = {g: GroupStats(g, e[0], e[1], e[2], factors.get(g, 1.0), e[3], e[4])
              for g, e in gstat.items()}
    pps = np.zeros((lay.n_planes, lay.n_stations), int)
    np.add.at(pps, (prob.laser.plane, prob.laser.station), 1)
    tls = np.zeros(lay.n_planes, int)
    for t in (prob.tls_polar, prob.tls_cart):
        if t is not None and t.n:
            np.add.at(tls, t.plane, 1)
    b = sum(blk.n for blk in blocks)
    f = b - u + lay.n_planes
    tot = sens.sum(0)
    sens = sens / np.where(tot > 0, tot, 1.0)
    if not np.all(np.isfinite(x)) or not np.isfinite(omega):
        raise AdjustmentError("non-finite result")
    res = AdjustmentResult(x, lay.names, Qxx, omega, f, it, max_mis, groups, obs, pps, tls,
                           dict(factors), warnings, lay, sens)
    res.l0 = {blk.kind: blk.l0.copy() for blk in blocks}
    if keep:
        res.design = {"A": A_g, "M": M_g, "D": D_g, "k": k_g, "groups": gnames}
    return res
