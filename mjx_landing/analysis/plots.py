"""Figures (matplotlib, Agg). Reads arrays only; never imports JAX."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402


def walk_figure(traj: dict, path: str | Path, title: str = "") -> None:
    """Foot heights, CoM and ZMP against their references: one look shows if it walked.

    traj: the arrays of `trajectory.npz` (time, sole_pos, foot_ref, com, com_ref, zmp,
    zmp_ref, force).
    """
    t = traj["time"]
    fig, ax = plt.subplots(4, 1, figsize=(11, 11), sharex=True)
    names = ("left", "right")
    for k, c in enumerate(("tab:blue", "tab:red")):
        ax[0].plot(t, traj["sole_pos"][:, k, 2] * 100, c, label=f"{names[k]} sole z")
        ax[0].plot(t, traj["foot_ref"][:, k, 2] * 100, c, ls="--", lw=0.8, label=f"{names[k]} ref")
    ax[0].set_ylabel("foot height [cm]")
    ax[0].legend(ncol=4, fontsize=8)
    for j, lab in enumerate("xy"):
        a = ax[1 + j]
        a.plot(t, traj["com"][:, j], "k", label=f"CoM {lab}")
        a.plot(t, traj["com_ref"][:, j], "k--", lw=0.8, label=f"CoM {lab} ref")
        a.plot(t, traj["zmp"][:, j], "tab:green", lw=0.8, label=f"ZMP {lab} (FT sensors)")
        a.plot(t, traj["zmp_ref"][:, j], "tab:green", ls="--", lw=0.8, label=f"ZMP {lab} ref")
        for k, c in enumerate(("tab:blue", "tab:red")):
            a.plot(t, traj["sole_pos"][:, k, j], c, lw=0.6, alpha=0.6)
        a.set_ylabel(f"{lab} [m]")
        a.legend(ncol=4, fontsize=8)
    for k, c in enumerate(("tab:blue", "tab:red")):
        ax[3].plot(t, traj["force"][:, k, 2], c, label=f"{names[k]} normal force")
    ax[3].set_ylabel("sensor force [N]")
    ax[3].set_xlabel("time [s]")
    ax[3].legend(fontsize=8)
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)
