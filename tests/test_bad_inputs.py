"""Every bad input of a run is refused with one sentence and exit 2, fast, before JAX.

One subprocess runs every case through `mjx_landing.cli.main` with JAX made unimportable:
a case that got as far as starting JAX (or the simulator) fails with that, instead of
simulating; each case must also leave no ``sweep.json`` behind.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

SWEEP_HEAD = """
name = "bad"
seed = 0
terrains = 2
variants = ["FF"]
"""


def _sweep(tmp: Path, name: str, body: str, exp: str = '[[experiments]]\nname = "exp1"\n') -> str:
    p = tmp / f"{name}.toml"
    p.write_text(SWEEP_HEAD + body + "\n" + exp)
    return str(p)


def _preset(tmp: Path, name: str, text: str) -> str:
    p = tmp / f"{name}.toml"
    p.write_bytes(text.encode() if isinstance(text, str) else text)
    return str(p)


def _cases(tmp: Path) -> dict[str, list[str]]:
    """case name -> argv (each with its own --out under tmp)."""
    gain_int = tmp / "gain_int.toml"
    gain_int.write_text("gains = 5\n")
    gain_list = tmp / "gain_list.toml"
    gain_list.write_text("gains = [[1]]\n")
    gain_utf8 = tmp / "gain_utf8.toml"
    gain_utf8.write_bytes(b"m = [1.0, 1.0, 1.0]\n# \xff\xfe\n")
    gain_dir = tmp / "gain_dir.toml"
    gain_dir.mkdir()
    gain_huge = tmp / "gain_huge.toml"
    gain_huge.write_text("m = [1e308, 1, 1]\nb = [1, 1, 1]\nk = [1, 1, 1]\n")
    a_file = tmp / "a_file"
    a_file.write_text("x")

    tiles = 'kind = "tiles"\nheight_range = [0.0, 0.01]\ntilt_range_deg = [0.0, 1.0]\n'
    presets = {
        "preset_height_1e9": _preset(tmp, "p_h", tiles.replace("0.01]", "1e9]")),
        "preset_nan": _preset(tmp, "p_nan", tiles.replace("0.01]", "nan]")),
        "preset_unknown_key": _preset(tmp, "p_key", tiles + "hieght = 1\n"),
        "preset_empty": _preset(tmp, "p_empty", ""),
        "preset_n_footsteps_1e9": _preset(tmp, "p_nf", tiles + "n_footsteps = 1000000000\n"),
        "preset_not_utf8": _preset(tmp, "p_utf8", b"kind = 'tiles'\n# \xff\n"),
    }
    cases: dict[str, list[str]] = {
        "seed_1e20": ["table2", "--seed", str(10**20)],
        "seed_negative": ["table2", "--seed", "-1"],
        "estimate_inf": ["table2", "--dry-run", "--estimate", "inf"],
        "terrains_0": ["table2", "--terrains", "0"],
        "terrains_1e9": ["table2", "--terrains", str(10**9)],
        "chunk_size_0": ["table2", "--chunk-size", "0"],
        "gain_file_int": ["table2", "--gains", str(gain_int)],
        "gain_file_nested_list": ["table2", "--gains", str(gain_list)],
        "gain_file_not_utf8": ["table2", "--gains", str(gain_utf8)],
        "gain_file_is_a_folder": ["table2", "--gains", str(gain_dir)],
        "gain_1e308": ["table2", "--gains", str(gain_huge)],
        "gain_unknown_name": ["table2", "--gains", "medium"],
        "controller_list": ["sweep", _sweep(tmp, "c_list", "[controller]\ncom_kp = [1, 2]\n")],
        "controller_date": ["sweep", _sweep(tmp, "c_date", "[controller]\ncom_kp = 1979-05-27\n")],
        "controller_com_kp_1e300": ["table2", "--controller", "com_kp=1e300"],
        "controller_qp_iterations_0": ["table2", "--controller", "qp_iterations=0"],
        "controller_unknown_field": ["table2", "--controller", "com_kpp=1"],
        "physics_solver_iterations_1e9": ["table2", "--physics", "solver_iterations=1000000000"],
        "sweep_terrains_1e9": ["sweep", _sweep(tmp, "s_t", "").replace("s_t", "s_t")],
        "sweep_steps_1e6": ["sweep", _sweep(tmp, "s_steps", "steps = 1000000\n")],
        "sweep_unknown_field": ["sweep", _sweep(tmp, "s_key", "stepz = 3\n")],
        "sweep_override_typo": [
            "sweep",
            _sweep(
                tmp,
                "s_ov",
                "",
                '[[experiments]]\nname = "e"\nterrain = "exp1"\n'
                "overrides = {height_rnage = [0, 0.01]}\n",
            ),
        ],  # fmt: skip
        "sweep_override_inverted_range": [
            "sweep",
            _sweep(
                tmp,
                "s_inv",
                "",
                '[[experiments]]\nname = "e"\nterrain = "exp1"\n'
                "overrides = {height_range = [0.02, 0.01]}\n",
            ),
        ],  # fmt: skip
        "sweep_not_toml": ["sweep", _preset(tmp, "s_bad", "name = \n")],
        "out_read_only": ["table2", "--out", "/sys/mjx-landing-read-only/run"],
        "out_under_a_file": ["table2", "--out", str(a_file / "run")],
    }
    # terrains = 10**9 in a sweep file (the case above only checks the plain file runs
    # through the same path); rewrite it here so the file says so.
    big = Path(cases["sweep_terrains_1e9"][1])
    big.write_text(big.read_text().replace("terrains = 2", f"terrains = {10**9}"))
    for name, path in presets.items():
        exp = f'[[experiments]]\nname = "e"\nterrain = "{path}"\n'
        cases[name] = ["sweep", _sweep(tmp, f"s_{name}", "", exp)]
    for i, argv in enumerate(cases.values()):
        if "--out" not in argv:
            argv += ["--out", str(tmp / f"out{i}")]
    return cases


HARNESS = textwrap.dedent(
    """
    import contextlib, io, json, sys, time
    from pathlib import Path

    class NoJax:
        # Any import of JAX or MJX ends the case: the run got past validation.
        def find_spec(self, name, path=None, target=None):
            if name.split(".")[0] in ("jax", "jaxlib") or name.startswith("mujoco.mjx"):
                raise ImportError(f"JAX was imported ({name}) before the input was refused")
            return None

    sys.meta_path.insert(0, NoJax())
    from mjx_landing.cli import main

    out = {}
    for name, argv in json.loads(sys.argv[1]).items():
        err = io.StringIO()
        t0 = time.perf_counter()
        with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
            try:
                code = main(argv)
            except SystemExit as e:
                code = e.code
            except BaseException as e:
                code = f"raised {type(e).__name__}: {e}"
        o = argv[argv.index("--out") + 1]
        out[name] = {
            "code": code,
            "stderr": err.getvalue(),
            "seconds": time.perf_counter() - t0,
            "sweep_json": Path(o, "sweep.json").exists(),
        }
    print(json.dumps(out))
    """
)


@pytest.fixture(scope="module")
def outcomes(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("bad")
    cases = _cases(tmp)
    env = {**os.environ, "MJX_LANDING_CACHE_DIR": ""}
    proc = subprocess.run(
        [sys.executable, "-c", HARNESS, json.dumps(cases)],
        capture_output=True,
        text=True,
        timeout=600,
        env=env,
    )
    assert proc.returncode == 0, proc.stderr[-3000:]
    return json.loads(proc.stdout.strip().splitlines()[-1])


CASE_NAMES = [
    "seed_1e20", "seed_negative", "estimate_inf", "terrains_0", "terrains_1e9", "chunk_size_0",
    "gain_file_int", "gain_file_nested_list", "gain_file_not_utf8", "gain_file_is_a_folder",
    "gain_1e308", "gain_unknown_name", "controller_list", "controller_date",
    "controller_com_kp_1e300", "controller_qp_iterations_0", "controller_unknown_field",
    "physics_solver_iterations_1e9", "sweep_terrains_1e9", "sweep_steps_1e6",
    "sweep_unknown_field", "sweep_override_typo", "sweep_override_inverted_range",
    "sweep_not_toml", "out_read_only", "out_under_a_file", "preset_height_1e9", "preset_nan",
    "preset_unknown_key", "preset_empty", "preset_n_footsteps_1e9", "preset_not_utf8",
]  # fmt: skip


@pytest.mark.parametrize("case", CASE_NAMES)
def test_bad_input_is_one_sentence_exit_2_before_jax(outcomes, case):
    o = outcomes[case]
    assert o["code"] == 2, f"{case}: exit {o['code']!r}\n{o['stderr']}"
    lines = [ln for ln in o["stderr"].splitlines() if ln.strip()]
    assert len(lines) == 1, f"{case}: not one line:\n{o['stderr']}"
    msg = lines[0]
    assert msg.startswith("mjx-landing: error: "), msg
    assert "Traceback" not in o["stderr"]
    assert msg.rstrip().endswith("."), msg
    assert o["seconds"] < 20.0, f"{case}: {o['seconds']:.1f} s"
    assert not o["sweep_json"], f"{case}: sweep.json was written before the refusal"


def test_the_list_is_complete(outcomes):
    assert sorted(outcomes) == sorted(CASE_NAMES)
