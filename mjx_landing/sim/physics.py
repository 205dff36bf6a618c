"""The two MJX implementations that can step the closed loop: JAX (default) and Warp.

The rollout splits every physics step around the controller (`rollout.pre_control` /
`rollout.post_control`), as MuJoCo C's ``mj_step1`` / ``mj_step2`` do. MJX's JAX
implementation exposes the stages one by one; its Warp implementation (MuJoCo Warp
behind a JAX FFI call) exposes only a whole ``forward`` and ``step``. MuJoCo Warp itself
has ``step1`` and ``step2``, and MJX's generated FFI wrapper of ``step`` passes every
model and data field in and out and ends in one call of MuJoCo Warp's ``step``:
`_warp_phase` builds the same wrapper with that call replaced by ``step1`` or
``step2`` (a copy of the wrapper function with another module namespace; no generated
code is copied), so each half is one FFI call with the whole state, batched by MJX's
own vmap rule.

What differs between the two for the loop:

- contacts: the JAX implementation has one contact list per rollout (every candidate
  pair); Warp has one buffer for all rollouts of the batch (``naconmax`` in all), not
  split per rollout under vmap. The controller's sole-sphere contacts therefore come
  from MuJoCo contact sensors on a Warp model (`plant.model`: ``impl = "warp"`` adds
  them), read from the last step's sensor data like the force/torque readings;
- ``step1`` zeroes the sensor data, so the readings of the last step (force/torque,
  those contacts) are kept from the end of ``step2`` (`readings`);
- Warp's contact buffer and its constraint-row fields other than per-rollout ones are
  shared by the batch: freezing a failed rollout (`keep`) selects only per-rollout
  fields.

Warp is optional (the ``warp`` extra, warp-lang); `require_warp` says how to get it.
Gradients (`tuning.grad`) use the JAX implementation.
"""

from __future__ import annotations

import functools
import importlib.util
import types

import jax
import jax.numpy as jnp
import mujoco
from mujoco import mjx

from mjx_landing.errors import InvalidConfig
from mjx_landing.plant.params import PHYSICS_IMPLS as IMPLS


def warp_available() -> bool:
    """Whether MJX's Warp implementation can run here (warp-lang importable)."""
    return importlib.util.find_spec("warp") is not None


def require_warp() -> None:
    """Raise `InvalidConfig` (before any compile) when Warp physics cannot run here."""
    if not warp_available():
        raise InvalidConfig(
            "physics impl = warp needs warp-lang: pip install 'mjx-landing[warp]' (or use "
            "impl = jax)."
        )


def check_impl(impl: str) -> str:
    if impl not in IMPLS:
        raise InvalidConfig(f"physics impl must be one of {', '.join(IMPLS)}, got {impl!r}.")
    if impl == "warp":
        require_warp()
    return impl


def is_warp(m) -> bool:
    """Whether an ``mjx.Model`` (or Data) is of the Warp implementation."""
    return getattr(m, "impl", None) == mjx.Impl.WARP


def _rebound(fn, **names):
    """A copy of function ``fn`` whose module globals have ``names`` replaced."""
    g = dict(fn.__globals__)
    g.update(names)
    out = types.FunctionType(fn.__code__, g, fn.__name__, fn.__defaults__, fn.__closure__)
    out.__annotations__ = dict(fn.__annotations__)
    out.__kwdefaults__ = fn.__kwdefaults__
    return out


@functools.cache
def _warp_phase(name: str):
    """``mjx``-level (m, d) -> d of MuJoCo Warp's ``step1`` or ``step2``, vmappable."""
    from mujoco.mjx.third_party import mujoco_warp
    from mujoco.mjx.warp import ffi
    from mujoco.mjx.warp import forward as mjxw_forward

    inner = getattr(mujoco_warp, name)
    raw = mjxw_forward._step_shim.__wrapped__
    shim = ffi.format_args_for_warp(_rebound(raw, mjwarp=types.SimpleNamespace(step=inner)))
    impl = _rebound(mjxw_forward._step_jax_impl, _step_shim=shim)

    @jax.custom_batching.custom_vmap
    @ffi.marshal_jax_warp_callable
    def phase(m, d):
        return impl(m, d)

    @phase.def_vmap
    @ffi.marshal_custom_vmap
    def _phase_vmap(axis_size, is_batched, m, d):
        return phase(m, d), is_batched[1]

    from mujoco.mjx._src import support

    # MJX 4.1 keeps Warp's orientations as quaternions and derives its public matrices
    # from them after a step (earlier versions write the matrices themselves).
    sync = getattr(support, "sync_warp_xmat", lambda d: d)

    def call(m, d):
        return sync(phase(m, d))

    return call


def warp_step1(m, d):
    """Position and velocity stages (MuJoCo Warp ``step1``): `rollout.pre_control`."""
    return _warp_phase("step1")(m, d)


