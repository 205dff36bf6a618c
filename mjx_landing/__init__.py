"""mjx-landing: batched JAX/MJX evaluation of humanoid landing robustness.

Implements Jo, Park, Oh, "Robust Landing Stabilization of Humanoid Robot on Uneven
Terrain via Admittance Control and Heel Strike Motion": momentum-based whole-body QP
control, heel-strike walking and hybrid admittance control, evaluated in MuJoCo/MJX.
"""

__version__ = "0.1.0"
