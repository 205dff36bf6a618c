#!/bin/bash
# Device call: the paper setup and the evaluations that use it (docs/setups.md).
#   STAGE=calibrate  the calibration rule on seed 1 (200 terrains x 7 factors, FF, exp2),
#                    then writes sweeps/setups/paper.toml on the device from its choice and
#                    runs Table II with it (LAYOUT footstep or grid, N_T2 terrains, seed 2)
#   STAGE=table2     Table II with --setup paper, LAYOUT (footstep or grid), N terrains,
#                    seed 2 (B=<factor> writes paper.toml first, for a fresh machine)
#   STAGE=margin     the margin at SETUP (default: default) and, with time left, the grid bench
#   STAGE=stats      Fig. 5 (impacts) and Fig. 6/7 (tracking) over N_S terrains, --setup paper
#   STAGE=ablation   sweeps/ablation.toml (or SWEEP=sensitivity) at N_A terrains, --setup SETUP
# Every folder is under $OUT, so what a call finishes comes back; a folder carried back
# under resume/ is copied to $OUT first, so the sweep resumes from its saved chunks.
# Carry [".whl_min"] (benchmarks/device/prepare.sh builds it), and ".warpa" to stash the
# first half of warp-lang in /tmp/keep/ for call_warp_loop.sh, the call right after.
mkdir -p /tmp/keep && { [ -d .warpa ] && cp .warpa/* /tmp/keep/ || true; }
[ -f /tmp/keep/site/mujoco/__init__.py ] || python3 -m pip install -q --no-index --no-deps \
  --no-compile --no-cache-dir --upgrade --target /tmp/keep/site .whl_min/*.whl >/dev/null 2>&1 \
  || exit 1
export PYTHONPATH=/tmp/keep/site:$PWD PYTHONUNBUFFERED=1 MJX_LANDING_CACHE_DIR=/tmp/keep/xla
mkdir -p /tmp/keep/xla && chmod 700 /tmp/keep/xla
# A warm machine keeps what earlier calls finished in /tmp/keep/out (and the chosen factor in
# /tmp/keep/B); a fresh one gets it from the carried resume/ folder.
mkdir -p /tmp/keep/out && cp -r /tmp/keep/out/. "$OUT"/
[ -d resume ] && cp -r resume/. "$OUT"/
trap 'cp -r "$OUT"/. /tmp/keep/out/' EXIT
[ -z "$B" ] && [ -f /tmp/keep/B ] && B=$(cat /tmp/keep/B)
nvidia-smi --query-gpu=name,memory.total --format=csv,noheader
python3 -m mjx_landing --version
M="python3 -m mjx_landing"
paper() {  # sweeps/setups/paper.toml with swing_bandwidth = $1
  printf '%s\n' "name = \"paper\"" \
    "description = \"Swing-foot bandwidth factor $1, chosen by the calibration rule.\"" \
    "[controller]" "swing_bandwidth = $1" > sweeps/setups/paper.toml
}
timed() { local t0=$(date +%s.%N); "$@"; echo "wall [s] $(echo "$(date +%s.%N) - $t0" | bc): $*"; }
stage() {
case "$1" in
calibrate)
  timed timeout ${T_CAL:-330} $M calibrate --terrains ${N_CAL:-200} --seed 1 \
    --out $OUT/calibration_paper --no-progress 2>&1 | grep -v "it/s\]$" | tail -30
  B=$(python3 -c "import json; print(json.load(open('$OUT/calibration_paper/calibration.json'))['chosen_factor'])")
  echo "chosen factor: $B"
  echo "$B" > /tmp/keep/B
  [ "$B" = "None" ] && return 1
  paper "$B"; cp sweeps/setups/paper.toml $OUT/
  [ "${N_T2:-400}" = 0 ] && return 0
  timed timeout ${T_T2:-270} $M table2 --setup paper --layout ${LAYOUT:-footstep} \
    --terrains ${N_T2:-400} --seed 2 --out $OUT/table2_paper_${LAYOUT:-footstep} \
    --no-progress 2>&1 | grep -v "it/s\]$" | tail -40
  ;;
table2)
  [ -n "$B" ] && paper "$B"
  timed timeout ${T_T2:-560} $M table2 --setup paper --layout ${LAYOUT:-footstep} \
    --terrains ${N:-1000} --seed 2 --out $OUT/table2_paper_${LAYOUT:-footstep} --no-progress 2>&1 | grep -v "it/s\]$" | tail -40
  ;;
margin)
  [ -n "$B" ] && paper "$B"
  timed timeout ${T_M:-450} $M margin --setup ${SETUP:-default} --terrains ${N_M:-200} --levels 8 --seed 2 \
    --out $OUT/margin_${SETUP:-default} --no-progress 2>&1 | grep -v "it/s\]$" | tail -40
  [ "${T_B:-100}" = 0 ] && return 0
  timed timeout ${T_B:-100} $M bench --batch 4096 --ticks 300 --terrain-cost \
    --json $OUT/bench_grid.json 2>&1 | tail -20
  ;;
stats)
  [ -n "$B" ] && paper "$B"
  timed timeout ${T_I:-250} $M impacts --setup paper --terrains ${N_S:-200} --seed 2 \
    --out $OUT/impacts_paper --no-progress 2>&1 | grep -v "it/s\]$" | tail -30
  timed timeout ${T_TR:-300} $M tracking --setup paper --terrains ${N_S:-200} --seed 2 \
    --out $OUT/tracking_paper --no-progress 2>&1 | grep -v "it/s\]$" | tail -30
  ;;
ablation)
  [ -n "$B" ] && paper "$B"
  sed -i "s/^terrains = .*/terrains = ${N_A:-200}/" sweeps/${SWEEP:-ablation}.toml
  timed timeout ${T_A:-560} $M sweep ${SWEEP:-ablation} --setup ${SETUP:-paper} \
    --out $OUT/${SWEEP:-ablation}_${SETUP:-paper} --no-progress 2>&1 | grep -v "it/s\]$" | tail -60
  ;;
esac
}
# STAGES="margin table2" runs several stages in one call, in that order.
for st in ${STAGES:-${STAGE:-calibrate}}; do stage "$st" || break; done
