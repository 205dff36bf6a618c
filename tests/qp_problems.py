"""Test problems for `mjx_landing.qp`: the whole-body-controller-shaped family and references.

`wbc_like_problem` builds QPs with the structure, scales and active sets of the
controller's momentum-based whole-body QP (n = 60: 28 joint-space accelerations qdd =
6 floating base + 22 joints, then 32 friction-pyramid intensities beta = 2 feet x 4 sole
corners x 4 pyramid edges). `reference_solution` solves any `QP` with qpsolvers in
float64 and checks that the reference solve succeeded.
"""

from __future__ import annotations

import numpy as np

from mjx_landing.qp import QP

N_BASE = 6
N_JOINT = 22
N_QDD = N_BASE + N_JOINT  # 28
N_FEET = 2
N_CORNERS = 4
N_EDGES = 4
N_BETA = N_FEET * N_CORNERS * N_EDGES  # 32
N_VAR = N_QDD + N_BETA  # 60
LEG_JOINTS = (range(0, 6), range(6, 12))  # joint columns (after the base) of each leg
GRAVITY = 9.81


def _skew(r):
    return np.array([[0.0, -r[2], r[1]], [r[2], 0.0, -r[0]], [-r[1], r[0], 0.0]])


def _loguniform(rng, lo, hi, size=None):
    return np.exp(rng.uniform(np.log(lo), np.log(hi), size))


def _unit(v):
    return v / np.linalg.norm(v)


