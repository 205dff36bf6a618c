"""``mjx-landing replay``: a rollout of a finished sweep simulated again from its folder,
its trajectory, plot and video.

One short sweep (one rollout, two steps, both landings on Experiment 2 tiles) is run by
the runner a replay makes (`replay.rollout.make_runner`: logging on), and the replays
reuse that runner, so one program is compiled for the module. The check is exact: same
verdict, same metrics. (A sweep run without logs is replayed by a program with logs; the note of
`mjx_landing.replay.rollout.MAX_WHOLE_CHUNK` says how close that is.)
"""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest

from mjx_landing import campaign

FPS = 10.0  # video frames per simulated second: few frames, a fast test


def _have_offscreen_gl() -> bool:
    import ctypes.util
    import os

    lib = {"egl": "EGL", "osmesa": "OSMesa"}.get(os.environ.get("MUJOCO_GL", ""))
    return lib is not None and ctypes.util.find_library(lib) is not None


@pytest.fixture(scope="module")
def sweep_dir(tmp_path_factory):
    from mjx_landing.replay import rollout as rp

    spec = campaign.SweepSpec.from_dict(
        {
            "name": "replay-test",
            "seed": 3,
            "terrains": 1,
            "steps": 2,
            "variants": ["FF"],
            "experiments": [
                {
                    "name": "exp2",
                    "terrain": "exp2",
                    "overrides": {"first_footstep": 1, "n_footsteps": 2},
                }
            ],
        }  # fmt: skip
    )
    out = tmp_path_factory.mktemp("sweep")
    runner = rp.make_runner(spec, 1, FPS)
    campaign.run_sweep(spec, out, runner)
    return out, runner


def test_replay_reproduces_the_stored_row(sweep_dir, tmp_path):
    from mjx_landing.replay import rollout as rp

    sweep_dir, runner = sweep_dir
    if not _have_offscreen_gl():
        pytest.skip("no EGL or OSMesa library to render offscreen with")
    spec, results = rp.load_sweep_folder(sweep_dir)
    row = rp.find_rows(results, "exp2", "FF", trial=0).iloc[0]
    r = rp.replay(
        sweep_dir, row, tmp_path / "r", spec=spec, fps=FPS, video=tmp_path / "r.mp4",
        runner=runner,
    )  # fmt: skip
    assert r.agrees, r.differences
    assert bool(r.replayed["success"]) == bool(row["success"])
    for col in ("impact_peak_force_n", "com_error_rms_m", "zmp_error_rms_m"):
        assert np.isclose(r.replayed[col], row[col], rtol=rp.EXACT_RTOL), col
    traj = np.load(r.files["trajectory"])
    n = traj["time"].size
    assert traj["qpos"].shape[0] == n and traj["force"].shape == (n, 2, 3)
    assert np.all(np.diff(traj["time"]) > 0)
    rec = json.loads(r.files["record"].read_text())
    assert rec["agrees"] and rec["job"] == int(row["job"])
    assert r.files["plot"].read_bytes()[:4] == b"\x89PNG"
    import imageio.v3 as iio

    frames = iio.imread(r.files["video"])
    assert frames.shape[0] == n  # one frame per logged sample
    assert frames.shape[1:] == (480, 640, 3)
    # the tiles are posed as the job's terrain drew them: not all at the flat pose
    assert np.ptp(r.scene.geom_pos[:, 2]) > 0


def test_replay_cli_and_its_errors(sweep_dir, tmp_path, capsys, monkeypatch):
    from mjx_landing import cli
    from mjx_landing.replay import rollout as rp

    sweep_dir, runner = sweep_dir
    # the command makes its runner with make_runner: give it the compiled one
    monkeypatch.setattr(rp, "make_runner", lambda spec, batch, fps, verbose=False: runner)
    assert cli.main(["replay", str(tmp_path), "--experiment", "exp2", "--variant", "FF"]) == 2
    assert "sweep.json" in capsys.readouterr().err
    bad = ["replay", str(sweep_dir), "--experiment", "exp9", "--variant", "FF"]
    assert cli.main(bad) == 2
    assert "--experiment 'exp9' is not in the results" in capsys.readouterr().err
    assert cli.main(["replay", str(sweep_dir), "--experiment", "exp2", "--variant", "FF",
                     "--video", "x.avi"]) == 2  # fmt: skip
    assert "--video must name a .mp4 file" in capsys.readouterr().err
    out = tmp_path / "one"
    code = cli.main(["replay", str(sweep_dir), "--experiment", "exp2", "--variant", "FF",
                     "--fps", str(FPS), "--out", str(out)])  # fmt: skip
    text = capsys.readouterr().out
    assert code == 0, text
    assert "reproduces the stored row" in text
    assert (out / "trajectory.npz").is_file() and (out / "replay.png").is_file()


def test_find_rows_needs_an_unambiguous_cell():
    from mjx_landing.errors import InvalidConfig
    from mjx_landing.replay import rollout as rp

    df = pd.DataFrame({
        "experiment": ["exp2"] * 4, "variant": ["HS+HAC"] * 4, "trial": [0, 0, 1, 1],
        "gains": ["small", "large"] * 2, "heel_angle_deg": [5.0] * 4,
        "success": [True, False, False, True],
    })  # fmt: skip
    with pytest.raises(InvalidConfig, match="several gains values"):
        rp.find_rows(df, "exp2", "HS+HAC")
    got = rp.find_rows(df, "exp2", "HS+HAC", gains="large", failures_only=True)
    assert got["trial"].tolist() == [0]
    with pytest.raises(InvalidConfig, match="no rollout of exp2 HS\\+HAC has trial 5"):
        rp.find_rows(df, "exp2", "HS+HAC", gains="small", trial=5)
