"""Packaging that pyproject.toml cannot say alone: the repository's top-level data
folders (models/, terrains/, sweeps/) installed inside the package as
``mjx_landing/_data/<folder>``, where `mjx_landing.config.paths` finds them."""

from setuptools import find_packages, setup

DATA = {
    "models": ["*.xml"],
    "terrains": ["*.toml", "*.md"],
    "sweeps": ["*.toml", "*.md", "setups/*.toml"],
}

setup(
    packages=find_packages(include=["mjx_landing", "mjx_landing.*"])
    + [f"mjx_landing._data.{d}" for d in DATA],
    package_dir={f"mjx_landing._data.{d}": d for d in DATA},
    package_data={
        "mjx_landing": ["py.typed"],
        **{f"mjx_landing._data.{d}": globs for d, globs in DATA.items()},
    },
)
