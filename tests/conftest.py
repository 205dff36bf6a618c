"""Shared test settings. Compiled functions live in module/session fixtures."""

import mjx_landing  # noqa: F401  (sets PJRT_NPROC before any test imports jax)
