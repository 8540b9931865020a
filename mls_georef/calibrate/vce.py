"""Variance component estimation per observation group (Förstner 1979, simplified iterative
Helmert estimator), as the paper does for σd, σa, σse, σre, σze, σxyz and σφθ(ψ).

Each iteration adjusts with the current group factors f_j (σ_j² = f_j·σ_j,apriori²), then
σ̂_j²/σ_j² = Ω_j / r_j with Ω_j = v̂_jᵀP_jv̂_j and r_j = Σ_{i∈j} r_i the group redundancy, and
f_j ← f_j·Ω_j/r_j until every ratio is within ``tol`` of 1. A group whose redundancy is below
``min_redundancy`` is not estimable (its observations are not controlled by the others): its factor
is kept and it is reported as such.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from mls_georef.calibrate.ghm import AdjustmentError, AdjustmentResult, adjust
from mls_georef.calibrate.observations import CalibrationProblem


@dataclass
class VceResult:
    """``factors``: final variance factor per group (σ̂_j = σ_j,apriori·√f_j); ``estimable``:
    groups whose factor was estimated; ``precision``: 1-σ of σ̂_j/σ_j (Helmert matrix);
    ``history``: the factors after every iteration."""

    result: AdjustmentResult
    factors: dict[str, float]
    estimable: dict[str, bool]
    redundancy: dict[str, float]
    precision: dict[str, float]
    iterations: int
    converged: bool
    history: list[dict[str, float]]
    warnings: list[str] = field(default_factory=list)

    def sigma_factor(self, group: str) -> float:
        """σ̂_j / σ_j,apriori."""
        return float(np.sqrt(self.factors[group]))


def estimate_variance_components(prob: CalibrationProblem, factors: dict[str, float] | None = None,
                                 *, max_iter: int = 50, tol: float = 1e-4,
                                 min_redundancy: float = 2.0, max_rel_sigma: float = 0.25,
                                 fixed: set[str] | None = None, **adjust_kw) -> VceResult:
    """Iterate adjustment and Förstner's estimator to convergence.

    A group is estimated when its redundancy is >= ``min_redundancy`` and the predicted 1-σ of
    σ̂_j/σ_j (from the Helmert matrix, which sees the coupling between groups) is <=
    ``max_rel_sigma``; otherwise its factor is kept (reported as not estimable). For problems
    small enough for a dense design (the averaged case) the update uses the rigorous Helmert
    system S θ = q (same fixed point Ω_j = r_j as Förstner's ratio, quadratic convergence);
    otherwise Förstner's f_j ← f_j Ω_j / r_j. ``fixed``: groups to keep."""
    f = dict(factors or {})
    fixed = set(fixed or ())
    hist: list[dict[str, float]] = []
    res = adjust(prob, f, design=True, **adjust_kw)
    x = res.x
    prec = vce_precision(res) if res.design is not None else {}
    est = {g: (s.redundancy >= min_redundancy and g not in fixed
               and prec.get(g, 1 / np.sqrt(2 * max(s.redundancy, 1e-9))) <= max_rel_sigma)
           for g, s in res.groups.items()}
    converged = False
    warnings: list[str] = []
    it = 0
    for it in range(1, max_iter + 1):
        for g in res.groups:
            f.setdefault(g, 1.0)
        eg = [g for g in res.groups if est[g]]
        if res.design is not None:
            S, q, names = helmert_matrix(res)
            ie = [names.index(g) for g in eg]
            ifx = [i for i in range(len(names)) if names[i] not in eg]
            rhs = q[ie] - S[np.ix_(ie, ifx)].sum(1)
            theta = np.linalg.solve(S[np.ix_(ie, ie)], rhs) if ie else np.zeros(0)
            ratios = dict(zip(eg, theta))
        else:
            ratios = {g: res.groups[g].omega / res.groups[g].redundancy for g in eg}
        bad = [g for g, r in ratios.items() if not np.isfinite(r) or r <= 0]
        if bad:
            # a non-positive variance component: the group's noise is far below its a-priori σ
            # or not separable from the others; keep its factor and re-estimate the rest
            for g in bad:
                est[g] = False
                warnings.append(f"VCE: the variance component of group {g} came out non-positive "
                                f"(ratio {ratios[g]:.3g}); its a-priori σ is kept")
            continue
        for g, r in ratios.items():
            f[g] *= r
        hist.append(dict(f))
        forst = [abs(res.groups[g].omega / res.groups[g].redundancy - 1) for g in eg]
        if all(abs(r - 1) < tol for r in ratios.values()) and max(forst, default=0) < 10 * tol:
            converged = True
            break
        res = adjust(prob, f, x_start=x, l0_start=res.l0, check=False, design=True, **adjust_kw)
        x = res.x
    red = {g: s.redundancy for g, s in res.groups.items()}
    prec = vce_precision(res) if res.design is not None else \
        {g: 1 / np.sqrt(2 * max(r, 1e-9)) for g, r in red.items()}
    return VceResult(res, f, est, red, prec, it, converged, hist, warnings)


def helmert_matrix(res: AdjustmentResult) -> tuple[np.ndarray, np.ndarray, list[str]]:
    """Rigorous Helmert (BIQUE) system of the GHM, S θ = q with S_jk = tr(W Q_j W Q_k),
    W = BᵀQ_kkB, q_j = Ω_j (needs ``adjust(..., design=True)``). As B Q_j Bᵀ = D_j is diagonal
    over the conditions, S_jk = d_jᵀ (Q_kk ∘ Q_kk) d_k with Q_kk = M − M A Q_xx Aᵀ M."""
    dsg = res.design
    if dsg is None:
        raise AdjustmentError("the Helmert matrix needs the dense design (adjust(..., design=True))")
    # (Q_kk)_ab² = (M_a δ_ab − H_ab)² with H = G Q_xx Gᵀ, G = M A; the H∘H part is
    # d_jᵀ(H∘H)d_k = tr(N_j Q_xx N_k Q_xx), N_j = Gᵀ diag(d_j) G (u×u): no b×b matrix is formed.
    M = dsg["M"]
    G = dsg["A"] * M[:, None]
    Q = res.Qxx
    h = np.einsum("ij,ij->i", G @ Q, G)
    D = dsg["D"]
    S = D.T @ ((M ** 2 - 2 * M * h)[:, None] * D)
    NQ = [(G.T @ (D[:, j:j + 1] * G)) @ Q for j in range(D.shape[1])]
    for j in range(D.shape[1]):
        for k in range(j, D.shape[1]):
            S[j, k] += np.einsum("ij,ji->", NQ[j], NQ[k])
            if k != j:
                S[k, j] = S[j, k]
    q = (dsg["k"] ** 2) @ D
    return S, q, list(dsg["groups"])


def vce_precision(res: AdjustmentResult) -> dict[str, float]:
    """1-σ of σ̂_j/σ_j per group from the Helmert matrix: √((S⁻¹)_jj / 2) (for an independent
    group this is 1/√(2 r_j)); large values mean the group is coupled with others (not separable)."""
    S, _, names = helmert_matrix(res)
    try:
        Si = np.linalg.inv(S)
    except np.linalg.LinAlgError:
        Si = np.linalg.pinv(S)
    return {g: float(np.sqrt(max(Si[i, i], 0) / 2)) for i, g in enumerate(names)}
