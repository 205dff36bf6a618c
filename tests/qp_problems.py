"""Test problems for `mjx_landing.control.qp`: QPs shaped like the whole-body controller's.

`wbc_like_problem` builds QPs with the structure, scales and active sets of the
controller's momentum-based whole-body QP (n = 60: 28 joint-space accelerations qdd =
6 floating base + 22 joints, then 32 friction-pyramid intensities beta = 2 feet x 4 sole
corners x 4 pyramid edges). `reference_solution` solves any `QP` with qpsolvers in
float64 and checks that the reference solve succeeded.
"""

from __future__ import annotations

import numpy as np

from mjx_landing.control.qp import QP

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


# --------------------------------------------------------------- other test problems


def qpsolvers_problems() -> list[tuple[str, QP, np.ndarray | None]]:
    """qpsolvers' own sample problems as dense `QP`s: (name, problem, known x or None).

    `get_sparse_least_squares(20)` is converted to a dense QP (P = R'R, q = -R's).
    """
    import qpsolvers.problems as samples
    import scipy.sparse as spa

    def dense(v, vector=False):
        if v is None:
            return None
        v = v.toarray() if spa.issparse(v) else np.asarray(v, np.float64)
        return v.reshape(-1) if vector else v

    out = []
    for name in (
        "get_qpsut01",
        "get_qpsut02",
        "get_qpsut03",
        "get_qpsut04",
        "get_qpsut05",
        "get_qptest",
        "get_qpgurdu",
        "get_qpgurabs",
        "get_qpgureq",
    ):
        problem, solution = getattr(samples, name)()
        P, q, G, h, A, b, lb, ub = problem.unpack()
        A = dense(A)
        if A is not None and A.ndim == 1:
            A = A[None, :]  # qpsut04 has a flat A
        qp = QP(
            dense(P),
            dense(q, True),
            A,
            dense(b, True),
            dense(G),
            dense(h, True),
            dense(lb, True),
            dense(ub, True),
        )
        out.append((name[4:], qp, solution.x))
    R, s, G, h, A, b, lb, ub = samples.get_sparse_least_squares(20)
    R = dense(R)
    qp = QP(R.T @ R, -R.T @ s, dense(A), dense(b, True), dense(G), dense(h, True), lb, None)
    out.append(("sparse_least_squares", qp, None))
    return out


def pad_problem(qp: QP, n: int, m_eq: int, m_in: int) -> QP:
    """Embed `qp` in a larger one with the same solution on the first variables.

    Extra variables are fixed at 0 (lb == ub == 0, P_ii = 1), extra equality rows are zero
    rows with b = 0 (redundant), extra inequality rows have h = +inf (absent). None fields
    become zero-row blocks. Lets problems of different sizes share one compiled solver.
    """
    P, q, A, b, G, h, lb, ub = to_numpy64(qp)
    n0 = P.shape[0]
    A = np.zeros((0, n0)) if A is None else A
    b = np.zeros(0) if b is None else b
    G = np.zeros((0, n0)) if G is None else G
    h = np.zeros(0) if h is None else h
    lb = np.full(n0, -np.inf) if lb is None else lb
    ub = np.full(n0, np.inf) if ub is None else ub
    if n0 > n or A.shape[0] > m_eq or G.shape[0] > m_in:
        raise ValueError("pad_problem: target sizes are smaller than the problem")
    Pp = np.eye(n)
    Pp[:n0, :n0] = P
    Ap = np.zeros((m_eq, n))
    Ap[: A.shape[0], :n0] = A
    Gp = np.zeros((m_in, n))
    Gp[: G.shape[0], :n0] = G
    return QP(
        Pp,
        np.concatenate([q, np.zeros(n - n0)]),
        Ap,
        np.concatenate([b, np.zeros(m_eq - A.shape[0])]),
        Gp,
        np.concatenate([h, np.full(m_in - G.shape[0], np.inf)]),
        np.concatenate([lb, np.zeros(n - n0)]),
        np.concatenate([ub, np.zeros(n - n0)]),
    )


