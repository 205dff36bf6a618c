"""The public API: `mjx_landing.__all__` resolves, the registries list the shipped data,
and neither importing the package nor listing or loading a sweep imports JAX."""

from __future__ import annotations

import subprocess
import sys

import pytest

import mjx_landing as m
from mjx_landing.config import paths


def test_registries_list_the_shipped_files():
    assert m.list_terrains() == sorted(p.stem for p in paths.terrains_dir().glob("*.toml"))
    assert {"exp1", "exp2", "flat"} <= set(m.list_terrains())
    assert "table2" in m.list_sweeps() and "doe" not in m.list_sweeps()
    assert m.list_doe_configs() == ["doe"]
    assert m.list_gain_sets() == ["small", "proposed", "large"]


def test_load_sweep_with_overrides():
    spec = m.load_sweep("table2", terrains=3, seed=11)
    assert (spec.terrains, spec.seed) == (3, 11)
    assert spec.n_rollouts == 2 * 3 * 4
    with pytest.raises(m.errors.InvalidConfig, match="terrains"):
        m.load_sweep("table2", terrains=0)


def test_every_public_name_resolves():
    for name in m.__all__:
        assert getattr(m, name) is not None, name
    with pytest.raises(AttributeError):
        m.no_such_name  # noqa: B018


def test_import_and_registries_do_not_import_jax():
    code = (
        "import sys, mjx_landing as m\n"
        "m.list_terrains(); m.list_sweeps(); m.list_gain_sets()\n"
        "m.load_sweep('table2', terrains=2)\n"
        "bad = [k for k in ('jax', 'mujoco.mjx') if k in sys.modules]\n"
        "assert not bad, bad\n"
    )
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert res.returncode == 0, res.stderr


def test_mjx_import_prints_nothing_without_warp():
    """MJX's "Failed to import warp" lines are captured, so command output starts clean."""
    import importlib.util

    if importlib.util.find_spec("warp") is not None:
        pytest.skip("warp-lang is installed: MJX prints nothing to capture")
    code = "import mjx_landing\nfrom mujoco import mjx\nimport mujoco.mjx.warp\n"
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert res.returncode == 0, res.stderr
    assert res.stdout == ""
