"""Command line: every bad input exits non-zero with one sentence, before compiling."""

from __future__ import annotations

import json
import time

import pytest

import mjx_landing
from mjx_landing import cli
from mjx_landing.cli import common
from mjx_landing.cli import sweep as cli_sweep


def _run(argv, capsys):
    t0 = time.perf_counter()
    code = cli.main(argv)
    err = capsys.readouterr().err.strip()
    # Nothing was compiled: rejecting bad input takes well under the ~minute a compile needs.
    assert time.perf_counter() - t0 < 20.0
    return code, err


def test_help_version_and_info(capsys):
    # a bare command is an error: usage on stderr, exit 2
    assert cli.main([]) == 2
    err = capsys.readouterr().err
    assert "usage: mjx-landing" in err and "give a command" in err
    with pytest.raises(SystemExit) as e:
        cli.main(["--help"])
    assert e.value.code == 0 and "replay" in capsys.readouterr().out
    with pytest.raises(SystemExit) as e:
        cli.main(["--version"])
    assert e.value.code == 0
    assert capsys.readouterr().out.strip() == f"mjx-landing {mjx_landing.__version__}"
    assert cli.main(["info"]) == 0
    out = capsys.readouterr().out
    assert "mujoco-mjx" in out and "67.20 kg" in out and "nv=28" in out


@pytest.mark.parametrize(
    "argv, words",
    [
        (["walk", "--style", "XX"], "unknown --style"),
        (["walk", "--steps", "-2"], "--steps must be >= 0"),
        (["walk", "--heel-angle", "40"], "0..18"),
        (["walk", "--backend", "gpu"], "unknown --backend"),
        (["walk", "--hac", "--gains", "tiny"], "--gains 'tiny' is neither a gain set"),
        (["table2", "--terrains", "0", "--out", "x"], "--terrains must be a positive"),
        (["table2", "--terrains", "2", "--gains", "huge", "--out", "x"], "'huge' is neither a"),
        (["sweep", "sweeps/nope.toml", "--out", "x"], "does not exist"),
        (["figures", "--out", "x", "--only", "fig9"], "unknown figure"),
        (["bench", "--batch", "0"], "positive"),
        (["bench", "--controller", "qp_split=2"], "qp_split must be True or False"),
        (["bench", "--controller", "speed=3"], "unknown key(s) speed"),
        (["bench", "--physics", "ls_iterations=0"], "'physics.ls_iterations' must be"),
        (["bench", "--physics", "timestep=1"], "unknown key(s) timestep"),
        (["table2", "--physics", "solver_iterations=-4", "--out", "x"], "integer within 1..1000"),
    ],
)
def test_bad_arguments_exit_with_a_sentence(argv, words, capsys):
    code, err = _run(argv, capsys)
    assert code != 0
    assert words in err
    assert err.count("\n") == 0  # one line


def test_malformed_config_and_gain_files(tmp_path, capsys):
    bad = tmp_path / "bad.toml"
    bad.write_text("terrains = [1, \n")
    code, err = _run(["table2", "--config", str(bad), "--out", str(tmp_path / "o")], capsys)
    assert code != 0 and "TOML" in err
    g = tmp_path / "g.toml"
    g.write_text("b = [1.0, 2.0, 3.0]\nk = [1.0, -5.0, 3.0]\n")
    code, err = _run(["table2", "--gains", str(g), "--out", str(tmp_path / "o")], capsys)
    assert code != 0 and "k2 must be positive" in err


def test_out_folder_of_another_sweep_is_refused(tmp_path, capsys):
    out = tmp_path / "o"
    out.mkdir()
    from mjx_landing.campaign import spec, store

    record = {"format": store.FORMAT, "engine_version": spec.ENGINE_VERSION}
    record.update({"fingerprint": "0" * 16, "name": "other"})
    (out / "sweep.json").write_text(json.dumps(record))
    code, err = _run(["table2", "--terrains", "2", "--out", str(out)], capsys)
    assert code != 0 and "different sweep" in err


def test_dry_run_counts(tmp_path, capsys):
    out = tmp_path / "o"
    assert cli.main(["table2", "--terrains", "3", "--out", str(out), "--dry-run"]) == 0
    text = capsys.readouterr().out
    assert "24 rollouts" in text  # 2 experiments x 3 terrains x 4 variants
    assert not out.exists()