def warp_step2(m, d):
    """Actuation, acceleration, constraint solve, acceleration sensors and integration
    (MuJoCo Warp ``step2``): `rollout.post_control`."""
    return _warp_phase("step2")(m, d)


def readings(d):
    """What the last physics step's sensors saw, for `robot.measure_mjx`: the JAX
    implementation's contact list, or the Warp data's sensor data (force/torque and the
    sole-sphere contact sensors), taken before ``step1`` zeroes it."""
    return d.sensordata if is_warp(d) else d._impl.contact


def _shared(path) -> bool:
    """Whether the Warp data field at tree ``path`` is one for the whole batch (the
    contact buffer), not one per rollout."""
    from mujoco.mjx.warp import ffi
    from mujoco.mjx.warp import types as mjxw_types

    return ffi._get_mapping_from_tree_path(path, mjxw_types._BATCH_DIM["Data"]) is False


def keep(ok, new, old):
    """``where(ok, new, old)`` over a rollout's physics carry (data, readings).

    On Warp data the fields shared by the batch (the contact buffer) are taken from
    ``new``: a select would give them a rollout axis they cannot have. They hold no
    rollout's state: the next ``step1`` recomputes them from the kept positions.
    """
    d_new, r_new = new
    d_old, r_old = old
    sel = lambda a, b: jnp.where(ok, a, b)  # noqa: E731
    r = jax.tree_util.tree_map(sel, r_new, r_old)
    if not is_warp(d_new):
        return jax.tree_util.tree_map(sel, d_new, d_old), r

    def pick(path, a, b):
        return a if _shared(path) else sel(a, b)

    return jax.tree_util.tree_map_with_path(pick, d_new, d_old), r


def broadcast(d, B: int):
    """A batch of B copies of one rollout's data (Warp's shared fields stay single)."""
    warp = is_warp(d)
    return jax.tree_util.tree_map_with_path(
        lambda p, a: a if warp and _shared(p) else jnp.broadcast_to(a, (B,) + a.shape), d
    )


def put_data(m_c: mujoco.MjModel, d_c: mujoco.MjData, impl: str, batch: int, device=None):
    """``mjx.put_data`` of one rollout's data for a batch of ``batch`` rollouts.

    Warp allocates contacts for the whole batch together (``naconmax``) and constraint
    rows per rollout (``njmax``); its defaults overflow past a few rollouts, and then it
    drops contacts (the robot falls through the ground). It gets what the JAX
    implementation allocates per rollout (every candidate pair), for every rollout.
    """
    if impl == "jax":
        return mjx.put_data(m_c, d_c, device=device)
    dj = mjx.put_data(m_c, d_c, impl="jax")._impl
    ncon, nefc = int(dj.contact.dist.shape[0]), int(dj.efc_J.shape[0])
    return mjx.put_data(
        m_c, d_c, impl="warp", device=device, naconmax=batch * max(ncon, 1), njmax=max(nefc, 1)
    )


# The batched model fields of a terrain batch (`terrain.batch_model`).
TERRAIN_FIELDS = ("geom_pos", "geom_quat")


def vmap_warp(fn, rest_axes=(None, 0), n_out: int = 3, fields=TERRAIN_FIELDS):
    """``jax.vmap(fn)`` over (model, d0, *rest) for a Warp model and data: what the JAX
    path writes as ``in_axes=(model axes, 0, *rest_axes)``, the schedule and variant by
    default. An axes tree shaped like a Warp ``mjx.Model`` or ``mjx.Data`` cannot hold
    None (MJX's pytrees make a None field static), so the model goes in unbatched with
    each rollout's ``fields`` put into it inside the vmap, and the data goes as its list
    of leaves, with None on the fields the batch shares (`_shared`). ``n_out``: fn
    returns a tuple of that many, the last of them data (`rollout.make_simulate`: met,
    log, final data), returned the same way; 0: one array with the rollout axis."""

    def batched(m, d0, *rest):
        per = {k: getattr(m, k) for k in fields}
        with_path, tree = jax.tree_util.tree_flatten_with_path(d0)
        leaves = [leaf for _, leaf in with_path]
        axes = [None if _shared(p) else 0 for p, _ in with_path]

        def one(f, d_leaves, *r):
            out = fn(m.tree_replace(f), tree.unflatten(d_leaves), *r)
            if not n_out:
                return out
            return (*out[:-1], jax.tree_util.tree_leaves(out[-1]))

        out_axes = (*(0,) * (n_out - 1), axes) if n_out else 0
        out = jax.vmap(one, in_axes=(0, axes, *rest_axes), out_axes=out_axes)(per, leaves, *rest)
        if not n_out:
            return out
        return (*out[:-1], tree.unflatten(out[-1]))

    return batched
