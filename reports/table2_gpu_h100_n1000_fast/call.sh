#!/bin/bash
# One device call on an H100: Table II at 1,000 terrains per experiment (8,000 rollouts), compile
# included, fast QP settings and MJX solver caps 4/4 (from 8/8).
python3 -m pip install -q --no-index --no-deps --no-compile --no-cache-dir --upgrade --target /tmp/site .whl_min/*.whl >/dev/null 2>&1 || exit 1
export PYTHONPATH=/tmp/site:$PWD PYTHONUNBUFFERED=1 MJX_LANDING_CACHE_DIR=$PWD/.gpu_cache
F="import warp\|import mujoco_warp"
nvidia-smi --query-gpu=name,memory.total --format=csv,noheader
mkdir -p out_gpu
t0=$(date +%s)
timeout ${T:-585} python3 -m mjx_landing table2 --terrains 1000 --controller qp_iterations=4,qp_split=true \
  --physics solver_iterations=4,ls_iterations=4 --out out_gpu/t2_1000 2>&1 | grep --line-buffered -v "$F" | tee $OUT/table2_1000.log
echo "table2 done in $(( $(date +%s) - t0 )) s (rc ${PIPESTATUS[0]})" | tee -a $OUT/table2_1000.log
cp -r out_gpu/t2_1000 $OUT/ 2>/dev/null
