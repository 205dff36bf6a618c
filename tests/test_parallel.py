"""Scale-out: a batch sharded over local devices, a sweep split over worker processes.

Both run in subprocesses: forcing 4 CPU devices (``--xla_force_host_platform_device_count``)
must happen before JAX initializes, and jax.distributed needs one process per worker.
Kept cheap for CI: the sharding test compiles a small scan over an ``mjx.Model`` batched
like a terrain batch (not the whole controller, whose compile takes minutes on 2 cores);
the cluster test runs the real `mjx-landing sweep` command with a fake simulator.

The full check, the real `ChunkRunner` rollout sharded over 4 devices against one device,
compiles twice (~8 min here) and only runs with ``MJX_LANDING_REAL_SHARDING=1``.
"""

from __future__ import annotations

import json
import os
import socket
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from test_sweep import fake_metrics  # the same deterministic fake results

from mjx_landing import campaign
from mjx_landing.errors import InvalidConfig

ROOT = Path(__file__).resolve().parent.parent


def _env(**extra) -> dict:
    env = dict(os.environ)  # keeps PJRT_NPROC, set by mjx_landing (see its __init__)
    env.pop("XLA_FLAGS", None)
    env.update(JAX_PLATFORMS="cpu", PYTHONUNBUFFERED="1", **extra)
    return env


def _python(code: str, env: dict, timeout: float, cwd: Path = ROOT):
    return subprocess.run(
        [sys.executable, "-c", code],
        capture_output=True,
        text=True,
        timeout=timeout,
        env=env,
        cwd=cwd,
    )


# --------------------------------------------------------------------------- devices

