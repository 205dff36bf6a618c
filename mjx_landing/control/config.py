"""The whole-body controller's settings (`WBCConfig`): gains, weights and solver knobs.

Plain Python (no JAX), so that a sweep's ``[controller]`` table is checked before JAX
starts; `control.wbc` builds and solves the QP with them.
"""

from __future__ import annotations

from dataclasses import dataclass, fields

from mjx_landing.errors import InvalidConfig

__all__ = ["FACTORS", "MAX_GAIN_OR_WEIGHT", "MAX_SWING_BANDWIDTH", "WBCConfig"]

#: How the QP's inverse Cholesky factors may be computed (`qp.Settings.factor`).
FACTORS = ("xla", "pallas", "pallas-interpret", "auto")


def _backend() -> str:
    import jax  # only for qp_factor = "pallas", which needs a GPU

    return jax.default_backend()


@dataclass(frozen=True)
class WBCConfig:
    """Gains and weights of the whole-body QP. Units: 1/s^2 (kp), 1/s (kd)."""

    friction: float = 0.6  # pyramid coefficient the QP assumes (simulated friction is 1.0)
    com_kp: float = 60.0
    com_kd: float = 16.0
    angmom_kd: float = 2.0  # 1/s, angular momentum damping k_dot = -angmom_kd k
    trunk_kp: float = 200.0
    trunk_kd: float = 30.0
    foot_kp: float = 600.0  # eq. (4) K_p, translational
    foot_kd: float = 50.0  # eq. (4) K_v
    foot_kp_rot: float = 400.0
    foot_kd_rot: float = 40.0
    # Bandwidth factor b of the swing-foot task (4): K_p b^2 and K_v b, translation and
    # rotation, so the damping ratio stays. The paper gives no swing-foot gains; the
    # "paper" setup (sweeps/setups/paper.toml) sets b by a calibration rule.
    swing_bandwidth: float = 1.0
    stance_kd: float = 20.0  # 1/s, damps stance-foot drift in the zero-acceleration rows
    posture_kp: float = 50.0
    posture_kd: float = 10.0
    # W1 (per task row, in acceleration units) and W2 (regularization): four orders.
    w_com: float = 10.0
    w_angmom: float = 0.5
    w_trunk: float = 3.0
    w_foot: float = 30.0
    w_posture: float = 0.05
    w_reg_qdd: float = 1e-4
    w_reg_beta: float = 1e-6  # beta in N
    joint_limit_horizon: float = 0.05  # s, joint limits as acceleration bounds
    # Interior-point iterations per tick, warm-started (`qp`). 4 from engine version 2
    # on (engine 1: 5): with 4, Table II at 1,000 terrains per experiment keeps its
    # verdicts as closely as two runs with 5 on two devices agree (reports/
    # table2_gpu_h100_n1000_fast), and with qp_split the loop runs 1.22x faster on an H100.
    qp_iterations: int = 4
    # Gondzio correctors per iteration, and how many iterations one step of the solver's
    # scan runs (qp.Settings.correctors, .unroll): speed knobs, measured by
    # benchmarks/profile_scan.py.
    qp_correctors: int = 1
    qp_unroll: int = 1
    # Factor the QP's Newton matrix as its qdd and beta blocks (qp.Settings.split): the
    # cost has no qdd-beta cross terms, so two Choleskys of 28 and 32 replace one of 60.
    # The same Newton step up to rounding; the default from engine version 2 on.
    qp_split: bool = True
    # The paper clips the torque of (3) to the actuator limits (as `torques` does); as
    # 2 nu = 44 inequality rows in the QP they roughly halve the solver's speed (Schur
    # complement of 62 instead of 18 rows), so they are off by default.
    torque_limits_in_qp: bool = False
    # How the QP's inverse Cholesky factors are computed (qp.Settings.factor): "auto" is
    # one Pallas (Triton) kernel per factorization on a GPU (`cholinv`; with it the loop
    # runs 1.09x faster on an H100 at batch 16384 and the controller takes 49 % of it
    # instead of 53 %, reports/bench/pallas_cholinv_h100_16384.log) and XLA's Cholesky
    # and triangular inverse on a CPU; "xla" and "pallas" force one ("pallas" needs a
    # GPU); "pallas-interpret" runs the kernel through Pallas' interpreter on any backend
    # (slow; for checks). The default from engine version 3 on.
    qp_factor: str = "auto"
    # Exact derivative of the unrolled QP (qp.Settings.unrolled_gradient) for gradient
    # tuning; the simulated values are the same either way.
    qp_unrolled_gradient: bool = False

    def changed(self) -> dict:
        """The fields that differ from the defaults, by name in field order (what a sweep
        records as its ``[controller]`` table)."""
        default = WBCConfig()
        return {
            f.name: getattr(self, f.name)
            for f in fields(self)
            if getattr(self, f.name) != getattr(default, f.name)
        }

    def __post_init__(self) -> None:
        for name, value in self.__dict__.items():
            if name in ("torque_limits_in_qp", "qp_unrolled_gradient", "qp_split"):
                if not isinstance(value, bool):
                    raise InvalidConfig(f"WBCConfig.{name} must be True or False, got {value!r}.")
            elif name == "qp_factor":
                if value not in FACTORS:
                    raise InvalidConfig(
                        f"WBCConfig.qp_factor must be one of {', '.join(FACTORS)}, got {value!r}."
                    )
                if value == "pallas" and _backend() != "gpu":
                    raise InvalidConfig(
                        "WBCConfig.qp_factor='pallas' runs a Triton kernel and needs a GPU; "
                        f"JAX's backend here is {_backend()!r}: leave qp_factor "
                        "out (auto) or set it to xla."
                    )
            elif name == "swing_bandwidth":
                if (
                    isinstance(value, bool)
                    or not isinstance(value, int | float)
                    or not 0.0 < value <= MAX_SWING_BANDWIDTH
                ):
                    raise InvalidConfig(
                        f"WBCConfig.swing_bandwidth must be a factor within (0, "
                        f"{MAX_SWING_BANDWIDTH:g}], got {value!r}."
                    )
            elif name in _COUNT_BOUNDS:
                low, high = _COUNT_BOUNDS[name]
                if (
                    not isinstance(value, int)
                    or isinstance(value, bool)
                    or not low <= value <= high
                ):
                    raise InvalidConfig(
                        f"WBCConfig.{name} must be an integer within {low}..{high}, got {value!r}."
                    )
            elif (
                isinstance(value, bool | str)
                or not isinstance(value, int | float)
                or not (0.0 <= float(value) <= MAX_GAIN_OR_WEIGHT)
            ):
                raise InvalidConfig(
                    f"WBCConfig.{name} must be a number within 0..{MAX_GAIN_OR_WEIGHT:g}, got "
                    f"{value!r}."
                )


#: Iteration counts a controller may have: at least one QP iteration (0 would return the
#: start point as a solution), at most what any QP here needs many times over.
_COUNT_BOUNDS = {"qp_iterations": (1, 100), "qp_correctors": (0, 10), "qp_unroll": (1, 100)}
#: Largest gain or weight: far above any used (1e4 at most), small enough that float32
#: products of it stay finite.
MAX_GAIN_OR_WEIGHT = 1e9
#: Largest swing-foot bandwidth factor: K_p grows with its square.
MAX_SWING_BANDWIDTH = 10.0
