#!/bin/bash
# Device call (any machine): the cost of the progress callback inside the compiled loop.
# `bench --progress-cost` times the full loop with and without it (2000 control ticks:
# two reports per rollout, one per simulated second), same batch, same programs otherwise.
# Carry [".whl_min"] (benchmarks/device/prepare.sh builds it).
[ -f /tmp/keep/site/mujoco/__init__.py ] || python3 -m pip install -q --no-index --no-deps --no-compile --no-cache-dir --upgrade --target /tmp/keep/site .whl_min/*.whl >/dev/null 2>&1 || exit 1
export PYTHONPATH=/tmp/keep/site:$PWD PYTHONUNBUFFERED=1 MJX_LANDING_CACHE_DIR=
nvidia-smi --query-gpu=name,memory.total --format=csv,noheader
python3 -m mjx_landing --version
timeout ${T:-560} python3 -m mjx_landing bench --batch ${B:-8192} --ticks ${TICKS:-2000} \
  --progress-cost --json $OUT/bench_progress.json 2>&1 | tee $OUT/bench_progress.log