SHARDING_CODE = textwrap.dedent(
    '''
    import json
    import jax
    import jax.numpy as jnp
    import mujoco
    import numpy as np
    from jax.sharding import PartitionSpec as P
    from mujoco import mjx

    from mjx_landing.sim import runner as experiment
    from mjx_landing.sim import sharding as parallel
    from mjx_landing.plant import terrain

    assert len(jax.devices()) == 4, jax.devices()
    m = mujoco.MjModel.from_xml_string("""
    <mujoco><worldbody>
      <geom name="floor" type="plane" size="2 2 0.1"/>
      <geom name="tile_0" type="box" size="0.15 0.1 0.05" pos="0 0.1 -0.05"/>
      <geom name="tile_1" type="box" size="0.15 0.1 0.05" pos="0.3 -0.1 -0.05"/>
      <body pos="0 0 0.5"><freejoint/><geom type="sphere" size="0.05"/></body>
    </worldbody></mujoco>""")
    ids = np.array([mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, f"tile_{i}") for i in (0, 1)])
    mx = mjx.put_model(m)
    B, N, T = 8, 6, 40  # compiled batch, jobs (padded to B, as ChunkRunner pads), ticks

    rng = np.random.default_rng(0)
    h = rng.uniform(0, 0.03, (B, 2))
    tx, ty = rng.uniform(-0.08, 0.08, (2, B, 2))
    h[N:], tx[N:], ty[N:] = h[0], tx[0], ty[0]  # padding rows repeat row 0
    mx_b, in_axes = terrain.batch_model(
        mx, ids, terrain.TerrainSample(h, tx, ty, h.max(1), np.abs(tx).max(1))
    )
    d1 = mjx.put_data(m, mujoco.MjData(m))
    d0 = jax.tree_util.tree_map(lambda a: jnp.broadcast_to(a, (B,) + a.shape), d1)
    sched = jnp.asarray(rng.normal(size=(T, 3)), jnp.float32)
    vp = {"gain": jnp.asarray(rng.uniform(0.5, 2, B), jnp.float32),
          "iters": jnp.asarray(rng.integers(1, 9, B), jnp.int32)}
    axes = (in_axes, 0, None, 0)

    def simulate(m, d, sched, vp):
        """A stand-in for rollout.make_simulate's function, with its argument structure."""
        tiles = jnp.asarray(ids)
        def tick(x, u):
            p = m.geom_pos[tiles]                      # batched model fields
            q = m.geom_quat[tiles]
            A = p.T @ p + q.T[:3, :3] @ q[:, :3] + (1.0 + m.geom_size[1, 2]) * jnp.eye(3)
            y = jax.scipy.linalg.cho_solve((jnp.linalg.cholesky(A), True), x + vp["gain"] * u)
            # a data-dependent loop: rows of a batch finish at different iterations
            y = jax.lax.while_loop(lambda c: c[0] < vp["iters"],
                                   lambda c: (c[0] + 1, jnp.tanh(c[1]) + 0.1 * u), (0, y))[1]
            return y, jnp.concatenate([y, q[0]])
        x, log = jax.lax.scan(tick, d.qpos[:3], sched)
        return {"x": x, "peak": jnp.abs(log).max()}, log, d.replace(qpos=d.qpos.at[:3].set(x))

    out = {}
    # One device: exactly ChunkRunner's path (jit of vmap, inputs on that device).
    one = jax.jit(jax.vmap(simulate, in_axes=axes))
    ref = jax.device_get(one(*jax.device_put((mx_b, d0, sched, vp), jax.devices()[0])))

    mesh = parallel.batch_mesh(jax.devices())
    sh = parallel.batch_shardings(axes, mesh)
    args = jax.device_put((mx_b, d0, sched, vp), sh)
    assert args[0].geom_pos.sharding.spec == P("batch"), args[0].geom_pos.sharding
    assert args[0].geom_quat.sharding.spec == P("batch")
    assert args[0].body_mass.sharding.is_fully_replicated
    assert args[1].qpos.sharding.spec == P("batch") and args[2].sharding.is_fully_replicated
    assert args[3]["iters"].sharding.spec == P("batch")
    assert args[0].geom_pos.addressable_shards[0].data.shape[0] == B // 4
    compiled = parallel.shard_vmap(simulate, axes, mesh).lower(*args).compile()
    txt = compiled.as_text()
    out["collectives"] = [k for k in ("all-gather", "all-reduce", "all-to-all",
                                      "collective-permute") if k in txt]
    res = compiled(*args)
    out["out_devices"] = len(res[1].sharding.device_set)
    res = jax.device_get(res)
    la, lb = jax.tree_util.tree_leaves(res), jax.tree_util.tree_leaves(ref)
    rows = lambda a: np.asarray(a, np.float64)[:N]  # the jobs' rows, padding dropped
    out["equal"] = all(np.array_equal(rows(a), rows(b), equal_nan=True) for a, b in zip(la, lb))
    out["max_abs_diff"] = max(float(np.max(np.abs(rows(a) - rows(b)), initial=0.0))
                              for a, b in zip(la, lb))
    out["rows_differ"] = float(np.ptp(rows(res[0]["x"])[:, 0]))

    r = experiment.ChunkRunner(6, devices=4, verbose=False)
    out["runner"] = [r.compiled_batch_size, len(r.devices)]
    out["runner_default"] = [experiment.ChunkRunner(8).compiled_batch_size,
                             len(experiment.ChunkRunner(8).devices)]
    out["runner_one"] = experiment.ChunkRunner(3, devices=[jax.devices()[2]]).compiled_batch_size
    try:
        experiment.ChunkRunner(4, devices=5)
        out["too_many"] = None
    except ValueError as e:
        out["too_many"] = str(e)
    print("RESULT " + json.dumps(out))
    '''
)


def test_batch_sharded_over_four_devices_equals_one_device():
    res = _python(
        SHARDING_CODE, _env(XLA_FLAGS="--xla_force_host_platform_device_count=4"), timeout=300
    )
    assert res.returncode == 0, res.stderr[-3000:]
    out = json.loads(res.stdout.split("RESULT ", 1)[1])
    assert out["collectives"] == []  # every device works on its own rows alone
    assert out["out_devices"] == 4
    assert out["rows_differ"] > 1e-3  # the rows are distinct, so a mix-up would show
    # Row for row. Measured: bitwise equal (max abs difference 0) on jaxlib 0.10.2 CPU;
    # the bound only allows float32 rounding (values are O(1)), far below a row mix-up.
    assert out["max_abs_diff"] <= 1e-5, out
    assert out["runner"] == [8, 4]  # 6 jobs over 4 devices: compiled batch rounded up to 8
    assert out["runner_default"] == [8, 4]  # default: every local device
    assert out["runner_one"] == 3
    assert "4 local device(s)" in out["too_many"]


