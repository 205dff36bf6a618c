"""Shared test settings. Compiled functions live in fixtures that pytest keeps per module
or for the whole run."""

import os

# The CLI keeps compiled programs in a persistent cache under the user's home; tests
# that call it in-process must neither write there nor depend on what a run left there.
os.environ["MJX_LANDING_CACHE_DIR"] = ""

import mjx_landing  # noqa: E402, F401  (sets PJRT_NPROC before any test imports jax)