def wbc_like_problem(
    rng: np.random.Generator,
    n_stance: int = 1,
    dtype=np.float64,
    *,
    torque_limits: bool = False,
) -> QP:
    """A random QP shaped like the whole-body controller's (numpy arrays of `dtype`).

    Variables x = [qdd (28); beta (32)]. Equalities: 6 floating-base rows of the
    equations of motion, M_B qdd - J_B' U beta = -h_B, then 6 rows per stance foot,
    J_foot qdd = -Jdot qdot (m_eq = 6 + 6 n_stance). Cost: weighted task least squares
    (centroidal momentum rate 6 rows w=10, trunk orientation 3 rows w~1, swing foot 6
    rows w~1 in single stance, posture 22 rows w in 1e-3..1e-2) plus a diagonal
    regularization in 1e-6..1e-4 on every variable, so P is positive definite with
    weights over 4 orders of magnitude. Bounds: beta >= 0 on stance feet (ub = +inf),
    beta fixed at 0 on the swing foot (lb == ub == 0), qdd free (+-inf). Inequalities
    G: +-qdd_joint <= limit (44 rows; limits are low enough that some are active),
    optionally +-tau <= tau_max (44 more rows) with tau = M_J qdd + h_J - J_J' U beta.
    The desired centroidal wrench asks for large moments, so some beta are 0 at the
    optimum.

    Args:
      rng: numpy Generator.
      n_stance: 1 (left foot in contact, right swinging) or 2.
      dtype: numpy dtype of the arrays.
      torque_limits: append the 44 torque-limit rows to G.
    """
    if n_stance not in (1, 2):
        raise ValueError(f"n_stance must be 1 or 2, got {n_stance}")
    mass = rng.uniform(30.0, 70.0)

    # Joint-space mass matrix, SPD with realistic scales: base translation ~ total mass,
    # base rotation ~ 2 kg m^2, joints 0.05..1 kg m^2, strongly coupled.
    scale = np.concatenate([[mass] * 3, [2.0] * 3, rng.uniform(0.05, 1.0, N_JOINT)])
    B = rng.standard_normal((N_QDD, N_QDD))
    S = np.sqrt(scale)
    M = S[:, None] * (B @ B.T / N_QDD + 0.2 * np.eye(N_QDD)) * S[None, :]
    M[:3, :3] = mass * np.eye(3)  # the base's linear block is exactly m I
    M = 0.5 * (M + M.T)
    M += 1e-3 * np.eye(N_QDD) * scale  # keep it SPD after overwriting the block
    h_bias = np.concatenate(
        [
            [0.0, 0.0, mass * GRAVITY],
            rng.normal(0.0, 2.0, 3),
            rng.normal(0.0, 5.0, N_JOINT),
        ]
    )

    # Contacts: 4 sole corners per foot, tilted normals (uneven ground), friction mu.
    feet = []
    for foot in range(N_FEET):
        centre = np.array([rng.normal(0, 0.05), 0.1 if foot == 0 else -0.1, -0.9])
        normal = _unit(np.array([*rng.normal(0.0, 0.1, 2), 1.0]))
        t1 = _unit(np.cross(normal, [0.0, 1.0, 0.0]))
        t2 = np.cross(normal, t1)
        mu = rng.uniform(0.4, 1.0)
        U = np.stack([_unit(normal + mu * s * t) for t in (t1, t2) for s in (1, -1)], 1)
        J_leg = rng.normal(0.0, 0.4, (6, 6))  # the foot's dependence on its leg joints
        corners = []
        for cx in (0.1, -0.1):
            for cy in (0.05, -0.05):
                r = centre + np.array([cx, cy, 0.0])
                Jc = np.zeros((3, N_QDD))
                Jc[:, :3] = np.eye(3)
                Jc[:, 3:6] = -_skew(r)  # point velocity = v + w x r
                Jc[:, N_BASE + LEG_JOINTS[foot].start : N_BASE + LEG_JOINTS[foot].stop] = (
                    J_leg[:3] + _skew(r - centre).T @ J_leg[3:]
                )
                corners.append((Jc, U))
        Jf = np.zeros((6, N_QDD))
        Jf[:3, :3] = np.eye(3)
        Jf[:3, 3:6] = -_skew(centre)
        Jf[3:, 3:6] = np.eye(3)
        Jf[:, N_BASE + LEG_JOINTS[foot].start : N_BASE + LEG_JOINTS[foot].stop] = J_leg
        feet.append((Jf, corners))

    # J' U: generalized force (28) per unit intensity (32).
    JtU = np.zeros((N_QDD, N_BETA))
    k = 0
    for _, corners in feet:
        for Jc, U in corners:
            JtU[:, k : k + N_EDGES] = Jc.T @ U
            k += N_EDGES
    stance = [True, n_stance == 2]  # left always in stance

    # Equalities.
    A_rows = [np.concatenate([M[:N_BASE], -JtU[:N_BASE]], 1)]
    b_rows = [-h_bias[:N_BASE]]
    for foot, (Jf, _) in enumerate(feet):
        if stance[foot]:
            A_rows.append(np.concatenate([Jf, np.zeros((6, N_BETA))], 1))
            b_rows.append(rng.normal(0.0, 0.5, 6))  # -Jdot qdot
    A = np.concatenate(A_rows)
    b = np.concatenate(b_rows)

    # Tasks: rows of A_ob x ~ b_ob with weights W1.
    tasks = []
    # Centroidal momentum rate, per unit mass (m/s^2 and rad/s^2-like units): ask for a
    # wrench that needs large moments so that some corners unload (beta = 0).
    Ag = np.concatenate([M[:N_BASE], np.zeros((N_BASE, N_BETA))], 1) / mass
    tasks.append((Ag, rng.normal(0.0, [1.0, 1.0, 1.5, 4.0, 4.0, 1.0]), 10.0 * np.ones(6)))
    # Trunk orientation.
    Jt = np.zeros((3, N_VAR))
    Jt[:, 3:6] = np.eye(3)
    Jt[:, N_BASE + 12 : N_BASE + 15] = rng.normal(0.0, 0.2, (3, 3))
    tasks.append((Jt, rng.normal(0.0, 3.0, 3), _loguniform(rng, 0.3, 3.0, 3)))
    # Swing foot.
    if n_stance == 1:
        Js = np.concatenate([feet[1][0], np.zeros((6, N_BETA))], 1)
        tasks.append((Js, rng.normal(0.0, 5.0, 6), _loguniform(rng, 0.3, 3.0, 6)))
    # Posture (PD on every joint); targets large enough that some limits are active.
    Jp = np.zeros((N_JOINT, N_VAR))
    Jp[:, N_BASE:N_QDD] = np.eye(N_JOINT)
    tasks.append((Jp, rng.normal(0.0, 20.0, N_JOINT), _loguniform(rng, 1e-3, 1e-2, N_JOINT)))

    A_ob = np.concatenate([t[0] for t in tasks])
    b_ob = np.concatenate([t[1] for t in tasks])
    W1 = np.concatenate([t[2] for t in tasks])
    W2 = _loguniform(rng, 1e-6, 1e-4, N_VAR)
    P = A_ob.T @ (W1[:, None] * A_ob) + np.diag(W2)
    P = 0.5 * (P + P.T)
    q = -A_ob.T @ (W1 * b_ob)

    # Inequalities: joint acceleration limits, optionally torque limits.
    qdd_max = rng.uniform(5.0, 25.0, N_JOINT)
    Gq = np.zeros((N_JOINT, N_VAR))
    Gq[:, N_BASE:N_QDD] = np.eye(N_JOINT)
    G_rows, h_rows = [Gq, -Gq], [qdd_max, qdd_max]
    if torque_limits:
        tau_max = rng.uniform(80.0, 300.0, N_JOINT)
        Gt = np.concatenate([M[N_BASE:], -JtU[N_BASE:]], 1)  # tau = Gt x + h_J
        G_rows += [Gt, -Gt]
        h_rows += [tau_max - h_bias[N_BASE:], tau_max + h_bias[N_BASE:]]
    G = np.concatenate(G_rows)
    h = np.concatenate(h_rows)

    lb = np.concatenate([np.full(N_QDD, -np.inf), np.zeros(N_BETA)])
    ub = np.full(N_VAR, np.inf)
    if n_stance == 1:
        ub[N_QDD + N_CORNERS * N_EDGES :] = 0.0  # swing foot: lb == ub == 0

    return QP(*(np.asarray(v, dtype) for v in (P, q, A, b, G, h, lb, ub)))


