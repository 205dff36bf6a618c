#!/bin/bash
# One device call on an H100: the bench table with the fast QP settings (batch 8192, 16384)
# and engine 1's default controller (5 iterations, unsplit) at 8192, one process each, same
# machine; MuJoCo C in each run (bench_h100_qp_ab_*; 16384 did not fit in the call's time).
python3 -m pip install -q --no-index --no-deps --no-compile --no-cache-dir --upgrade --target /tmp/site .whl_min/*.whl >/dev/null 2>&1 || exit 1
export PYTHONPATH=/tmp/site:$PWD PYTHONUNBUFFERED=1 MJX_LANDING_CACHE_DIR=$PWD/.gpu_cache
F="import warp\|import mujoco_warp"
nvidia-smi --query-gpu=name,memory.total --format=csv,noheader
t0=$(date +%s)
timeout 280 python3 -m mjx_landing bench --controller qp_iterations=4,qp_split=true --batch 8192 16384 --ticks 300 \
  --json $OUT/bench_fast.json 2>&1 | grep --line-buffered -v "$F" | tee $OUT/bench_fast.log
echo "fast bench done $(( $(date +%s) - t0 )) s"
timeout $(( 400 - $(date +%s) + t0 )) python3 -m mjx_landing bench --batch 8192 --ticks 300 \
  --json $OUT/bench_default.json 2>&1 | grep --line-buffered -v "$F" | tee $OUT/bench_default.log
echo "total $(( $(date +%s) - t0 )) s"
