"""Where and why the measured ZMP leaves the support polygon (a script, not a test).

    python benchmarks/zmp_audit.py --style HS --steps 10 --out reports/zmp_audit_hs

Runs one MJX walk logging every control tick (1 kHz), then replays each logged state in
MuJoCo C (`mj_forward` with the logged torque) to get, per tick:
- the support polygon: the sole corners that penetrate the ground (the rollout's rule);
- the ZMP the controller measures, from the two ankle force/torque sensors (with the
  foot-weight correction), and its distance outside the polygon;
- the centre of pressure of the ground contact forces themselves (`mj_contactForce`),
  which no sensor model stands between, and its distance outside the same polygon;
- the time since the last touchdown of either foot.
Writes `zmp_audit.json` (counts, maxima, where in the gait the outside ticks fall) and
`zmp_audit.png`.

The `ft_zmp_outside_*` counts judge the sensor ZMP against the replayed state's polygon
(sphere bottoms of the corners touching at the logged state), which is 0.5 ms newer than
the sensor reading; `rollout_metric_*` is the rollout's own rule (the contact set and
points of the physics step the sensors saw, see `rollout.make_tick`).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import mujoco  # noqa: E402
import numpy as np  # noqa: E402


def hull_distance(points: np.ndarray, p: np.ndarray) -> float:
    """Distance of p outside the convex hull of points (k, 2); 0 inside; inf if k == 0."""
    if len(points) == 0:
        return np.inf
    if len(points) == 1:
        return float(np.linalg.norm(p - points[0]))
    from scipy.spatial import ConvexHull, QhullError

    try:
        hull = ConvexHull(points)
        eq = hull.equations  # n x + c <= 0 inside
        return float(max(0.0, np.max(eq[:, :2] @ p + eq[:, 2])))
    except QhullError:  # collinear: distance to the segment
        d = points - points[0]
        axis = d[np.argmax(np.linalg.norm(d, axis=1))]
        axis = axis / np.linalg.norm(axis)
        s = (points - points[0]) @ axis
        t = np.clip((p - points[0]) @ axis, s.min(), s.max())
        return float(np.linalg.norm(points[0] + t * axis - p))


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--style", default="HS")
    ap.add_argument("--steps", type=int, default=10)
    ap.add_argument("--out", required=True)
    args = ap.parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)

    from mjx_landing.sim import rollout
    from mjx_landing.sim.walk import WalkSetup, run_mjx

    setup = WalkSetup.create(args.style, args.steps, rcfg=rollout.RolloutConfig(log_every=1))
    met, log, timing = run_mjx(setup)
    summary = rollout.summarize(met, setup.plan, setup.rcfg)
    m = setup.m_c
    idx = setup.idx
    d = mujoco.MjData(m)
    corner_ids = set(int(g) for g in idx.corner_geom.reshape(-1))
    T = log.time.shape[0]
    ft_out = np.zeros(T)
    cop_out = np.zeros(T)
    n_corners = np.zeros(T, int)
    cop = np.full((T, 2), np.nan)
    fz6 = np.zeros(6)
    for i in range(T):
        d.qpos[:], d.qvel[:], d.ctrl[:] = log.qpos[i], log.qvel[i], log.tau[i]
        mujoco.mj_forward(m, d)
        pts, num, fz_sum = [], np.zeros(2), 0.0
        for c in range(d.ncon):
            con = d.contact[c]
            if con.geom1 not in corner_ids and con.geom2 not in corner_ids:
                continue
            if con.dist < 0:
                pts.append(con.pos[:2].copy())
            mujoco.mj_contactForce(m, d, c, fz6)
            normal = con.frame[:3]
            fz = fz6[0] * normal[2]  # vertical part of the normal force
            num += fz * con.pos[:2]
            fz_sum += fz
        pts = np.array(pts).reshape(-1, 2)
        n_corners[i] = len(pts)
        loaded = bool(log.contact[i].any())
        if fz_sum > 10.0:
            cop[i] = num / fz_sum
            cop_out[i] = hull_distance(pts, cop[i])
        if loaded and len(pts):
            ft_out[i] = hull_distance(pts, log.zmp[i])

    # time since the last touchdown of either foot (sensor contact rising edge)
    contact = log.contact.astype(bool)
    rise = np.zeros(T, bool)
    rise[1:] = (contact[1:] & ~contact[:-1]).any(axis=1)
    since = np.full(T, np.inf)
    last = -np.inf
    for i in range(T):
        if rise[i]:
            last = log.time[i]
        since[i] = log.time[i] - last
    outside = ft_out > 0
    bins = [0, 0.005, 0.01, 0.02, 0.05, 0.1, 0.2, np.inf]
    hist = np.histogram(since[outside], bins=bins)[0].tolist()
    res = {
        "style": args.style,
        "steps": args.steps,
        "success": summary["success"],
        "ticks": int(T),
        "ft_zmp_outside_ticks": int(outside.sum()),
        "ft_zmp_outside_max_m": float(ft_out.max()),
        "ft_zmp_outside_over_1mm_ticks": int((ft_out > 1e-3).sum()),
        "ft_zmp_outside_over_5mm_ticks": int((ft_out > 5e-3).sum()),
        "contact_cop_outside_ticks": int((cop_out > 1e-9).sum()),
        "contact_cop_outside_max_m": float(np.nanmax(cop_out)),
        "outside_ticks_by_time_since_touchdown_s": dict(
            zip([f"{a}-{b}" for a, b in zip(bins[:-1], bins[1:], strict=True)], hist, strict=True)
        ),
        "outside_ticks_by_support_corners": {
            str(k): int((outside & (n_corners == k)).sum()) for k in range(9)
        },
        "rollout_metric_zmp_outside_ticks": summary.get("zmp_outside_support_ticks"),
        "rollout_metric_zmp_outside_max_m": summary.get("zmp_outside_support_max_m"),
        "ft_vs_contact_cop_rms_m": float(
            np.sqrt(np.nanmean(np.sum((log.zmp - cop) ** 2, axis=1)[contact.any(axis=1)]))
        ),
    }
    (out / "zmp_audit.json").write_text(json.dumps(res, indent=2) + "\n")
    np.savez_compressed(
        out / "zmp_audit.npz", time=log.time, ft_zmp=log.zmp, contact_cop=cop,
        ft_outside_m=ft_out, cop_outside_m=cop_out, corners_in_contact=n_corners,
    )  # fmt: skip
    print(json.dumps(res, indent=2))

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(3, 1, figsize=(11, 8), sharex=True)
    t = log.time
    ax[0].plot(t, log.zmp[:, 0], "tab:green", lw=0.8, label="ZMP x (FT sensors)")
    ax[0].plot(t, cop[:, 0], "k", lw=0.6, label="CoP x (contact forces)")
    ax[0].set_ylabel("x [m]")
    ax[0].legend(fontsize=8)
    ax[1].plot(t, ft_out * 1000, "tab:green", lw=0.8, label="FT ZMP outside support")
    ax[1].plot(t, cop_out * 1000, "k", lw=0.6, label="contact CoP outside support")
    ax[1].set_ylabel("outside [mm]")
    ax[1].legend(fontsize=8)
    ax[2].plot(t, n_corners, "tab:blue", lw=0.8)
    ax[2].set_ylabel("corners in contact")
    ax[2].set_xlabel("time [s]")
    fig.suptitle(f"{args.style} {args.steps} steps: ZMP and support polygon, every tick")
    fig.tight_layout()
    fig.savefig(out / "zmp_audit.png", dpi=90)


if __name__ == "__main__":
    main()