def test_controller_flag_is_checked_and_recorded(tmp_path, capsys):
    out = tmp_path / "o"
    code, err = _run(
        ["table2", "--terrains", "1", "--controller", "qp_iterations=-1", "--out", str(out)],
        capsys,
    )
    assert code == 2 and "qp_iterations must be an integer within 1..100" in err
    assert not out.exists()
    code, err = _run(
        ["table2", "--terrains", "1", "--controller", "qp_split", "--out", str(out)], capsys
    )
    assert code == 2 and "name=value" in err
    argv = ["table2", "--terrains", "1", "--controller", "qp_iterations=4", "--dry-run"]
    assert cli.main([*argv, "--out", str(out)]) == 0
    assert "8 rollouts" in capsys.readouterr().out
    argv += ["--physics", "solver_iterations=4,ls_iterations=4"]
    assert cli.main([*argv, "--out", str(out)]) == 0
    assert "8 rollouts" in capsys.readouterr().out


def test_table2_hands_its_settings_to_the_runner_and_heads_the_report_with_them(
    tmp_path, monkeypatch, capsys
):
    """--controller and --physics reach the chunk runner (as WBCConfig and HumanoidParams)
    and are written at the head of table2.md and into run.json (fake runner, no compile)."""
    from test_sweep import fake_metrics

    from mjx_landing.sim import runner as experiment

    seen = {}

    class FakeRunner:
        def __init__(self, batch_size, **kw):
            seen.update(kw)
            self.compiled_batch_size = batch_size

        def __call__(self, jobs):
            return fake_metrics(jobs)

    monkeypatch.setattr(experiment, "ChunkRunner", FakeRunner)
    out = tmp_path / "t2"
    argv = ["table2", "--terrains", "1", "--controller", "qp_iterations=5", "--physics",
            "solver_iterations=8,ls_iterations=3", "--out", str(out)]  # fmt: skip
    assert cli.main(argv) == 0
    capsys.readouterr()
    assert seen["wcfg"].qp_iterations == 5
    assert (seen["params"].solver_iterations, seen["params"].ls_iterations) == (8, 3)
    assert [e.name for e in seen["experiments"]] == ["exp1", "exp2"]  # terrains, overrides
    head = (out / "table2.md").read_text().split("## ")[0]
    assert "- controller: qp_iterations=5" in head
    assert "- physics: ls_iterations=3, solver_iterations=8" in head
    config = json.loads((out / "run.json").read_text())["config"]
    assert config["physics"] == {"ls_iterations": 3, "solver_iterations": 8}


def test_compile_cache_location(monkeypatch, tmp_path):
    """The persistent compile cache: the variable wins, empty turns it off, else XDG."""
    monkeypatch.setenv("MJX_LANDING_CACHE_DIR", str(tmp_path / "c"))
    assert common.compile_cache_dir() == str(tmp_path / "c")
    monkeypatch.setenv("MJX_LANDING_CACHE_DIR", "")
    assert common.compile_cache_dir() is None
    monkeypatch.delenv("MJX_LANDING_CACHE_DIR")
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "x"))
    assert common.compile_cache_dir() == str(tmp_path / "x" / "mjx-landing" / "xla")


def test_a_new_chunk_size_restarts_a_folder_with_nothing_saved(tmp_path):
    """After the first chunk ran out of device memory, `--chunk-size` takes effect (no
    shard, no job order to keep); once a shard is saved the folder keeps its own."""
    from mjx_landing import campaign

    spec = campaign.load_sweep("table2", overrides={"terrains": 2, "chunk_size": 16})
    out = tmp_path / "o"
    campaign.prepare_sweep(spec, out)  # what a run writes before its first chunk
    assert cli_sweep.chunking(spec, out, None, False, 1).chunk_size == 16
    small = campaign.load_sweep("table2", overrides={"terrains": 2, "chunk_size": 4})
    assert cli_sweep.chunking(small, out, 4, False, 1).chunk_size == 4
    (out / "shards" / "chunk_00000.parquet").write_bytes(b"")  # a shard is saved
    assert cli_sweep.chunking(small, out, 4, False, 1).chunk_size == 16


