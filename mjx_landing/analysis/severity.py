"""Figures of a sweep against terrain severity: success ratio per bin with intervals, and
the largest trunk tilt of each rollout (the quantity behind "tilt" failures).

Severity is a per-rollout column of the results; `SEVERITY_AXES` says what each one is
and in which unit it is plotted. Reads tables only; never imports JAX.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402

from mjx_landing.analysis import stats  # noqa: E402
from mjx_landing.config import files  # noqa: E402

__all__ = [
    "SEVERITY_AXES",
    "axis_label",
    "ci_name",
    "plot_success_vs_severity",
    "plot_tilt_vs_severity",
]

#: Severity columns of the results: (axis label with unit, factor from the stored unit).
SEVERITY_AXES: dict[str, tuple[str, float]] = {
    "severity": ("terrain severity: height of the highest tile top [cm]", 100.0),
    "max_height_m": ("height of the highest tile top [cm]", 100.0),
    "max_tilt_deg": ("largest tile tilt about x or y [deg]", 1.0),
}


def axis_label(column: str) -> tuple[str, float]:
    """(label, scale) of a severity column; unknown columns are plotted as stored."""
    return SEVERITY_AXES.get(column, (f"terrain {column}", 1.0))


def ci_name(method: str, long: bool = False) -> str:
    cp = ("Clopper-Pearson", "Clopper-Pearson exact")
    names = {"wilson": ("Wilson", "Wilson score"), "clopper-pearson": cp, "beta": cp}
    return names.get(method, (method, method))[int(long)]


def plot_success_vs_severity(
    df: pd.DataFrame,
    path: str | Path,
    *,
    bins: int | Sequence[float] = 5,
    method: str = "wilson",
    alpha: float = 0.05,
    column: str = "severity",
    title: str = "",
) -> Path:
    """Success ratio with CI error bars against severity bins; one panel per experiment.

    One line per Table II row (variant + gain set); lines are shifted slightly along x so
    error bars do not hide each other. Empty bins leave a gap in the line. Without a usable
    ``column`` the figure says so instead of failing.
    """
    path = Path(path)
    have = column in df.columns and pd.to_numeric(df[column], errors="coerce").notna().any()
    exps = (
        sorted(df["experiment"].astype(str).unique(), key=stats.natural_key)
        if "experiment" in df.columns
        else []
    )
    n_pan = max(1, len(exps))
    fig, axes = plt.subplots(1, n_pan, figsize=(5.2 * n_pan, 4.2), squeeze=False, sharey=True)
    axes = axes[0]
    if not have or not exps:
        axes[0].text(0.5, 0.5, f"no '{column}' values to plot", ha="center", va="center")
        axes[0].set_axis_off()
    else:
        curve = stats.severity_curve(df, bins=bins, column=column, method=method, alpha=alpha)
        xlabel, scale = axis_label(column)
        for c in ("bin_lo", "bin_hi", "bin_mid"):
            curve[c] = curve[c] * scale
        curve["label"] = [
            stats.row_label(v, g) for v, g in zip(curve["variant"], curve["gains"], strict=True)
        ]
        labels = stats.sort_groups(
            curve[["variant", "gains", "label"]].drop_duplicates(), ["variant", "gains"]
        )["label"].tolist()
        colors = {lab: plt.cm.tab10(i % 10) for i, lab in enumerate(labels)}
        for ax, exp in zip(axes, exps, strict=True):
            ce = curve[curve["experiment"] == exp]  # empty bins (NaN) break the lines
            width = float((ce["bin_hi"] - ce["bin_lo"]).median()) if not ce.empty else 1.0
            width = width if width >= 1e-3 else 1.0  # one terrain: offsets on the 1-unit span
            present = [lab for lab in labels if ((ce["label"] == lab) & (ce["n"] > 0)).any()]
            for j, lab in enumerate(present):
                c = ce[ce["label"] == lab].sort_values("bin")
                dx = (j - (len(present) - 1) / 2) * 0.06 * width
                yerr = np.vstack([c["p"] - c["lo"], c["hi"] - c["p"]])
                ax.errorbar(
                    c["bin_mid"] + dx, c["p"], yerr=yerr, marker="o", ms=4, capsize=3,
                    lw=1.4, color=colors[lab], label=lab,
                )  # fmt: skip
            n_roll = int(ce["n"].sum())
            ax.set_title(f"{exp} ({n_roll} rollouts)")
            ax.set_xlabel(f"{xlabel}\n(points at the centres of equal-width bins)")
            ax.set_ylim(-0.05, 1.14)
            ax.ticklabel_format(axis="x", useOffset=False)
            if not ce.empty and float(ce["bin_hi"].max() - ce["bin_lo"].min()) < 1e-3:
                mid = float(ce["bin_mid"].mean())  # one terrain: a readable span around it
                ax.set_xlim(mid - 0.5, mid + 0.5)
            ax.set_yticks(np.linspace(0, 1, 6))
            ax.grid(alpha=0.3)
            if not ce.empty:
                edges = np.unique(np.r_[ce["bin_lo"].to_numpy(), ce["bin_hi"].to_numpy()])
                for e in edges:
                    ax.axvline(e, color="0.85", lw=0.6, zorder=0)
                # terrains per bin (the largest n over the variants of this experiment)
                per_bin = ce.groupby("bin").agg(mid=("bin_mid", "first"), n=("n", "max"))
                for mid, n in zip(per_bin["mid"], per_bin["n"], strict=True):
                    if n == 0:
                        continue
                    ax.text(mid, 1.07, f"n={n}", ha="center", va="bottom", fontsize=7,
                            color="0.35")  # fmt: skip
        axes[0].set_ylabel(f"success ratio ({100 * (1 - alpha):g} % {ci_name(method)} CI)")
        handles, labs = [], []
        for ax in axes:
            for h, lab in zip(*ax.get_legend_handles_labels(), strict=True):
                if lab not in labs:
                    handles.append(h)
                    labs.append(lab)
        order = [labs.index(lab) for lab in labels if lab in labs]
        fig.legend(
            [handles[i] for i in order],
            [labs[i] for i in order],
            loc="lower center",
            ncol=min(len(order), 6),
            fontsize=8,
            frameon=False,
        )
    fig.suptitle(title or "Success ratio vs terrain severity")
    fig.tight_layout(rect=(0, 0.08 if have and exps else 0, 1, 1))
    path.parent.mkdir(parents=True, exist_ok=True)
    files.atomic_write(path, lambda f: fig.savefig(f, dpi=120, format="png"))
    plt.close(fig)
    return path


def plot_tilt_vs_severity(
    df: pd.DataFrame,
    path: str | Path,
    *,
    column: str = "severity",
    limit_deg: float | None = None,
    title: str = "",
) -> Path | None:
    """Largest trunk tilt of each rollout (``max_trunk_tilt_deg``) against severity, one
    panel per experiment, one colour per Table II row, failures as crosses; the tilt
    criterion ``limit_deg`` as a line. Returns None (and writes nothing) without the
    columns."""
    need = {"experiment", "variant", "gains", "success", column, "max_trunk_tilt_deg"}
    if not need <= set(df.columns):
        return None
    path = Path(path)
    xlabel, scale = axis_label(column)
    exps = sorted(df["experiment"].astype(str).unique(), key=stats.natural_key)
    fig, axes = plt.subplots(
        1, len(exps), figsize=(5.2 * len(exps), 4.2), squeeze=False, sharey=True
    )
    rows = stats.sort_groups(df[["variant", "gains"]].drop_duplicates(), ["variant", "gains"])
    labels = [stats.row_label(v, g) for v, g in zip(rows["variant"], rows["gains"], strict=True)]
    colors = {lab: plt.cm.tab10(i % 10) for i, lab in enumerate(labels)}
    for ax, exp in zip(axes[0], exps, strict=True):
        de = df[df["experiment"].astype(str) == exp]
        for (v, g), lab in zip(
            zip(rows["variant"], rows["gains"], strict=True), labels, strict=True
        ):
            d = de[(de["variant"] == v) & (de["gains"] == g)]
            if d.empty:
                continue
            x = pd.to_numeric(d[column], errors="coerce") * scale
            ok = d["success"].astype(bool).to_numpy()
            y = d["max_trunk_tilt_deg"].to_numpy(float)
            ax.scatter(x[ok], y[ok], s=10, alpha=0.6, color=colors[lab], label=lab)
            ax.scatter(x[~ok], y[~ok], s=22, marker="x", color=colors[lab])
        if limit_deg is not None:
            ax.axhline(limit_deg, color="0.3", ls="--", lw=1)
            ax.text(ax.get_xlim()[0], limit_deg, " tilt criterion", va="bottom", fontsize=7)
        ax.set_title(exp)
        ax.set_xlabel(xlabel)
        ax.grid(alpha=0.3)
    axes[0][0].set_ylabel("largest trunk tilt of the rollout [deg] (x: failed)")
    handles, labs = axes[0][0].get_legend_handles_labels()
    fig.legend(handles, labs, loc="lower center", ncol=min(len(labs), 6), fontsize=8,
               frameon=False)  # fmt: skip
    fig.suptitle(title or "Largest trunk tilt vs terrain severity")
    fig.tight_layout(rect=(0, 0.08, 1, 1))
    path.parent.mkdir(parents=True, exist_ok=True)
    files.atomic_write(path, lambda f: fig.savefig(f, dpi=120, format="png"))
    plt.close(fig)
    return path
