"""Progress from inside the compiled loop: one host call per report period with the whole
batch, plain lines for a log, and results bit for bit as without it."""

from __future__ import annotations

import io

import jax
import jax.numpy as jnp
import numpy as np

from mjx_landing.sim import progress


def _walk(report: bool):
    """A vmapped scan shaped like the rollout: state, tick index, failures."""

    def sim(x):
        def body(c, tick):
            t = tick.astype(jnp.float32) * 1e-3
            z = progress.report(tick, t, x > 1.5) if report else 0.0  # "failed": x0 > 1.5
            return c + 0.001 * jnp.sin(c) + z, None

        return jax.lax.scan(body, x, jnp.arange(3 * progress.PERIOD_TICKS))[0]

    return jax.jit(jax.vmap(sim))


def test_one_call_per_period_with_the_whole_batch():
    x = jnp.linspace(0.0, 3.0, 16)
    buf = io.StringIO()
    with progress.Progress(16, 3.0, "toy", stream=buf, line_every_s=0.0) as p:
        out = jax.block_until_ready(_walk(True)(x))
    assert p.reports == 3  # not 3 x 16: the batch arrives at once
    assert np.isclose(p.t_sim, 2.999)  # the last report, at tick 2999
    assert p.failed == 8  # linspace(0, 3, 16) has 8 values above 1.5
    lines = buf.getvalue().splitlines()
    assert len(lines) == 3 and lines[-1].startswith("toy: 3.0/3.0 s simulated")
    assert "failed so far" in lines[0] and "ETA" in lines[0]
    # the report adds exact zeros: the same numbers as the loop without it
    np.testing.assert_array_equal(np.asarray(out), np.asarray(_walk(False)(x)))


def test_no_active_progress_is_silent_and_lines_are_rate_limited(capsys):
    x = jnp.linspace(0.0, 1.0, 4)
    jax.block_until_ready(_walk(True)(x))  # nothing active: nothing printed
    assert capsys.readouterr().err == ""
    buf = io.StringIO()
    with progress.Progress(4, 3.0, "slow", stream=buf, line_every_s=3600.0) as p:
        jax.block_until_ready(_walk(True)(x))
    assert p.reports == 3 and p.lines == 1  # a log gets the first line, then one per hour
    assert progress.active() is None


def test_heartbeat_prints_while_a_block_runs():
    import time

    buf = io.StringIO()
    with progress.heartbeat("compiling", every_s=0.05, stream=buf):
        time.sleep(0.3)
    lines = buf.getvalue().splitlines()
    assert len(lines) >= 3 and all(line.startswith("compiling ... ") for line in lines)
    n = len(lines)
    time.sleep(0.15)
    assert len(buf.getvalue().splitlines()) == n  # stopped with the block