REAL_CODE = textwrap.dedent(
    """
    import json, time
    import jax
    from mjx_landing.sim import runner as experiment
    from mjx_landing import campaign
    spec = campaign.SweepSpec.from_dict({
        "name": "par", "seed": 1, "terrains": 2, "steps": 1, "chunk_size": 4,
        "experiments": [{"name": "e", "terrain": "exp2",
                         "overrides": {"first_footstep": 1, "n_footsteps": 1}}],
        "variants": ["FF", "HS"]})
    jobs = campaign.expand(spec)
    out = {}
    for nd in (4, 1):
        t0 = time.perf_counter()
        r = experiment.ChunkRunner(4, devices=nd, verbose=False, experiments=spec.experiments,
                                   gait_overrides={"t_init": 0.6, "t_final": 0.8})
        out[nd] = r(jobs).to_dict(orient="list")
        out[f"{nd}_s"] = time.perf_counter() - t0
    print("RESULT " + json.dumps(out))
    """
)


@pytest.mark.slow
@pytest.mark.skipif(
    os.environ.get("MJX_LANDING_REAL_SHARDING") != "1",
    reason="compiles the full rollout twice (~8 min on 2 cores): set MJX_LANDING_REAL_SHARDING=1",
)
def test_chunk_runner_sharded_equals_one_device_real():
    res = _python(REAL_CODE, _env(XLA_FLAGS="--xla_force_host_platform_device_count=4"), 1800)
    assert res.returncode == 0, res.stderr[-3000:]
    out = json.loads(res.stdout.split("RESULT ", 1)[1])
    a, b = pd.DataFrame(out["4"]), pd.DataFrame(out["1"])
    exact = ["job", "success", "failure_mode", "steps_completed", "qp_failures", "severity",
             "max_height_m", "max_tilt_deg"]  # fmt: skip
    pd.testing.assert_frame_equal(a[exact], b[exact])
    # float32 closed loop: XLA's kernels round differently for a local batch of 1 (4
    # devices) and of 4 (one device); measured (jaxlib 0.10.2 CPU) at most 0.14 N of a
    # 591 N peak force and 3e-3 m/s of foot speed error on a robot that fell.
    rest = [c for c in a.columns if c not in exact]
    np.testing.assert_allclose(a[rest].to_numpy(float), b[rest].to_numpy(float), rtol=1e-2,
                               atol=5e-3)  # fmt: skip


# --------------------------------------------------------------------------- processes

SPEC = {
    "name": "cluster",
    "seed": 3,
    "terrains": 5,
    "steps": 2,
    "chunk_size": 4,
    "experiments": [{"name": "exp1"}, {"name": "exp2"}],
    "variants": ["FF", "HS"],
}  # 20 rollouts in 6 chunks (4, 4, 2 per experiment)

# A worker: the real `mjx-landing sweep` command, with a fake ChunkRunner (no compile)
# and a short jax.distributed heartbeat, so a killed worker stops the other in seconds.
WORKER_CODE = textwrap.dedent(
    """
    import json, os, signal, sys, types
    sys.path.insert(0, {tests!r})
    from test_parallel import fake_metrics
    import mjx_landing.sim
    import mjx_landing.cli as cli
    from mjx_landing.campaign import workers as parallel

    pid = int(sys.argv[sys.argv.index("--process-id") + 1])
    crash = os.environ.get("FAKE_CRASH", "")  # "worker:call:raise|kill"

    class FakeRunner:
        def __init__(self, batch_size, **kw):
            self.compiled_batch_size = batch_size
            self.calls = 0

        def __call__(self, jobs):
            if crash:
                w, k, how = crash.split(":")
                if int(w) == pid and int(k) == self.calls:
                    if how == "kill":
                        os.kill(os.getpid(), signal.SIGKILL)
                    raise RuntimeError("simulated failure")
            self.calls += 1
            with open(os.environ["CALLS_LOG"], "a") as f:
                f.write(json.dumps({{"pid": pid, "chunk": int(jobs.chunk.iloc[0])}}) + "\\n")
            return fake_metrics(jobs)

    # `from mjx_landing.sim import runner` in the CLI gets this (no MuJoCo import)
    fake = types.ModuleType("mjx_landing.sim.runner")
    fake.ChunkRunner = FakeRunner
    sys.modules["mjx_landing.sim.runner"] = mjx_landing.sim.runner = fake
    _init = parallel.init_distributed
    parallel.init_distributed = lambda c, **kw: _init(
        c, heartbeat_timeout_seconds=5, shutdown_timeout_seconds=30, **kw)
    sys.argv = ["mjx-landing"] + sys.argv[1:]
    raise SystemExit(cli.main(sys.argv[1:]))
    """
).format(tests=str(Path(__file__).resolve().parent))


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("localhost", 0))
        return s.getsockname()[1]


