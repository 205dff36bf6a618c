"""The paper's figures regenerated from our own rollouts (Fig. 3, 5, 6, 7).

Each figure is a PNG with the numbers behind it in a CSV beside it. The rollouts are
small logged batches through the same `experiment.ChunkRunner` the sweeps use.
"""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402

LOG_EVERY = 2  # control ticks per log sample: 500 Hz, enough to see an impact
WINDOW = (-0.25, 0.45)  # s around the planned touchdown on the obstacle


def _jobs(terrain: str, variants: list[dict], steps: int = 10, seed: int = 0, trial: int = 0):
    from mjx_landing.config.gains import GainSet

    rows = []
    for j, v in enumerate(variants):
        g = GainSet.preset(v.get("gains", "proposed"))
        rows.append(
            {
                "job": j,
                "experiment": terrain,
                "terrain": terrain,
                "variant": v["variant"],
                "style": v["variant"].split("+")[0],
                "hac": v["variant"].endswith("+HAC"),
                "gains": v.get("gains", "none"),
                **{f"gains_{k}": x for k, x in g.flat().items()},
                "heel_angle_deg": v.get("heel_angle_deg", 5.0),
                "trial": trial,
                "seed": seed,
                "steps": steps,
            }
        )
    return pd.DataFrame(rows)


def _run(terrain: str, variants: list[dict], setup=None, **kw):
    from mjx_landing.sim import runner as experiment

    jobs = _jobs(terrain, variants, **kw)
    wcfg = params = None
    if setup is not None:  # a `campaign.setups.Setup`: its controller and physics
        from mjx_landing.campaign import settings

        wcfg = settings.controller_config(setup.controller, setup.source)
        params = settings.physics_params(setup.physics, setup.source)
    runner = experiment.ChunkRunner(len(jobs), log_every=LOG_EVERY, wcfg=wcfg, params=params)
    res = runner(jobs)
    c = runner.last_program
    log = {k: np.asarray(v) for k, v in runner.last_logs._asdict().items()}
    return jobs, res, log, c


def _obstacle_touchdown(c) -> tuple[int, float]:
    """(foot, planned touchdown time) of the landing on the obstacle tile."""
    plan = c.setup.plan
    fs = int(c.layout.footstep[0])
    return int(plan.footstep_foot[fs]), float(plan.footstep_time[fs])


def fig5(out: Path, setup=None) -> Path:
    """FF vs HS over the 1 cm obstacle: foot z velocity and contact force at contact."""
    _, res, log, c = _run("obstacle", [{"variant": "FF"}, {"variant": "HS"}], setup)
    foot, td = _obstacle_touchdown(c)
    t = log["time"][0]
    sel = (t >= td + WINDOW[0]) & (t <= td + WINDOW[1])
    rows = {"time_s": t[sel]}
    fig, ax = plt.subplots(2, 1, figsize=(8, 6), sharex=True)
    for i, name in enumerate(("FF", "HS")):
        vz = log["sole_vel"][i, sel, foot, 2]
        fz = log["force"][i, sel, foot, 2]
        rows[f"{name}_foot_zvel_mps"] = vz
        rows[f"{name}_contact_force_n"] = fz
        ax[0].plot(t[sel], vz, label=f"{name}")
        ax[1].plot(t[sel], fz, label=f"{name} (peak {res.impact_peak_force_n[i]:.0f} N)")
    for a in ax:
        a.axvline(td, color="k", ls=":", lw=0.8)
        a.legend()
    ax[0].set_ylabel("foot z velocity [m/s]")
    ax[1].set_ylabel("sensor normal force [N]")
    ax[1].set_xlabel("time [s] (dotted: planned touchdown)")
    fig.suptitle("Fig. 5: flat foot vs heel strike over a 1 cm obstacle")
    fig.tight_layout()
    path = out / "fig5_heel_strike.png"
    fig.savefig(path, dpi=90)
    plt.close(fig)
    pd.DataFrame(rows).to_csv(out / "fig5_heel_strike.csv", index=False)
    return path


