"""mjx-landing: batched JAX/MJX evaluation of humanoid landing robustness.

Implements Jo, Park, Oh, "Robust Landing Stabilization of Humanoid Robot on Uneven
Terrain via Admittance Control and Heel Strike Motion": momentum-based whole-body QP
control, heel-strike walking and hybrid admittance control, evaluated in MuJoCo/MJX.
"""

import os as _os

# jaxlib 0.10 can deadlock vmapped MJX steps (batched Cholesky) on 2-core CPUs when
# XLA's thread pool is as small as the core count; a pool of at least 4 avoids it. This
# must be set before jax is imported, and it changes nothing on GPUs.
_os.environ.setdefault("PJRT_NPROC", str(max(4, _os.cpu_count() or 1)))

__version__ = "0.1.0"
