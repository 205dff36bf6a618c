#!/bin/bash
# Device call (a fresh machine; benchmarks/device/prepare.sh builds .whl_min): the Pallas
# inverse Cholesky kernel (mjx_landing/control/cholinv.py) against XLA's Cholesky and triangular
# inverse on the QP's stacks, then the full loop at batch 16384 with and without it
# (WBCConfig.qp_factor: auto, the default, is the kernel on a GPU; xla is the
# baseline), with the physics alone, in one profile_scan run; then, if time is left, a
# device-time trace of the loop with it.
python3 -m pip install -q --no-index --no-deps --no-compile --no-cache-dir --upgrade --target /tmp/keep/site .whl_min/*.whl >/dev/null 2>&1 || exit 1
export PYTHONPATH=/tmp/keep/site:$PWD PYTHONUNBUFFERED=1
nvidia-smi --query-gpu=name,memory.total,driver_version --format=csv,noheader | tee $OUT/device.txt
t0=$(date +%s)
timeout 170 python3 benchmarks/cholinv_bench.py --batch ${B:-16384} 2>&1 | tee $OUT/cholinv_bench.log
echo "micro done at $(( $(date +%s) - t0 )) s"
# The fastest configuration on the Newton blocks (the larger stack) for the loop.
best=$(grep "^best on the Newton blocks:" $OUT/cholinv_bench.log | sed 's/.*: //')
if [ -n "$best" ]; then
  for kv in $best; do
    case $kv in
      kernel=*) export MJX_LANDING_PALLAS_KERNEL=${kv#kernel=} ;;
      block=*) export MJX_LANDING_PALLAS_BLOCK=${kv#block=} ;;
      warps=*) export MJX_LANDING_PALLAS_WARPS=${kv#warps=} ;;
    esac
  done
  echo "loop with $best" | tee -a $OUT/cholinv_bench.log
fi
left=$(( ${BUDGET:-560} - ($(date +%s) - t0) ))
[ $left -gt 150 ] && timeout $left python3 benchmarks/profile_scan.py --batch ${B:-16384} --ticks 200 --no-trace \
  --variant qp_factor=auto --variant qp_factor=xla --variant qp_correctors=0 2>&1 \
  | grep -v "import warp\|import mujoco_warp" | tee $OUT/loop_pallas.log
left=$(( ${BUDGET:-560} - ($(date +%s) - t0) ))
# Where the time goes with the kernel, if time is left (a trace needs the command buffers off).
[ $left -gt 150 ] && XLA_FLAGS=--xla_gpu_enable_command_buffer= timeout $left python3 benchmarks/profile_scan.py \
  --batch ${B:-16384} --ticks 200 --variant qp_factor=auto 2>&1 | grep -v "import warp\|import mujoco_warp\|DeprecationWarning\|stats = dict" | tee $OUT/profile_pallas.log
echo "call done at $(( $(date +%s) - t0 )) s"
