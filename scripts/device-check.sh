#!/usr/bin/env bash
# The GPU check of issue 6, run once on a lent device machine from the repository root
# with `.dev` and `.gl` carried (prepared by scripts/device-prepare.sh):
#   device run: bash scripts/device-check.sh   (carry: .dev, .gl; timeout about 540 s)
# Writes seven files under $OUT (the device returns at most eight): the adapter, the GPU
# test log, a layout sweep of `gchain bench` (table and CSV), the current kernels against
# two earlier variants and the subgroup halo exchange against the workgroup one
# (global.txt), and one `gchain bench --compare` (table and CSV).
# The timeouts add up to 540 s; no card has run it yet.
# BUDGET, GLOBAL_BUDGET and COMPARE_BUDGET (grain-steps per measurement) shrink it for a
# trial run on lavapipe.
set -uo pipefail
OUT=${OUT:-out}
BUDGET=${BUDGET:-2e11}
GLOBAL_BUDGET=${GLOBAL_BUDGET:-5e10}
COMPARE_BUDGET=${COMPARE_BUDGET:-2e10}
G=.dev/gchain
source scripts/device-setup.sh
timeout 160 $G bench --backend gpu --precision f32,f64 --method verlet,rk4 \
    --chains 256,4096 --grains 2000,5000 --grains-per-thread 4,8,16 --budget "$BUDGET" \
    --out "$OUT/bench.csv" 2>&1 | tee "$OUT/bench.txt"
# The global-memory kernels, current (two barriers per step) and one-barrier (a35f6f3),
# on 4096 chains of 5000 grains: 0.6 GB of state and constants in f32, far more than the
# card's L2, so the figures can be held against its memory bandwidth (BENCHMARKS.md).
for g in $G .dev/gchain-one-barrier; do
    timeout 40 $g bench --backend gpu --precision f32,f64 --method verlet,rk4 --chains 4096 \
        --grains 5000 --global-kernel --budget "$GLOBAL_BUDGET" --out "/tmp/global-$(basename $g).csv" 2>&1 |
        tee -a "$OUT/global.txt"
done
# The resident kernels with naga's loop bounds and index clamps (5bb6d2c), against the
# current ones above, which have neither.
timeout 40 .dev/gchain-loop-bounded bench --backend gpu --precision f32,f64 --method verlet,rk4 \
    --chains 4096 --grains 2000 --budget "$BUDGET" --out /tmp/loop-bounded.csv 2>&1 | tee -a "$OUT/global.txt"
# 1000-grain chains as one warp (32 x 32, halos by subgroup shuffles, no barrier), the
# same layout with the workgroup exchange, and the default layout (8 per thread).
for halo in "" --workgroup-halo; do
    timeout 20 $G bench --backend gpu --precision f32,f64 --method verlet,rk4 --chains 4096 --grains 1000 \
        --grains-per-thread 32,8 $halo --budget "$GLOBAL_BUDGET" --out "/tmp/halo$halo.csv" 2>&1 |
        tee -a "$OUT/global.txt"
done
timeout 100 $G bench --compare --budget "$COMPARE_BUDGET" --results "$OUT/results.csv" 2>&1 | tee "$OUT/compare.txt"
