#!/usr/bin/env bash
# The GPU check of issue 6, run once on a lent device machine from the repository root
# with `.dev` and `.gl` carried (prepared by scripts/device-prepare.sh):
#   device run: bash scripts/device-check.sh   (carry: .dev, .gl; timeout about 540 s)
# Writes everything under $OUT: the adapter, the GPU test log, a layout sweep of
# `gchain bench` and one `gchain bench --compare`. About 6 minutes on an H100.
# BUDGET and COMPARE_BUDGET (grain-steps per measurement) shrink it for a trial run on
# lavapipe.
set -uo pipefail
OUT=${OUT:-out}
BUDGET=${BUDGET:-2e11}
COMPARE_BUDGET=${COMPARE_BUDGET:-2e10}
mkdir -p "$OUT"
if ! ldconfig -p | grep -q 'libvulkan.so.1 '; then
    for f in .gl/*.deb; do dpkg -x "$f" /; done
    ldconfig
fi
if [ -f /usr/local/nvidia/share/vulkan/icd.d/nvidia_icd.json ]; then
    export VK_DRIVER_FILES=/usr/local/nvidia/share/vulkan/icd.d/nvidia_icd.json
fi
export GCHAIN_REQUIRE_GPU=1 WGPU_BACKEND=vulkan
G=.dev/gchain
{ nvidia-smi --query-gpu=name,driver_version,clocks.max.sm,memory.total --format=csv || true; $G info; } 2>&1 |
    tee "$OUT/adapter.txt"
for t in gpu_shaders gpu_engine; do
    timeout 120 .dev/$t --test-threads 1 2>&1 | tee "$OUT/test-$t.log" | tail -3
done
timeout 240 $G bench --backend gpu --precision f32,f64 --method verlet,rk4 \
    --chains 256,4096 --grains 2000,5000 --grains-per-thread 4,8,16 --budget "$BUDGET" \
    --out "$OUT/bench.csv" 2>&1 | tee "$OUT/bench.txt"
timeout 150 $G bench --compare --budget "$COMPARE_BUDGET" --results "$OUT/results.csv" 2>&1 | tee "$OUT/compare.txt"
