"""mjx-landing: batched JAX/MJX evaluation of humanoid landing robustness.

Implements Jo, Park, Oh, "Robust Landing Stabilization of Humanoid Robot on Uneven
Terrain via Admittance Control and Heel Strike Motion": momentum-based whole-body QP
control, heel-strike walking and hybrid admittance control, evaluated in MuJoCo/MJX.

The entry points (`__all__`) are imported on first use, so ``import mjx_landing`` and
the registries (`list_terrains`, `list_sweeps`, `list_gain_sets`) do not import JAX:

>>> import mjx_landing as m
>>> m.list_sweeps()                                      # doctest: +SKIP
['heel_angle_vs_height', 'table2']
>>> spec = m.load_sweep("table2", terrains=2, seed=7)   # validated, nothing runs
>>> setup = m.WalkSetup.create("HS", steps=4)            # one walk: plan and controller
>>> metrics, log, timing = m.run_mjx(setup)              # one MJX rollout
"""

import os as _os
from importlib import import_module as _import_module

# jaxlib 0.10 can deadlock vmapped MJX steps (batched Cholesky) on 2-core CPUs when
# XLA's thread pool is as small as the core count; a pool of at least 4 avoids it. This
# must be set before jax is imported, and it changes nothing on GPUs.
_os.environ.setdefault("PJRT_NPROC", str(max(4, _os.cpu_count() or 1)))
# MuJoCo picks its offscreen OpenGL backend when it is imported. Without a display the
# default (GLFW) cannot open a context, so `replay` videos render through EGL there.
if not (_os.environ.get("DISPLAY") or _os.environ.get("WAYLAND_DISPLAY")):
    _os.environ.setdefault("MUJOCO_GL", "egl")

__version__ = "0.1.0"


def _quiet_mjx_warp_import() -> None:
    """Without warp-lang, importing MJX prints "Failed to import warp" (twice) to stdout,
    which would start every command's output and every log. Run that one module's import
    with stdout captured; with warp-lang installed nothing changes."""
    import contextlib
    import importlib.abc
    import importlib.util
    import io
    import sys

    if importlib.util.find_spec("warp") is not None:
        return

    class Finder(importlib.abc.MetaPathFinder):
        def find_spec(self, name, path, target=None):
            if name != "mujoco.mjx.warp":
                return None
            sys.meta_path.remove(self)
            spec = importlib.util.find_spec(name)
            if spec is None or spec.loader is None:
                return spec
            run = spec.loader.exec_module

            def exec_module(module):
                with contextlib.redirect_stdout(io.StringIO()):
                    run(module)

            spec.loader.exec_module = exec_module
            return spec

    if "mujoco.mjx.warp" not in sys.modules:
        sys.meta_path.insert(0, Finder())


_quiet_mjx_warp_import()

#: Public name -> module that defines it.
_EXPORTS = {
    # what exists
    "list_terrains": "mjx_landing.config.registry",
    "list_sweeps": "mjx_landing.config.registry",
    "list_gain_sets": "mjx_landing.config.registry",
    "list_doe_configs": "mjx_landing.config.registry",
    # configuration
    "GainSet": "mjx_landing.config.gains",
    "VARIANTS": "mjx_landing.config.variants",
    "HumanoidParams": "mjx_landing.plant.params",
    "WBCConfig": "mjx_landing.control.wbc",
    "GaitConfig": "mjx_landing.control.gait",
    "load_preset": "mjx_landing.plant.terrain",
    # one walk
    "WalkSetup": "mjx_landing.sim.walk",
    "run_mjx": "mjx_landing.sim.walk",
    "run_mujoco": "mjx_landing.sim.walk",
    # sweeps
    "SweepSpec": "mjx_landing.campaign",
    "run_sweep": "mjx_landing.campaign",
    "ChunkRunner": "mjx_landing.sim.runner",
    # results
    "load_results": "mjx_landing.analysis.report",
    "table2": "mjx_landing.analysis.stats",
    "errors": "mjx_landing.errors",
}

__all__ = ["__version__", "load_sweep", *_EXPORTS]


def load_sweep(name_or_path, **overrides):
    """A validated sweep: a name in ``sweeps/`` (see `list_sweeps`) or a TOML path, with
    top-level fields replaced by ``overrides`` (e.g. ``terrains=100, seed=3``)."""
    from mjx_landing.campaign import load_sweep as _load

    return _load(name_or_path, overrides or None)


def __getattr__(name):
    mod = _EXPORTS.get(name)
    if mod is None:
        raise AttributeError(f"module 'mjx_landing' has no attribute {name!r}")
    value = _import_module(mod) if name == "errors" else getattr(_import_module(mod), name)
    globals()[name] = value
    return value


def __dir__():
    return sorted(set(globals()) | set(__all__))