def with_redundant_equalities(qp: QP) -> QP:
    """Append a duplicate of the first equality row and a zero row with b = 0."""
    P, q, A, b, G, h, lb, ub = qp
    A2 = np.concatenate([A, A[:1], np.zeros((1, A.shape[1]), A.dtype)])
    b2 = np.concatenate([b, b[:1], np.zeros(1, b.dtype)])
    return QP(P, q, A2, b2, G, h, lb, ub)


def perturb(qp: QP, rng: np.random.Generator, eps: float = 0.01) -> QP:
    """The next control tick: P, q, b changed by a relative `eps` (P stays PSD: S P S)."""
    n = qp.P.shape[0]
    S = 1.0 + eps * rng.standard_normal(n)
    return qp._replace(
        P=(S[:, None] * qp.P * S[None, :]).astype(qp.P.dtype),
        q=(qp.q * (1.0 + eps * rng.standard_normal(n))).astype(qp.q.dtype),
        b=(qp.b * (1.0 + eps * rng.standard_normal(qp.b.shape))).astype(qp.b.dtype),
    )


def kkt_problem(rng: np.random.Generator, n: int = 8, m_eq: int = 2, m_in: int = 5):
    """A QP built backwards from its KKT point, with strict complementarity margins.

    Returns (qp, x, y, z, z_box). Two G rows are active (z >= 0.5), the others have
    slack >= 0.5; variable 0 sits on its lower bound, variable 1 on its upper bound
    (|z_box| >= 0.5), variable 2 is fixed (lb == ub), the rest are strictly inside.
    The active set therefore survives perturbations of q and b of size << 0.5, which is
    what finite differences of the solution need.
    """
    M = rng.standard_normal((n, n))
    P = M.T @ M / n + np.eye(n)
    A = rng.standard_normal((m_eq, n))
    G = rng.standard_normal((m_in, n))
    x = rng.uniform(-1.0, 1.0, n)
    y = rng.standard_normal(m_eq)
    z = np.zeros(m_in)
    z[:2] = rng.uniform(0.5, 2.0, 2)
    slack = np.zeros(m_in)
    slack[2:] = rng.uniform(0.5, 2.0, m_in - 2)
    lb = x - rng.uniform(0.5, 2.0, n)
    ub = x + rng.uniform(0.5, 2.0, n)
    z_box = np.zeros(n)
    lb[0], z_box[0] = x[0], -rng.uniform(0.5, 2.0)
    ub[1], z_box[1] = x[1], rng.uniform(0.5, 2.0)
    lb[2] = ub[2] = x[2]
    z_box[2] = rng.standard_normal()
    lb[3] = -np.inf  # an infinite bound on a free variable
    q = -(P @ x + A.T @ y + G.T @ z + z_box)
    qp = QP(P, q, A, A @ x, G, G @ x + slack, lb, ub)
    return qp, x, y, z, z_box


def stack(problems, dtype) -> QP:
    """Batch same-shaped problems along a new leading axis (numpy, `dtype`)."""
    return QP(*(np.stack([np.asarray(p[i], dtype) for p in problems]) for i in range(8)))


def pad_duals(sol, qp: QP, n: int, m_eq: int, m_in: int):
    """(x, y, z, z_box) of a qpsolvers solution of `qp`, padded like `pad_problem`."""
    P, q, A, b, G, h, lb, ub = qp
    n0 = P.shape[0]
    me = 0 if A is None else A.shape[0]
    mi = 0 if G is None else G.shape[0]

    def pad(v, k, size):
        v = np.zeros(0) if v is None or k == 0 else np.asarray(v, np.float64).reshape(-1)
        return np.concatenate([v, np.zeros(size - v.shape[0])])

    return pad(sol.x, n0, n), pad(sol.y, me, m_eq), pad(sol.z, mi, m_in), pad(sol.z_box, n0, n)