def _cluster(spec_file: Path, out: Path, calls: Path, crash: str = "", n: int = 2):
    port = _free_port()
    env = _env(CALLS_LOG=str(calls), FAKE_CRASH=crash)
    procs = [
        subprocess.Popen(
            [
                sys.executable,
                "-c",
                WORKER_CODE,
                "sweep",
                str(spec_file),
                "--out",
                str(out),
                "--num-processes",
                str(n),
                "--process-id",
                str(i),
                "--coordinator",
                f"localhost:{port}",
            ],
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
            env=env,
            cwd=ROOT,
        )  # fmt: skip
        for i in range(n)
    ]
    outs = [p.communicate(timeout=180) for p in procs]
    return [p.returncode for p in procs], outs


def _calls(path: Path) -> list[dict]:
    if not path.is_file():
        return []
    return [json.loads(line) for line in path.read_text().splitlines()]


@pytest.fixture(scope="module")
def reference(tmp_path_factory) -> pd.DataFrame:
    spec = campaign.SweepSpec.from_dict(SPEC, source="test")
    return campaign.run_sweep(spec, tmp_path_factory.mktemp("ref"), fake_metrics, progress=False)


def test_independent_workers_finalize_when_every_chunk_is_there(reference, tmp_path):
    spec = campaign.SweepSpec.from_dict(SPEC, source="test")
    assert campaign.worker_chunks(6, 1, 2) == [1, 3, 5]
    seen: list[int] = []

    def run(jobs):
        seen.append(int(jobs.chunk.iloc[0]))
        return fake_metrics(jobs)

    kw = dict(progress=False, num_processes=2)
    assert campaign.run_sweep(spec, tmp_path, run, process_id=0, **kw) is None
    assert seen == [0, 2, 4] and campaign.missing_chunks(tmp_path) == [1, 3, 5]
    assert not (tmp_path / "results.parquet").exists()
    df = campaign.run_sweep(spec, tmp_path, run, process_id=1, **kw)  # the last one finalizes
    assert seen == [0, 2, 4, 1, 3, 5]
    pd.testing.assert_frame_equal(df, reference)
    assert campaign.run_sweep(spec, tmp_path, run, process_id=0, **kw) is not None  # resumes
    assert seen == [0, 2, 4, 1, 3, 5]
    with pytest.raises(InvalidConfig, match="process_id"):
        campaign.run_sweep(spec, tmp_path, run, process_id=2, **kw)


