#!/bin/bash
# Device call (any machine): Table II at $N (default 1,000) terrains per experiment with the
# controller variant $V (on top of the current defaults), compile included, and its verdicts
# against the H100 run of the engine-2 settings (reports/table2_gpu_h100_n1000_fast) and the
# H200 run of the engine-1 defaults (reports/table2_gpu_h200_n500). The sweep folder $D lives
# in /tmp, which a warm machine keeps between calls: a run cut by the call's limit resumes
# there when the same command is called again.
V=${V:?set V}
[ -f /tmp/keep/site/mujoco/__init__.py ] || python3 -m pip install -q --no-index --no-deps --no-compile --no-cache-dir --upgrade --target /tmp/keep/site .whl_min/*.whl >/dev/null 2>&1 || exit 1
D=${D:-/tmp/keep/t2}
export PYTHONPATH=/tmp/keep/site:$PWD PYTHONUNBUFFERED=1 MJX_LANDING_CACHE_DIR=
F="import warp\|import mujoco_warp\|Failed to import"
nvidia-smi --query-gpu=name,memory.total --format=csv,noheader
t0=$(date +%s)
timeout ${T:-580} python3 -m mjx_landing table2 --terrains ${N:-1000} --controller $V --out $D 2>&1 | grep --line-buffered -v "$F" | tee $OUT/table2.log
echo "table2 done in $(( $(date +%s) - t0 )) s (rc ${PIPESTATUS[0]})" | tee -a $OUT/table2.log
for ref in reports/table2_gpu_h100_n1000_fast reports/table2_gpu_h200_n500; do
  echo "== against $ref" ; python3 benchmarks/qp_iterations_check.py --compare-only --out $D --reference $ref/results.parquet 2>&1 | grep -v "$F"
done | tee $OUT/verdicts.log
for f in results.parquet run.json table2.md table2.csv sweep.json success_vs_severity.png; do cp $D/$f $OUT/ 2>/dev/null; done
