#!/bin/bash
# One device call on an H100: the bench at batch 8192, 300 ticks, with the fast QP settings
# (4 iterations, split), MJX's solver caps 4/4 against 8/8 (bench_h100_caps_ab_*).
python3 -m pip install -q --no-index --no-deps --no-compile --no-cache-dir --upgrade --target /tmp/site .whl_min/*.whl >/dev/null 2>&1 || exit 1
export PYTHONPATH=/tmp/site:$PWD PYTHONUNBUFFERED=1 MJX_LANDING_CACHE_DIR=
F="import warp\|import mujoco_warp"
C=qp_iterations=4,qp_split=true
timeout 200 python3 -m mjx_landing bench --batch 8192 --ticks 300 --controller $C --physics solver_iterations=4,ls_iterations=4 --json $OUT/bench_caps44.json 2>&1 | grep -v "$F" | tee $OUT/bench_caps44.log
timeout 180 python3 -m mjx_landing bench --batch 8192 --ticks 300 --controller $C --json $OUT/bench_caps88.json 2>&1 | grep -v "$F" | tee $OUT/bench_caps88.log