def test_a_gain_file_becomes_an_inline_set_named_after_it(tmp_path, capsys):
    """`table2 --gains FILE.toml`: the sweep's gain set is inline, named after the file's
    stem, with the file's values (as `config.gains.gain_set_arg` reads them)."""
    from mjx_landing import campaign
    from mjx_landing.config.gains import gain_set_arg

    path = tmp_path / "my_gains.toml"
    path.write_text("[gains]\nb = [300.0, 4.0, 2.5]\nk = [1300.0, 10.0, 5.0]\n")
    argv = ["table2", "--gains", str(path), "--terrains", "2", "--dry-run"]
    assert cli.main([*argv, "--out", str(tmp_path / "o")]) == 0
    assert "gains: my_gains;" in capsys.readouterr().out
    g = gain_set_arg(str(path))
    assert g.to_spec() == {
        "name": "my_gains", "m": [6.0, 0.11, 0.12], "b": [300.0, 4.0, 2.5],
        "k": [1300.0, 10.0, 5.0],
    }  # fmt: skip
    spec = campaign.load_sweep("table2", overrides={"gains": [g.to_spec()], "terrains": 2})
    assert spec.gains == (g,) and spec.gains[0].inline
    assert campaign.load_sweep("table2").gains[0].to_spec() == "proposed"


def test_every_command_has_help_with_its_defaults(capsys):
    """The commands in their order; each subcommand's help states its defaults."""
    names = ["info", "walk", "table2", "sweep", "figures", "bench", "report", "doe", "tune"]
    listed = cli.build_parser().format_help()
    at = [listed.index(f"\n    {n} ") for n in names]
    assert at == sorted(at)
    for name in names:
        with pytest.raises(SystemExit) as e:
            cli.main([name, "--help"])
        assert e.value.code == 0
        text = capsys.readouterr().out
        assert text.startswith(f"usage: mjx-landing {name}")
        if name in ("walk", "table2", "bench"):
            assert "(default:" in text, name


def test_table2_config_file_is_taken_as_written(tmp_path, capsys):
    """`table2 --config FILE` plans the file's seed and terrains; an option given on the
    command line overrides the file, and the plan says where each value came from."""
    cfg = tmp_path / "mine.toml"
    cfg.write_text(
        'name = "mine"\nseed = 7\nterrains = 3\nvariants = ["FF", "HS"]\n'
        'experiments = [{name = "exp1"}]\n'
    )
    out = str(tmp_path / "out")
    assert cli.main(["table2", "--config", str(cfg), "--dry-run", "--out", out]) == 0
    text = capsys.readouterr().out
    assert f"seed 7 ({cfg}); terrains 3 ({cfg}); steps 10 (default)" in text
    assert f"variants FF, HS ({cfg})" in text and "gains proposed (default)" in text
    assert "1 experiment(s) (exp1) x 3 terrain(s) x 2 rollout(s)" in text
    assert cli.main(["table2", "--config", str(cfg), "--seed", "2", "--terrains", "5",
                     "--dry-run", "--out", out]) == 0  # fmt: skip
    text = capsys.readouterr().out
    assert "seed 2 (--seed); terrains 5 (--terrains)" in text and "x 5 terrain(s)" in text


