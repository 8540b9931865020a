"""Markdown report (with PNG figures, matplotlib Agg) of a calibration and of a field simulation."""
from __future__ import annotations

from pathlib import Path

import numpy as np

from mls_georef.calibrate.field import PARAM_LABELS, PARAM_SCALE, MonteCarlo, Prediction
from mls_georef.calibrate.ghm import OUTLIER_THRESHOLD, AdjustmentResult
from mls_georef.calibrate.vce import VceResult

SHORT = ("Δx", "Δy", "Δz", "α", "β", "γ")


def _plt():
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    return plt


def _corr_png(corr: np.ndarray, path: Path, title: str) -> None:
    plt = _plt()
    fig, ax = plt.subplots(figsize=(4.2, 3.6))
    im = ax.imshow(100 * corr, vmin=-100, vmax=100, cmap="RdBu_r")
    ax.set_xticks(range(6), SHORT)
    ax.set_yticks(range(6), SHORT)
    for i in range(6):
        for j in range(6):
            ax.text(j, i, f"{100 * corr[i, j]:.0f}", ha="center", va="center", fontsize=7)
    fig.colorbar(im, ax=ax, label="correlation [%]")
    ax.set_title(title, fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _bar_png(labels, values, path: Path, ylabel: str, title: str) -> None:
    plt = _plt()
    fig, ax = plt.subplots(figsize=(6, 3))
    ax.bar(range(len(values)), values)
    ax.set_xticks(range(len(values)), labels, rotation=30, fontsize=8)
    ax.set_ylabel(ylabel)
    ax.set_title(title, fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _param_table(x: np.ndarray, sigma: np.ndarray, truth: np.ndarray | None = None) -> list[str]:
    L = ["| parameter | value | σ |" + (" truth | (est − truth)/σ |" if truth is not None else ""),
         "|---|---|---|" + ("---|---|" if truth is not None else "")]
    for i in range(6):
        unit_v = x[i] if i < 3 else np.degrees(x[i])
        row = f"| {PARAM_LABELS[i].split(' ')[0]} | {unit_v:.5f} {'m' if i < 3 else '°'} | {sigma[i] * PARAM_SCALE[i]:.4g} {'mm' if i < 3 else '°'} |"
        if truth is not None:
            row += f" {truth[i] if i < 3 else np.degrees(truth[i]):.5f} | {(x[i] - truth[i]) / sigma[i]:+.2f} |"
        L.append(row)
    return L


def calibration_report(res: AdjustmentResult, vce: VceResult | None, out_dir: Path, *,
                       title: str = "Calibration", truth: np.ndarray | None = None,
                       extra: list[str] | None = None) -> Path:
    """Write ``report.md`` and its figures into ``out_dir``; returns the Markdown path."""
    out_dir.mkdir(parents=True, exist_ok=True)
    sig = res.sigma_calib(aposteriori=True)
    gt = res.global_test()
    L = [f"# {title}", ""]
    L += extra or []
    L += ["## Parameters (lever arm of the laser origin in base_link, boresight R_s^b = Rz(γ)Ry(β)Rx(α))", ""]
    L += _param_table(res.calib, sig, truth)
    L += ["", "σ: a-posteriori (σ̂0²·Q_xx)" + (" after variance component estimation" if vce else ""), ""]
    _corr_png(res.correlation(), out_dir / "correlation.png", "correlation of the calibration")
    L += ["## Correlation matrix [%]", "", "![correlation](correlation.png)", "",
          "| | " + " | ".join(SHORT) + " |", "|---" * 7 + "|"]
    for i in range(6):
        L.append(f"| {SHORT[i]} | " + " | ".join(f"{100 * c:.0f}" for c in res.correlation()[i]) + " |")
    L += ["", "## Observation groups", "",
          "| group | n | redundancy r_j | mean r_i | variance factor f_j | σ̂_j/σ_j | VCE estimable | VCE precision (1σ of σ̂/σ) | outliers (|w|>%.2f) | max |w| |" % OUTLIER_THRESHOLD,
          "|---|---|---|---|---|---|---|---|---|---|"]
    for g, s in sorted(res.groups.items()):
        est = vce.estimable.get(g, False) if vce else False
        prec = vce.precision.get(g, float("nan")) if vce else float("nan")
        L.append(f"| {g} | {s.n_obs} | {s.redundancy:.1f} | {s.redundancy / s.n_obs:.3f} | {s.factor:.4g} | "
                 f"{np.sqrt(s.factor):.3f} | {'yes' if est else 'no'} | {prec:.3f} | {s.n_outliers} | {s.max_nres:.2f} |")
    _bar_png(sorted(res.groups), [res.groups[g].redundancy / res.groups[g].n_obs for g in sorted(res.groups)],
             out_dir / "redundancy.png", "mean partial redundancy", "partial redundancies per group")
    L += ["", "![redundancy](redundancy.png)", "",
          f"Sum of the partial redundancies {res.sum_partial_redundancies:.3f} = redundancy f = {res.redundancy}.", "",
          "## Global test of the variance of unit weight", "",
          f"σ̂0² = {gt['sigma0_sq']:.4f}, T = vᵀPv = {gt['T']:.1f}, f = {gt['f']}, "
          f"95 % interval [{gt['lower']:.1f}, {gt['upper']:.1f}]: **{'accepted' if gt['accepted'] else 'rejected'}** "
          f"(p = {gt['p_value']:.3f}).", ""]
    lay = res.layout
    L += ["## Points used per plane and station (laser observations, averaged per step)", "",
          "| plane | TLS points | " + " | ".join(lay.station_names) + " | total |",
          "|---" * (len(lay.station_names) + 3) + "|"]
    for j, p in enumerate(lay.plane_names):
        row = res.points_per_plane_station[j]
        L.append(f"| {p} | {res.tls_points_per_plane[j]} | " + " | ".join(str(int(v)) for v in row) + f" | {int(row.sum())} |")
    pose_r = res.obs["pose"].r.reshape(-1, 6)
    L += ["", "## Station poses: partial redundancies", "", "| station | x | y | z | roll | pitch | yaw |", "|---" * 7 + "|"]
    for k, s in enumerate(lay.station_names):
        L.append(f"| {s} | " + " | ".join(f"{v:.2f}" for v in pose_r[k]) + " |")
    warns = list(res.warnings) + (list(vce.warnings) if vce else [])
    if warns:
        L += ["", "## Warnings", ""] + [f"- {w}" for w in warns]
    L += ["", f"Iterations: {res.iterations}; largest misclosure at the solution: {res.max_misclosure:.2e}."]
    if vce:
        L.append(f"VCE: {vce.iterations} iterations, {'converged' if vce.converged else 'NOT converged'}.")
    path = out_dir / "report.md"
    path.write_text("\n".join(L) + "\n", encoding="utf-8")
    return path


def field_report(preds: list[Prediction], out_dir: Path, mcs: list[MonteCarlo | None]) -> Path:
    """Side-by-side Markdown report of one or more field predictions (and Monte Carlo runs)."""
    out_dir.mkdir(parents=True, exist_ok=True)
    names = [p.field.name for p in preds]
    L = ["# Calibration-field simulation: " + " vs ".join(names), ""]
    L += ["## Predicted σ of the calibration parameters", "",
          "| parameter | " + " | ".join(names) + " |", "|---" * (len(preds) + 1) + "|"]
    for i in range(6):
        L.append(f"| {PARAM_LABELS[i]} | " + " | ".join(f"{p.sigma[i] * PARAM_SCALE[i]:.4g}" for p in preds) + " |")
    groups = sorted({g for p in preds for g in p.r_mean})
    L += ["", "## Mean partial redundancy per group", "", "| group | " + " | ".join(names) + " |",
          "|---" * (len(preds) + 1) + "|"]
    for g in groups:
        L.append(f"| {g} | " + " | ".join(f"{p.r_mean.get(g, float('nan')):.3f}" for p in preds) + " |")
    L += ["", "| mean r of | " + " | ".join(names) + " |", "|---" * (len(preds) + 1) + "|"]
    for a, lab in enumerate(("roll", "pitch", "yaw")):
        L.append(f"| {lab} | " + " | ".join(f"{p.r_att[:, a].mean():.3f}" for p in preds) + " |")
    plt = _plt()
    fig, axes = plt.subplots(1, len(preds), figsize=(4.2 * len(preds), 3.6), squeeze=False)
    for ax, p in zip(axes[0], preds):
        ax.imshow(100 * p.corr, vmin=-100, vmax=100, cmap="RdBu_r")
        ax.set_xticks(range(6), SHORT)
        ax.set_yticks(range(6), SHORT)
        for i in range(6):
            for j in range(6):
                ax.text(j, i, f"{100 * p.corr[i, j]:.0f}", ha="center", va="center", fontsize=7)
        ax.set_title(f"{p.field.name}: correlations [%]", fontsize=9)
    fig.tight_layout()
    fig.savefig(out_dir / "correlations.png", dpi=110)
    plt.close(fig)
    fig, axes = plt.subplots(1, len(preds), figsize=(4.2 * len(preds), 3.2), squeeze=False)
    for ax, p in zip(axes[0], preds):
        n = len(p.field.station_names)
        for a, lab in enumerate(("roll", "pitch", "yaw")):
            ax.bar(np.arange(n) + (a - 1) * 0.27, p.r_att[:, a], width=0.27, label=lab)
        ax.set_xticks(range(n), p.field.station_names, fontsize=7)
        ax.set_ylim(0, 1)
        ax.set_ylabel("partial redundancy")
        ax.set_title(f"{p.field.name}: station attitudes", fontsize=9)
        ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(out_dir / "attitude_redundancy.png", dpi=110)
    plt.close(fig)
    L += ["", "![correlations](correlations.png)", "", "![attitude redundancies](attitude_redundancy.png)", ""]
    for p in preds:
        L += [f"## Plane sensitivity, {p.field.name} (% of the normal-matrix diagonal of each parameter)", "",
              "| plane | " + " | ".join(SHORT) + " | points |", "|---" * 8 + "|"]
        for j, pl in enumerate(p.field.planes):
            L.append(f"| {pl.name} | " + " | ".join(f"{100 * v:.1f}" for v in p.sensitivity[j])
                     + f" | {int(p.points[j].sum())} |")
        L.append("")
    for p, mc in zip(preds, mcs):
        if mc is None:
            continue
        L += [f"## Monte Carlo, {p.field.name}: {mc.n} runs", "",
              f"| parameter | predicted σ | empirical σ | ratio | bound 1 ± 3/√(2N) = ±{mc.bound:.3f} |",
              "|---|---|---|---|---|"]
        for i in range(6):
            ok = abs(mc.ratio[i] - 1) < mc.bound
            L.append(f"| {PARAM_LABELS[i]} | {mc.predicted[i] * PARAM_SCALE[i]:.4g} | {mc.empirical[i] * PARAM_SCALE[i]:.4g} | "
                     f"{mc.ratio[i]:.3f} | {'ok' if ok else 'OUTSIDE'} |")
        L.append("")
    path = out_dir / "report.md"
    path.write_text("\n".join(L) + "\n", encoding="utf-8")
    return path
