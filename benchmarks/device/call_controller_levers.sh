#!/bin/bash
# Device call 1 (a fresh machine; benchmarks/device/prepare.sh builds what it carries):
# the controller's share at batch 16384 with the defaults, with and without the QP's
# Gondzio corrector, then batch 32768 and, if time is left, where the time goes (trace).
# Also stashes the first half of warp-lang for call_warp.sh in /tmp/keep/, which stays on
# a warm machine between calls (the repository's ignored folders do not).
mkdir -p /tmp/keep && cp .warpa/* /tmp/keep/ && ls -la /tmp/keep
python3 -m pip install -q --no-index --no-deps --no-compile --no-cache-dir --upgrade --target /tmp/keep/site .whl_min/*.whl >/dev/null 2>&1 || exit 1
export PYTHONPATH=/tmp/keep/site:$PWD PYTHONUNBUFFERED=1 JAX_COMPILATION_CACHE_DIR=/tmp/keep/jaxcache
F="import warp\|import mujoco_warp"
nvidia-smi --query-gpu=name,memory.total,driver_version --format=csv,noheader | tee $OUT/device.txt
python3 -c "import jax, mujoco; print(jax.__version__, mujoco.__version__, jax.devices())" 2>&1 | grep -v "$F"
CAPS=solver_iterations=4,ls_iterations=4
t0=$(date +%s)
timeout 330 python3 benchmarks/profile_scan.py --batch 16384 --ticks 200 --no-trace --physics $CAPS \
  --variant qp_iterations=4,qp_split=true --variant qp_iterations=4,qp_split=true,qp_correctors=0 2>&1 | grep -v "$F" | tee $OUT/variants_16384.log
echo "variants done at $(( $(date +%s) - t0 )) s"
left=$(( ${BUDGET:-560} - ($(date +%s) - t0) ))
[ $left -gt 130 ] && timeout 130 python3 benchmarks/profile_scan.py --batch 32768 --ticks 200 --no-trace --physics $CAPS \
  --variant qp_iterations=4,qp_split=true,qp_correctors=0 2>&1 | grep -v "$F" | tee $OUT/variants_32768.log
echo "32768 done at $(( $(date +%s) - t0 )) s"
left=$(( ${BUDGET:-560} - ($(date +%s) - t0) ))
[ $left -gt 150 ] && XLA_FLAGS=--xla_gpu_enable_command_buffer= timeout $left python3 benchmarks/profile_scan.py \
  --batch 16384 --ticks 200 --physics $CAPS --variant qp_iterations=4,qp_split=true 2>&1 | grep -v "$F\|DeprecationWarning\|stats = dict" | tee $OUT/profile_16384.log
echo "call 1 done at $(( $(date +%s) - t0 )) s"