def test_dry_run_checks_terrain_presets(tmp_path, capsys):
    bad = tmp_path / "bad.toml"
    bad.write_text(
        'name = "bad"\nseed = 0\nterrains = 2\nvariants = ["FF"]\nexperiments = [{name = '
        '"e", terrain = "exp2", overrides = {height_range = [0.05, 0.01]}}]\n'
    )
    assert cli.main(["sweep", str(bad), "--dry-run", "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert "experiment 'e'" in err and "height_range" in err
    assert not (tmp_path / "o").exists()


def test_compile_cache_only_in_a_private_folder(tmp_path, monkeypatch, capsys):
    """The cache holds executables later runs load: a folder others can write is refused."""
    from mjx_landing.cli import common

    ok = tmp_path / "mine"
    assert common.private_dir_error(ok) is None
    assert ok.stat().st_mode & 0o777 == 0o700
    shared = tmp_path / "shared"
    shared.mkdir()
    shared.chmod(0o777)
    assert "writable by other users" in common.private_dir_error(shared)
    monkeypatch.setenv("MJX_LANDING_CACHE_DIR", str(shared))
    monkeypatch.delenv("JAX_COMPILATION_CACHE_DIR", raising=False)
    common.enable_compile_cache()
    assert "compile cache off" in capsys.readouterr().err


def test_a_setup_is_the_base_of_the_sweep_and_options_override_it(tmp_path, capsys):
    """A setup's [controller] values reach the spec; the sweep file's own values win over
    the setup's, and --controller over both; the plan names the setup's origin."""
    from mjx_landing.campaign import spec

    setup = tmp_path / "stiff.toml"
    setup.write_text('name = "stiff"\n[controller]\nswing_bandwidth = 2.0\ncom_kp = 70.0\n')
    s = spec.load_sweep("table2", overrides={"setup": str(setup)})
    assert dict(s.controller) == {"swing_bandwidth": 2.0, "com_kp": 70.0}
    assert s.wbc_config().swing_bandwidth == 2.0
    cfg = tmp_path / "own.toml"
    cfg.write_text(
        f'name = "own"\nseed = 3\nterrains = 2\nvariants = ["FF"]\nsetup = "{setup}"\n'
        'experiments = [{name = "exp2"}]\n[controller]\ncom_kp = 80.0\n'
    )
    s = spec.load_sweep(cfg)
    assert dict(s.controller) == {"swing_bandwidth": 2.0, "com_kp": 80.0}
    s2 = spec.load_sweep(cfg, overrides={"controller": {"com_kp": 90.0}})
    assert dict(s2.controller) == {"swing_bandwidth": 2.0, "com_kp": 90.0}
    assert s.fingerprint != spec.load_sweep(cfg, overrides={"setup": "default"}).fingerprint
    out = str(tmp_path / "out")
    assert cli.main(["sweep", str(cfg), "--setup", "default", "--dry-run", "--out", out]) == 0
    text = capsys.readouterr().out
    assert "setup default (--setup)" in text and "controller com_kp=80.0 (" in text
    bad = tmp_path / "bad_setup.toml"
    bad.write_text("[controller]\nswing_bandwidth = 0\n")
    code, err = _run(["table2", "--setup", str(bad), "--dry-run", "--out", out], capsys)
    assert code == 2 and "swing_bandwidth" in err
    code, err = _run(["table2", "--setup", "nosuch", "--dry-run", "--out", out], capsys)
    assert code == 2 and "Setup 'nosuch' not found" in err and "default" in err


def test_layout_flag_picks_the_grid_twin_of_each_terrain(tmp_path, capsys):
    out = str(tmp_path / "out")
    assert cli.main(["table2", "--terrains", "2", "--layout", "grid", "--dry-run",
                     "--out", out]) == 0  # fmt: skip
    text = capsys.readouterr().out
    assert "experiments exp1=exp1_grid, exp2=exp2_grid (--layout)" in text
    (tmp_path / "x.toml").write_text('kind = "flat"\n')
    cfg = tmp_path / "path.toml"
    cfg.write_text(
        'name = "p"\nseed = 0\nterrains = 2\nvariants = ["FF"]\n'
        f'experiments = [{{name = "e", terrain = "{tmp_path / "x.toml"}"}}]\n'
    )
    code, err = _run(["sweep", str(cfg), "--layout", "grid", "--dry-run", "--out", out], capsys)
    assert code == 2 and "--layout needs shipped terrain names" in err


def test_swing_bandwidths_are_a_per_rollout_axis_of_the_jobs():
    from mjx_landing.campaign import jobs, spec
    from mjx_landing.sim import runner

    s = spec.load_sweep(
        "table2", overrides={"terrains": 2, "variants": ["FF"], "swing_bandwidths": [1.0, 2.0]}
    )
    df = jobs.expand(s)
    assert sorted(df["swing_bandwidth"].unique()) == [1.0, 2.0] and len(df) == 2 * 2 * 2
    vp = runner.variant_batch(df)
    assert list(vp.swing_bandwidth) == list(df["swing_bandwidth"])
    with pytest.raises(Exception, match="swing_bandwidths"):
        spec.load_sweep("table2", overrides={"swing_bandwidths": [0.0]})


def test_doe_and_figures_take_a_setup(tmp_path, capsys):
    setup = tmp_path / "stiff.toml"
    setup.write_text('name = "stiff"\n[controller]\nswing_bandwidth = 1.5\n')
    out = tmp_path / "doe"
    argv = ["doe", "--design", "lhs", "--points", "4", "--terrains", "1", "--dry-run",
            "--setup", str(setup), "--out", str(out)]  # fmt: skip
    assert cli.main(argv) == 0
    from mjx_landing.tuning import doe

    cfg = doe.load_config(None)
    import dataclasses

    coded = [[0.0] * len(cfg.factors)]
    spec = doe.design_spec(dataclasses.replace(cfg, setup=str(setup)), coded, 1, 0)
    assert dict(spec.controller) == {"swing_bandwidth": 1.5} and spec.setup == str(setup)
    code, err = _run(["figures", "--out", str(tmp_path / "f"), "--setup", "nosuch"], capsys)
    assert code == 2 and "Setup 'nosuch' not found" in err