def to_numpy64(qp: QP) -> QP:
    return QP(*(None if v is None else np.asarray(v, np.float64) for v in qp))


def reference_solution(qp: QP, solver: str = "proxqp"):
    """qpsolvers' float64 solution of `qp`; raises if the reference solve failed.

    proxqp is run to 1e-12 so that its own error is far below every test tolerance.
    quadprog (an exact active-set method) fails on lb == ub written as two opposite
    inequalities, so fixed variables are passed to it as equality rows; its `z_box` is
    then rebuilt from those rows' multipliers.
    """
    import qpsolvers

    P, q, A, b, G, h, lb, ub = to_numpy64(qp)
    n = P.shape[0]
    fixed = np.zeros(n, bool)
    if solver == "quadprog" and lb is not None and ub is not None:
        fixed = lb == ub
        if fixed.any():
            A = np.zeros((0, n)) if A is None else A
            b = np.zeros(0) if b is None else b
            m_eq = A.shape[0]
            A = np.concatenate([A, np.eye(n)[fixed]])
            b = np.concatenate([b, lb[fixed]])
            lb, ub = np.where(fixed, -np.inf, lb), np.where(fixed, np.inf, ub)
    problem = qpsolvers.Problem(P, q, G, h, A, b, lb, ub)
    kwargs = {"eps_abs": 1e-12, "eps_rel": 0.0, "max_iter": 100_000} if solver == "proxqp" else {}
    sol = qpsolvers.solve_problem(problem, solver=solver, **kwargs)
    if not sol.found or sol.x is None or not np.all(np.isfinite(sol.x)):
        raise RuntimeError(f"reference {solver} solve failed")
    if fixed.any():
        z_box = np.zeros(n) if sol.z_box is None else sol.z_box.copy()
        z_box[fixed] += sol.y[m_eq:]
        sol.y, sol.z_box = sol.y[:m_eq], z_box
    return sol


def relative_error(x, x_ref) -> float:
    x = np.asarray(x, np.float64)
    return float(np.linalg.norm(x - x_ref) / max(np.linalg.norm(x_ref), 1e-300))