def fig6(out: Path, setup=None) -> Path:
    """small / proposed / large gains after an early contact: foot vs CoM/ZMP errors."""
    sets = ("small", "proposed", "large")
    _, res, log, c = _run("obstacle", [{"variant": "HS+HAC", "gains": g} for g in sets], setup)
    foot, td = _obstacle_touchdown(c)
    t = log["time"][0]
    sel = (t >= td + WINDOW[0]) & (t <= td + WINDOW[1])
    rows = {"time_s": t[sel]}
    fig, ax = plt.subplots(2, 2, figsize=(11, 7), sharex=True)
    for i, g in enumerate(sets):
        z, zr = log["sole_pos"][i, sel, foot, 2], log["foot_ref"][i, sel, foot, 2]
        vz = log["sole_vel"][i, sel, foot, 2]
        com_e = np.linalg.norm(log["com"][i, sel, :2] - log["com_ref"][i, sel, :2], axis=1)
        zmp_e = np.linalg.norm(log["zmp"][i, sel] - log["zmp_ref"][i, sel], axis=1)
        rows.update(
            {
                f"{g}_foot_z_m": z,
                f"{g}_foot_z_ref_modified_m": zr,
                f"{g}_foot_zvel_mps": vz,
                f"{g}_com_error_m": com_e,
                f"{g}_zmp_error_m": zmp_e,
            }
        )
        (line,) = ax[0, 0].plot(t[sel], z * 100, label=g)
        ax[0, 0].plot(t[sel], zr * 100, ls=":", color=line.get_color())
        ax[0, 1].plot(t[sel], vz, label=g)
        ax[1, 0].plot(t[sel], com_e * 100, label=g)
        ax[1, 1].plot(t[sel], zmp_e * 100, label=g)
    ax[0, 0].set_ylabel("foot z [cm] (dotted: modified ref)")
    ax[0, 1].set_ylabel("foot z velocity [m/s]")
    ax[1, 0].set_ylabel("CoM error [cm]")
    ax[1, 1].set_ylabel("ZMP error [cm]")
    for a in ax.ravel():
        a.axvline(td, color="k", ls=":", lw=0.8)
        a.legend(fontsize=8)
    for a in ax[1]:
        a.set_xlabel("time [s]")
    fig.suptitle("Fig. 6: HAC gain sets after an early contact on a 1 cm obstacle (HS+HAC)")
    fig.tight_layout()
    path = out / "fig6_gain_sets.png"
    fig.savefig(path, dpi=90)
    plt.close(fig)
    pd.DataFrame(rows).to_csv(out / "fig6_gain_sets.csv", index=False)
    summary = res.assign(gains=list(sets))[
        ["gains", "success", "foot_z_error_m", "foot_z_vel_error_mps", "com_error_rms_m",
         "zmp_error_rms_m", "impact_peak_force_n"]
    ]  # fmt: skip
    summary.to_csv(out / "fig6_gain_sets_summary.csv", index=False)
    return path


def fig7(out: Path, seed: int = 0, trial: int = 0, setup=None) -> Path:
    """Top view of foot and ZMP paths, FF vs HS+HAC on one Experiment 1 terrain."""
    _, res, log, c = _run(
        "exp1", [{"variant": "FF"}, {"variant": "HS+HAC"}], setup, seed=seed, trial=trial
    )
    plan = c.setup.plan
    fig, ax = plt.subplots(2, 1, figsize=(12, 6), sharex=True, sharey=True)
    rows = {"time_s": log["time"][0]}
    for i, name in enumerate(("FF", "HS+HAC")):
        a = ax[i]
        for k, col in enumerate(("tab:blue", "tab:red")):
            p = log["sole_pos"][i, :, k]
            a.plot(p[:, 0], p[:, 1], color=col, lw=1.0)
            rows[f"{name}_{'left' if k == 0 else 'right'}_foot_x"] = p[:, 0]
            rows[f"{name}_{'left' if k == 0 else 'right'}_foot_y"] = p[:, 1]
        a.plot(log["zmp"][i, :, 0], log["zmp"][i, :, 1], "g", lw=0.8, label="ZMP")
        a.plot(log["zmp_ref"][i, :, 0], log["zmp_ref"][i, :, 1], "g--", lw=0.6, label="ZMP ref")
        a.plot(plan.footstep_pos[:, 0], plan.footstep_pos[:, 1], "kx", label="planned steps")
        for (cx, cy), (hx, hy) in zip(c.layout.center, c.layout.half_size[:, :2], strict=True):
            a.add_patch(plt.Rectangle((cx - hx, cy - hy), 2 * hx, 2 * hy, fc="0.9", ec="0.6"))
        rows[f"{name}_zmp_x"], rows[f"{name}_zmp_y"] = log["zmp"][i, :, 0], log["zmp"][i, :, 1]
        verdict = "success" if res.success[i] else f"failed ({res.failure_mode[i]})"
        a.set_title(f"{name}: {verdict}, foot placement error max "
                    f"{res.foot_placement_error_max_m[i] * 100:.1f} cm")  # fmt: skip
        a.set_ylabel("y [m]")
        a.set_aspect("equal")
        a.legend(fontsize=7, loc="upper left")
    ax[1].set_xlabel("x [m]")
    fig.suptitle(f"Fig. 7: top view, Experiment 1 terrain (seed {seed}, trial {trial})")
    fig.tight_layout()
    path = out / "fig7_top_view.png"
    fig.savefig(path, dpi=90)
    plt.close(fig)
    rows["zmp_ref_x"], rows["zmp_ref_y"] = log["zmp_ref"][0, :, 0], log["zmp_ref"][0, :, 1]
    pd.DataFrame(rows).to_csv(out / "fig7_top_view.csv", index=False)
    return path


def fig3(out: Path, setup=None) -> Path:
    from mjx_landing.paper import impact

    impact.write_fig3(out)
    return out / "fig3_impact_map.png"


FIGURES = {"fig3": fig3, "fig5": fig5, "fig6": fig6, "fig7": fig7}


def write_all(
    out: str | Path,
    which: list[str] | None = None,
    *,
    seed: int = 0,
    trial: int = 0,
    setup=None,
) -> list[Path]:
    """Write the figures ``which`` (default all) into ``out``; Fig. 7 walks the
    Experiment 1 terrain of (``seed``, ``trial``). ``setup``: a `campaign.setups.Setup`
    the rollouts run under (None: the controller as built); Fig. 3 is the impact map and
    runs no rollout."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    paths = []
    for name in which or list(FIGURES):
        print(f"{name} ...", flush=True)
        kw = {"seed": seed, "trial": trial} if name == "fig7" else {}
        paths.append(FIGURES[name](out, setup=setup, **kw))
    return paths