def test_two_worker_cluster_equals_one_process_and_survives_a_killed_worker(reference, tmp_path):
    spec_file = tmp_path / "cluster.toml"
    spec_file.write_text(
        "\n".join(f"{k} = {json.dumps(v)}" for k, v in SPEC.items() if k != "experiments")
        + '\nexperiments = [{name = "exp1"}, {name = "exp2"}]\n'
    )
    out, calls = tmp_path / "out", tmp_path / "calls.jsonl"

    # 1. Worker 1 fails in its second chunk: both workers stop with the reason.
    rcs, outs = _cluster(spec_file, out, calls, crash="1:1:raise")
    assert rcs == [1, 1], outs
    assert all("failed on 1 of 2 worker(s)" in err for _, err in outs), outs
    assert sorted(c["chunk"] for c in _calls(calls)) == [0, 1, 2, 4]
    assert campaign.missing_chunks(out) == [3, 5]
    assert not (out / "results.parquet").exists()

    # 2. Worker 1 is killed (SIGKILL) in its first chunk: jax.distributed stops worker 0.
    rcs, outs = _cluster(spec_file, out, calls, crash="1:0:kill")
    assert rcs[1] == -9 and rcs[0] != 0, (rcs, outs)
    assert campaign.missing_chunks(out) == [3, 5]

    # 3. The same commands again complete the sweep, computing only what was missing.
    rcs, outs = _cluster(spec_file, out, calls)
    assert rcs == [0, 0], outs
    computed = [c["chunk"] for c in _calls(calls)]
    assert sorted(computed) == list(range(6))  # every chunk computed exactly once
    assert "worker 1 of 2: done; process 0 wrote the results." in outs[1][0]
    df = pd.read_parquet(out / "results.parquet")
    pd.testing.assert_frame_equal(df, reference)  # row for row, no duplicates or losses
    run = json.loads((out / "run.json").read_text())
    assert run["num_processes"] == 2 and run["n_rollouts"] == 20
    assert (out / "table2.md").is_file()


def test_cluster_flags_are_checked_before_anything_runs(tmp_path, capsys):
    from mjx_landing import cli

    for argv, words in [
        (["--num-processes", "0"], "--num-processes must be"),
        (["--num-processes", "2", "--process-id", "2"], "within 0..1"),
        (["--coordinator", "node0:1234"], "only for --num-processes > 1"),
        (["--num-processes", "2", "--coordinator", "node0"], "HOST:PORT"),
    ]:
        code = cli.main(["sweep", "table2", "--out", str(tmp_path / "o"), *argv])
        err = capsys.readouterr().err.strip()
        assert code == 2 and words in err and err.count("\n") == 0, err
    code = cli.main(
        ["table2", "--terrains", "3", "--out", str(tmp_path / "o"), "--dry-run",
         "--num-processes", "3", "--process-id", "1", "--coordinator", "node0:8476"]
    )  # fmt: skip
    assert code == 0
    assert "worker 1 of 3:" in capsys.readouterr().out
    assert not (tmp_path / "o").exists()


def test_auto_batch_size_from_device_memory():
    """The accelerator batch: the largest power of two whose rollouts fit in half the
    memory JAX may use, capped; the cap where a device reports nothing."""
    from mjx_landing.sim import runner as experiment

    class Dev:
        def __init__(self, stats):
            self.stats = stats

        def memory_stats(self):
            return self.stats

    per = experiment.BYTES_PER_ROLLOUT
    assert experiment.auto_batch_size(Dev({"bytes_limit": 60e9})) == experiment.MAX_AUTO_BATCH
    assert experiment.auto_batch_size(Dev({"bytes_limit": 2 * 3000 * per})) == 2048
    assert experiment.auto_batch_size(Dev({"bytes_limit": 2 * per})) == 1
    assert experiment.auto_batch_size(Dev(None), cap=512) == 512


def test_coordinator_binds_to_the_given_address(monkeypatch):
    """JAX's coordination service has no authentication: it must listen only on the
    address the workers were given (loopback for a local cluster), not on every
    interface; a worker that cannot join says so in one sentence."""
    import jax

    from mjx_landing.campaign import workers

    seen = {}

    def fake_init(**kw):
        seen.update(kw)
        raise RuntimeError("DEADLINE_EXCEEDED: barrier timed out")

    monkeypatch.setattr(jax.distributed, "is_initialized", lambda: False)
    monkeypatch.setattr(jax.distributed, "initialize", fake_init)
    c = workers.Cluster(2, 1, "127.0.0.1:8476")
    with pytest.raises(workers.ClusterError, match="could not join the coordinator at 127.0.0.1"):
        workers.init_distributed(c)
    assert seen["coordinator_bind_address"] == "127.0.0.1:8476"
    assert seen["initialization_timeout"] == workers.INIT_TIMEOUT_S
