"""The package as a user installs it: its wheel carries the model, terrains and sweeps,
and the command line works from a folder outside the repository."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

import mjx_landing
from mjx_landing.config import paths

ROOT = Path(__file__).resolve().parents[1]


def _cli(*args: str, cwd: Path) -> subprocess.CompletedProcess:
    exe = shutil.which("mjx-landing")
    cmd = [exe, *args] if exe else [sys.executable, "-m", "mjx_landing", *args]
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    return subprocess.run(cmd, cwd=cwd, capture_output=True, text=True, timeout=120, env=env)


def test_data_folders_are_found():
    for kind in paths.KINDS:
        d = paths.data_dir(kind)
        assert d.is_dir() and any(d.iterdir()), d
    assert (paths.models_dir() / "humanoid.xml").is_file()
    # installed non-editable: the copies inside the package; from a checkout: the repository's
    installed = Path(mjx_landing.__file__).parent / "_data"
    expect = installed if installed.is_dir() else ROOT
    assert paths.terrains_dir().parent == expect


def test_cli_runs_outside_the_checkout(tmp_path):
    res = _cli("table2", "--dry-run", "--terrains", "2", "--out", "x", cwd=tmp_path)
    assert res.returncode == 0, res.stderr
    assert "sweep 'table2': 16 rollouts" in res.stdout
    assert not (tmp_path / "x").exists()  # a dry run writes nothing


@pytest.mark.skipif(os.environ.get("MJX_LANDING_SKIP_WHEEL") == "1", reason="wheel build off")
def test_wheel_lists_models_terrains_and_sweeps(tmp_path):
    res = subprocess.run(
        [sys.executable, "-m", "pip", "wheel", "--no-deps", "-q", "-w", str(tmp_path), str(ROOT)],
        capture_output=True, text=True, timeout=600,
    )  # fmt: skip
    if res.returncode != 0 and "No matching distribution" in res.stderr:
        pytest.skip("no package index to fetch the build backend from")
    assert res.returncode == 0, res.stderr[-3000:]
    (whl,) = tmp_path.glob("mjx_landing-*.whl")
    names = set(zipfile.ZipFile(whl).namelist())
    for kind in ("models", "terrains", "sweeps"):
        src = sorted(p.name for p in (ROOT / kind).iterdir() if p.suffix in (".xml", ".toml"))
        assert src, kind
        for name in src:
            assert f"mjx_landing/_data/{kind}/{name}" in names, (kind, name)
    assert any(n.endswith("LICENSE") for n in names)
