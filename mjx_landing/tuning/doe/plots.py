"""The DOE's figures: main effects, interactions and the foot/balance trade-off, and with
the ``s50`` response the slices of the s50 surface (PNG, matplotlib's Agg backend,
imported only when a figure is drawn)."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import numpy as np
import pandas as pd

from mjx_landing.tuning.doe.config import DoeConfig
from mjx_landing.tuning.doe.fit import Recommendation, S50Surface, Surface
from mjx_landing.tuning.doe.responses import response_label

__all__ = ["plot_interactions", "plot_main_effects", "plot_pareto", "plot_s50_slices"]


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _adjust(fig, **kw) -> None:
    """Fixed margins in inches (tight_layout is slow with many panels)."""
    w, h = fig.get_size_inches()
    fig.subplots_adjust(left=0.75 / w, right=1 - 0.15 / w, bottom=0.65 / h, top=1 - 0.45 / h, **kw)


def plot_main_effects(
    P: pd.DataFrame, surface: Surface, cfg: DoeConfig, rec: Recommendation, path: Path
) -> Path:
    """One panel per response and factor: the design points, the model along the factor
    with the others at the centre, and the recommended value."""
    plt = _pyplot()
    resp = ["success", *surface.errors]
    k = len(cfg.factors)
    fig, axes = plt.subplots(
        len(resp), k, figsize=(2.3 * k + 1, 1.9 * len(resp) + 0.8), squeeze=False, sharex=True
    )
    grid = np.linspace(-1, 1, 41)
    for i, r in enumerate(resp):
        label, scale = response_label(r)
        model = surface.success if r == "success" else surface.errors[r]
        obs = P["p"] if r == "success" else P[r]
        for j, f in enumerate(cfg.factors):
            ax = axes[i, j]
            ax.scatter(P[f"x_{f.name}"], obs * scale, s=9, c="0.55", lw=0)
            Xg = np.zeros((grid.size, k))
            Xg[:, j] = grid
            ax.plot(grid, model.predict(Xg) * scale, "C0", lw=1.5)
            ax.axvline(rec.coded[f.name], color="C3", ls="--", lw=0.9)
            if j == 0:
                ax.set_ylabel(label, fontsize=8)
            if i == len(resp) - 1:
                ax.set_xlabel(f"{f.name} coded\n[{f.lo:g} .. {f.hi:g}]", fontsize=8)
            ax.tick_params(labelsize=7)
            ax.locator_params(nbins=4)
    fig.suptitle(
        "Main effects: design points (grey), model with the other factors at the centre "
        "(blue), recommended (red dashed)",
        fontsize=9,
    )
    _adjust(fig, wspace=0.35, hspace=0.25)
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path


def plot_interactions(
    predict: Callable[[np.ndarray], np.ndarray], label: str, cfg: DoeConfig, path: Path
) -> Path | None:
    """One panel per pair of factors: ``predict`` along the first with the second at
    its low and high end (the others at the centre). None with a single factor."""
    plt = _pyplot()
    k = len(cfg.factors)
    if k < 2:
        return None
    names = cfg.factor_names
    fig, axes = plt.subplots(
        k - 1, k - 1, figsize=(2.3 * (k - 1) + 1, 2.0 * (k - 1) + 0.8), squeeze=False
    )
    grid = np.linspace(-1, 1, 31)
    for a in range(k - 1):
        for b in range(k - 1):
            ax = axes[a, b]
            i, j = a, b + 1
            if j <= i:
                ax.axis("off")
                continue
            for lvl, ls in ((-1.0, "--"), (1.0, "-")):
                Xg = np.zeros((grid.size, k))
                Xg[:, i] = grid
                Xg[:, j] = lvl
                ax.plot(grid, predict(Xg), "k", ls=ls, lw=1.2, label=f"{names[j]}={lvl:+g}")
            ax.set_title(f"{names[i]} x {names[j]}", fontsize=8)
            ax.tick_params(labelsize=7)
            ax.locator_params(nbins=4)
            ax.legend(fontsize=6, frameon=False)
            if b == a:
                ax.set_ylabel(label, fontsize=8)
                ax.set_xlabel(f"{names[i]} coded", fontsize=8)
    fig.suptitle(f"Interactions of the fitted {label} (other factors at the centre)", fontsize=9)
    _adjust(fig, wspace=0.35, hspace=0.45)
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path


def plot_pareto(front: pd.DataFrame, cand: pd.DataFrame | None, rec_xy, path: Path) -> Path:
    """The design points by foot error against balance error (coloured by success), the
    observed Pareto front, the models' front ``cand`` and the recommendation ``rec_xy``."""
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(6.2, 4.8))
    ok = np.isfinite(front["foot_error"]) & np.isfinite(front["body_error"])
    F = front[ok]
    if cand is not None and len(cand):
        ax.plot(
            cand["foot_error"],
            cand["body_error"],
            color="0.6",
            lw=1.0,
            label="model front (feasible candidates)",
        )
    sc = ax.scatter(
        F["foot_error"],
        F["body_error"],
        c=F["p"],
        cmap="viridis",
        vmin=0,
        vmax=1,
        s=22,
        label="design points",
    )
    pf = F[F["pareto"]].sort_values("foot_error")
    ax.plot(
        pf["foot_error"],
        pf["body_error"],
        "C3-o",
        ms=4,
        lw=1.2,
        mfc="none",
        label="Pareto front (observed)",
    )
    for _, r in pf.iterrows():
        ax.annotate(
            r["name"],
            (r["foot_error"], r["body_error"]),
            fontsize=6,
            xytext=(3, 3),
            textcoords="offset points",
        )
    if rec_xy is not None and all(np.isfinite(rec_xy)):
        ax.plot(*rec_xy, "r*", ms=12, label="recommended (predicted)")
    fig.colorbar(sc, ax=ax, label="success ratio")
    ax.set_xlabel("foot error: mean of z and z-velocity errors / their medians")
    ax.set_ylabel("balance error: mean of CoM and ZMP errors / their medians")
    ax.set_title("Trade-off of foot tracking against CoM/ZMP tracking (cf. Fig. 6)", fontsize=9)
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def plot_s50_slices(
    P: pd.DataFrame, surface: S50Surface, cfg: DoeConfig, rec: Recommendation, path: Path
) -> Path:
    """One panel per factor: each design point's s50 with its bootstrap interval (a
    triangle where it is censored at the ladder's end), the s50 surface along the factor
    with the others at the centre, and the recommended value."""
    plt = _pyplot()
    k = len(cfg.factors)
    fig, axes = plt.subplots(1, k, figsize=(2.4 * k + 1, 3.0), squeeze=False, sharey=True)
    grid = np.linspace(-1, 1, 41)
    cens = P["censored"].where(P["censored"].notna(), "").to_numpy(str)
    s50 = P["s50"].to_numpy(float)
    err = np.vstack([s50 - P["s50_lo"].to_numpy(float), P["s50_hi"].to_numpy(float) - s50]).clip(
        min=0.0
    )
    for j, f in enumerate(cfg.factors):
        ax = axes[0, j]
        x = P[f"x_{f.name}"].to_numpy(float)
        ax.errorbar(x, s50, yerr=err, fmt="none", ecolor="0.75", lw=0.8)
        for c, marker in (("", "o"), ("above", "^"), ("below", "v")):
            sel = cens == c
            if sel.any():
                ax.scatter(x[sel], s50[sel], s=14, c="0.35", marker=marker, lw=0)
        Xg = np.zeros((grid.size, k))
        Xg[:, j] = grid
        ax.plot(grid, surface.model.predict(Xg), "C0", lw=1.5)
        ax.axvline(rec.coded[f.name], color="C3", ls="--", lw=0.9)
        for s in (surface.s_min, surface.s_max):
            ax.axhline(s, color="0.6", ls=":", lw=0.8)
        if j == 0:
            ax.set_ylabel("s50 (severity at 50 % success)", fontsize=8)
        ax.set_xlabel(f"{f.name} coded\n[{f.lo:g} .. {f.hi:g}]", fontsize=8)
        ax.tick_params(labelsize=7)
        ax.locator_params(nbins=4)
    fig.suptitle(
        "s50 per design point (grey, 95 % bootstrap CI; triangles: censored at the ladder's\n"
        "ends, dotted), surface with the other factors at the centre (blue), recommended (red)",
        fontsize=8,
    )
    _adjust(fig, wspace=0.15)
    fig.subplots_adjust(top=1 - 0.6 / fig.get_size_inches()[1])
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path
