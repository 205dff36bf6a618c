#!/bin/bash
# Device call 2 (the same warm machine as call_controller_levers.sh): MJX's Warp
# implementation against its JAX implementation, physics only, the walking scene on one
# terrain. warp-lang 1.18.0 (what mujoco-mjx 3.17 names) arrives in two halves:
# warp.so xz-compressed and split over calls 1 and 2, the Python part here.
# warp-clang.so (CPU kernels only) is left out.
[ -f /tmp/keep/site/mujoco/__init__.py ] || { echo "call 1's /tmp/keep/ is gone: not the same machine"; exit 3; }
cat /tmp/keep/warp.so.xz.part_aa .warpb/warp.so.xz.part_ab > /tmp/warp.so.xz && sha256sum -c .warpb/warp.so.xz.sha256 || exit 4
tar xJf .warpb/warp_py.tar.xz -C /tmp/keep/site && mkdir -p /tmp/keep/site/warp/bin && xz -dc /tmp/warp.so.xz > /tmp/keep/site/warp/bin/warp.so && ls -la /tmp/keep/site/warp/bin
export PYTHONPATH=/tmp/keep/site:$PWD PYTHONUNBUFFERED=1 JAX_COMPILATION_CACHE_DIR=/tmp/keep/jaxcache
python3 -c "import warp as wp; wp.init(); print('warp', wp.config.version, wp.get_cuda_devices())" 2>&1 | tail -3
t0=$(date +%s)
for B in ${BATCHES:-4096 16384}; do
for S in ${STEPS:-600}; do
timeout ${T:-260} python3 - $B $S <<'PY' 2>&1 | grep -v "^Module \|iterations limit reached\|warn_overflow" | tee -a $OUT/warp.log
import json, os, sys, jax
from mjx_landing.sim import bench
B, S = int(sys.argv[1]), int(sys.argv[2])
progs = bench.programs(B, ticks=1, physics_steps=1)
row = bench.warp_vs_jax(progs.m_c, B, S)
row.update(batch=B, steps=S, device=str(jax.devices()[0].device_kind))
print(json.dumps(row))
with open(os.path.join(os.environ["OUT"], f"warp_{B}_{S}steps.json"), "w") as f:
    json.dump(row, f, indent=2)
PY
echo "B=$B steps=$S done at $(( $(date +%s) - t0 )) s" | tee -a $OUT/warp.log
done
done
