#!/bin/bash
# Device call right after call_paper_setup.sh (carry [".whl_min", ".warpa"] there) on the
# same warm machine: the second half of warp-lang arrives here (carry [".warpb"]), and
# the closed loop runs on MJX's Warp implementation (`--physics impl=warp`).
#   STAGE=bench   the bench of both implementations at BATCHES, one run, with the CPU
#                 peer rows on every host core (PEER ticks each; 0 leaves them out)
#   STAGE=table2  Table II at N terrains per experiment on Warp physics (the settings of
#                 reports/table2_gpu_h100_n1000_fast, its JAX run, to compare verdicts)
#   STAGE=profile where the Warp loop's device time goes, part by part of the tick
#                 (benchmarks/profile_scan.py at B rollouts): the controller's share after
#                 the physics moved to Warp, what a fused QP kernel has to win
[ -f /tmp/keep/site/mujoco/__init__.py ] || { echo "call 1's /tmp/keep/ is gone: not the same machine"; exit 3; }
if [ ! -f /tmp/keep/site/warp/bin/warp.so ]; then
  cat /tmp/keep/warp.so.xz.part_aa .warpb/warp.so.xz.part_ab > /tmp/warp.so.xz \
    && sha256sum -c .warpb/warp.so.xz.sha256 || exit 4
  tar xJf .warpb/warp_py.tar.xz -C /tmp/keep/site && mkdir -p /tmp/keep/site/warp/bin \
    && xz -dc /tmp/warp.so.xz > /tmp/keep/site/warp/bin/warp.so
fi
export PYTHONPATH=/tmp/keep/site:$PWD PYTHONUNBUFFERED=1 MJX_LANDING_CACHE_DIR=/tmp/keep/xla
python3 -c "import warp as wp; wp.init(); print('warp', wp.config.version, wp.get_cuda_devices())" 2>&1 | tail -1
M="python3 -m mjx_landing"
F="^Module \|iterations limit reached\|warn_overflow\|it/s\]$"
timed() { local t0=$(date +%s.%N); "$@"; echo "wall [s] $(echo "$(date +%s.%N) - $t0" | bc): $*"; }
case "${STAGE:-bench}" in
bench)
  PEER_FLAG=""; [ "${PEER:-1000}" != 0 ] && PEER_FLAG="--cpu-peer ${PEER:-1000}"
  timed timeout ${T:-560} $M bench --batch ${BATCHES:-8192 16384 32768} --ticks ${TICKS:-300} \
    --impl jax,warp $PEER_FLAG --json $OUT/bench_impl.json 2>&1 | grep -v "$F" | tail -40
  ;;
table2)
  timed timeout ${T:-570} $M table2 --terrains ${N:-1000} --physics impl=warp \
    --out $OUT/table2_warp_n${N:-1000} --no-progress 2>&1 | grep -v "$F" | tail -40
  ;;
profile)
  XLA_FLAGS=--xla_gpu_enable_command_buffer= timed timeout ${T:-560} python3 \
    benchmarks/profile_scan.py --batch ${B:-16384} --ticks ${TICKS:-200} --physics impl=warp \
    --variant qp_iterations=4 2>&1 | grep -v "$F" | tee $OUT/profile_warp.log | tail -40
  ;;
esac
