#!/bin/bash
# Builds, in the repository root, what the device calls in this folder carry (all of it
# git-excluded): .whl_min/ (mujoco, mujoco-mjx and the small packages the device image
# lacks, for its Python 3.12; the versions the test suite runs here) and, for
# call_warp.sh and call_warp_loop.sh, warp-lang in two halves that each fit one call's 64 MiB:
# warp.so xz-compressed and split into .warpa/ (with .whl_min in call 1) and .warpb/
# (with warp's Python files in call 2). warp-clang.so (CPU kernels only) is left out.
# Then, back to back on one warm machine (call 2 reads what call 1 left in /tmp/keep/):
#   run: BUDGET=340 bash benchmarks/device/call_controller_levers.sh
#        carry [".whl_min", ".warpa"]
#   run: bash benchmarks/device/call_warp.sh            carry [".warpb"]
#   run: V=qp_correctors=0 N=250 bash benchmarks/device/call_table2_variant.sh  carry [".whl_min"]
set -euo pipefail
cd "$(dirname "$0")/../.."
for p in /.whl_min/ /.warpa/ /.warpb/ /out_gpu/; do
  grep -qxF "$p" .git/info/exclude 2>/dev/null || echo "$p" >> .git/info/exclude
done
PLAT="--platform manylinux_2_28_x86_64 --platform manylinux_2_27_x86_64 --platform manylinux_2_17_x86_64 --platform manylinux2014_x86_64 --platform any"
DL="python3 -m pip download -q --no-deps --only-binary=:all: --python-version 3.12 --implementation cp $PLAT"
mkdir -p .whl_min .warpa .warpb
MJ=${MJ:-4.1.0} WARP=${WARP:-1.20.1}
rm -f .whl_min/*.whl .warpa/* .warpb/*
$DL -d .whl_min mujoco==$MJ mujoco-core==$MJ mujoco-mjx==$MJ glfw==2.11.1 \
  pyopengl==3.1.10 trimesh==5.2.4 qpsolvers==4.13.0 pyDOE3==1.6.2 markdown==3.10
tmp=$(mktemp -d)
$DL -d "$tmp" warp-lang==$WARP
(cd "$tmp" && unzip -q warp_lang-*.whl && rm -rf warp/examples warp/tests \
  && tar cJf warp_py.tar.xz --exclude=warp/bin warp warp_lang-*.dist-info \
  && xz -9e -T0 -c warp/bin/warp.so > warp.so.xz)
# The first half as large as call 1 allows next to .whl_min and the tracked files (one
# call carries 64 MiB = 67,108,864 bytes; 1 MB kept spare).
tracked=$(git ls-files -z | xargs -0 du -cb | tail -1 | cut -f1)
whl=$(du -cb .whl_min/*.whl | tail -1 | cut -f1)
split -b $(( 67108864 - 1000000 - tracked - whl )) -d -a 1 "$tmp/warp.so.xz" "$tmp/part_"
mv "$tmp/part_0" .warpa/warp.so.xz.part_aa
cat "$tmp"/part_[1-9] > .warpb/warp.so.xz.part_ab
cp "$tmp/warp_py.tar.xz" .warpb/
(cd "$tmp" && sha256sum warp.so.xz | sed 's|warp.so.xz|/tmp/warp.so.xz|') > .warpb/warp.so.xz.sha256
rm -rf "$tmp"
du -sh .whl_min .warpa .warpb
