#!/bin/bash
# Device call (a fresh machine; benchmarks/device/prepare.sh builds what it carries): the
# full loop and physics alone at batch 16384 under XLA flag sets (FLAGSETS, separated by
# ';', "none" = no flags): whether CUDA graphs over while loops and conditionals (XLA's
# command buffers) cut the launch gaps that traced kernel time leaves out of the loop's wall
# time. Stashes warp-lang's first half for call_warp.sh, as call_controller_levers.sh does.
mkdir -p /tmp/keep && cp .warpa/* /tmp/keep/
python3 -m pip install -q --no-index --no-deps --no-compile --no-cache-dir --upgrade --target /tmp/keep/site .whl_min/*.whl >/dev/null 2>&1 || exit 1
export PYTHONPATH=/tmp/keep/site:$PWD PYTHONUNBUFFERED=1
nvidia-smi --query-gpu=name,memory.total,driver_version --format=csv,noheader | tee $OUT/device.txt
t0=$(date +%s)
IFS=';' read -ra SETS <<< "${FLAGSETS:-none;--xla_gpu_enable_command_buffer=FUSION,CUBLAS,CUBLASLT,CUSTOM_CALL,CUDNN,CONDITIONAL,WHILE;--xla_gpu_enable_command_buffer=}"
for F in "${SETS[@]}"; do
  [ "$F" = none ] && F=""
  left=$(( ${BUDGET:-560} - ($(date +%s) - t0) ))
  [ $left -lt 100 ] && { echo "skipped (time): '$F'"; continue; }
  echo "== XLA_FLAGS='$F'" | tee -a $OUT/flags.log
  XLA_FLAGS="$F" python3 -c "import jax, jax.numpy as jnp; print(jax.jit(lambda x: x + 1)(jnp.ones(2)))" >/dev/null 2>$OUT/flagcheck.err \
    || { echo "flags refused: $(tail -2 $OUT/flagcheck.err)" | tee -a $OUT/flags.log; continue; }
  XLA_FLAGS="$F" timeout $(( left < 150 ? left : 150 )) python3 benchmarks/profile_scan.py --batch ${B:-16384} --ticks 200 --no-trace \
    --variant qp_iterations=4,qp_split=true 2>&1 | grep -v "import warp\|import mujoco_warp" | tee -a $OUT/flags.log
  echo "done at $(( $(date +%s) - t0 )) s" | tee -a $OUT/flags.log
done
