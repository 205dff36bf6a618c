#!/bin/bash
# One device call on an H100: (1) the QP levers (block-split factorization + 4 iterations)
# against engine 1's default controller (5 iterations), timed on the loop under WHILE command
# buffers, same process (time_qp4split_while_cmdbuf_h100_8192.log); (2) Table II at 250 terrains
# per experiment with those levers (reports/table2_gpu_h100_n250_qp4split), for the verdicts
# against the N = 500 reference run (same seed: same terrains).
python3 -m pip install -q --no-index --no-deps --no-compile --no-cache-dir --upgrade --target /tmp/site .whl_min/*.whl >/dev/null 2>&1 || exit 1
export PYTHONPATH=/tmp/site:$PWD PYTHONUNBUFFERED=1 MJX_LANDING_CACHE_DIR=$PWD/.gpu_cache
F="import warp\|import mujoco_warp"
nvidia-smi --query-gpu=name,memory.total --format=csv,noheader
t0=$(date +%s)
export XLA_FLAGS=--xla_gpu_enable_command_buffer=FUSION,CUBLAS,CUBLASLT,CUSTOM_CALL,CUDNN,CONDITIONAL,WHILE
timeout 215 python3 benchmarks/profile_scan.py --no-trace --batch 8192 --ticks 200 \
  --variant qp_iterations=4,qp_split=True --variant qp_iterations=5 \
  2>&1 | grep --line-buffered -v "$F" | tee $OUT/time_while.log
echo "profile done $(( $(date +%s) - t0 )) s"
mkdir -p out_gpu
timeout $(( 572 - $(date +%s) + t0 )) python3 -m mjx_landing table2 --terrains 250 \
  --controller qp_iterations=4,qp_split=true --out out_gpu/t2_250 \
  2>&1 | grep --line-buffered -v "$F" | tee $OUT/table2_250.log
echo "total $(( $(date +%s) - t0 )) s"
cp -r out_gpu/t2_250 $OUT/ 2>/dev/null
rm -rf $OUT/t2_250/shards
