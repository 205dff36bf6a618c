"""Shared test settings. Compiled functions live in fixtures that pytest keeps per module
or for the whole run."""

import os

# The CLI keeps compiled programs in a persistent cache under the user's home; tests
# that call it in-process must neither write there nor depend on what a run left there.
os.environ["MJX_LANDING_CACHE_DIR"] = ""

import pytest  # noqa: E402

import mjx_landing  # noqa: E402, F401  (sets PJRT_NPROC before any test imports jax)

#: The rollout of `short_walk` that starts in a broken state.
BROKEN = 2


@pytest.fixture(scope="session")
def short_walk():
    """A 1-step (+ closing step) FF walk: setup, a single compiled rollout, and one run of
    the vmapped rollout over 5 robots (a batch run takes about 2 minutes on 2 CPU cores,
    so test_walk's batch tests and test_impact_metrics' flat-ground check share it):
    rollouts 0, 1, 3, 4 start from `home` with small joint perturbations, rollout
    `BROKEN` with absurd joint speeds (it diverges at once)."""
    import jax
    import jax.numpy as jnp
    import numpy as np

    from mjx_landing.sim import rollout
    from mjx_landing.sim.walk import WalkSetup

    s = WalkSetup.create("FF", 1, t_init=0.6, t_final=0.8)
    w = s.walker()
    sim = rollout.make_simulate(w)
    sched = rollout.pad_schedule(w, s.schedule)
    rng = np.random.default_rng(7)
    q = np.repeat(s.idx.q_home[None], 5, axis=0)
    q[:, 7:] += rng.normal(0, 0.01, (5, s.m_c.nq - 7))  # small joint perturbations
    d0 = s.initial_batch(q)
    qvel = np.zeros((q.shape[0], s.m_c.nv), np.float32)
    qvel[BROKEN, 6:] = 1e4
    d0 = d0.replace(qvel=jnp.asarray(qvel))
    batch = jax.jit(jax.vmap(sim, in_axes=(None, 0, None, None)))
    met, log, _ = batch(w.m, d0, sched, s.variant)
    single = jax.jit(sim)
    return s, w, sched, d0, single, met, log
