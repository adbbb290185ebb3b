#!/usr/bin/env bash
# The GPU check of issue 13 (a general chain costs at most 1.3x a uniform one per
# grain-step on the GPU kernels), run once on a lent device machine from the repository
# root with `.dev` and `.gl` carried (prepared by scripts/device-prepare.sh):
#   device run: bash scripts/device-general.sh   (carry: .dev, .gl; timeout about 420 s)
# Writes under $OUT: adapter.txt; tests.log (the GPU test binaries); general.csv (every
# measurement, `gchain bench`'s columns after the round and the path); general.txt (per
# scheme, precision and chain length: the median over rounds of general over uniform,
# each round's two runs back to back, their order reversed every other round, as
# BENCHMARKS.md's pairs on lavapipe and the CPU). The timeouts add up to 360 s.
# ROUNDS, CHAINS, BUDGET (grain-steps per measurement), CALL_TIMEOUT (seconds per bench
# call) and G (the gchain binary) shrink it for a trial run on lavapipe:
#   ROUNDS=2 CHAINS=64 BUDGET=2e7 G=target/release/gchain OUT=/tmp/o bash scripts/device-general.sh
set -uo pipefail
OUT=${OUT:-out}
ROUNDS=${ROUNDS:-4}
CHAINS=${CHAINS:-4096}
BUDGET=${BUDGET:-2e10}
CALL_TIMEOUT=${CALL_TIMEOUT:-30}
G=${G:-.dev/gchain}
source scripts/device-setup.sh
# CHAINS chains of 1000 and 5000 grains, both schemes and precisions, the uniform chain and
# the general one (`bench --general`: hertz damping, drag, a taper, a precompression).
rm -f /tmp/general-*.csv
for round in $(seq 1 "$ROUNDS"); do
    paths="uniform general"
    [ $((round % 2)) -eq 0 ] && paths="general uniform"
    for path in $paths; do
        flag=""
        [ "$path" = general ] && flag=--general
        timeout "$CALL_TIMEOUT" $G bench -q --backend gpu --precision f32,f64 --method verlet,rk4 \
            --chains "$CHAINS" --grains 1000,5000 $flag --budget "$BUDGET" --out "/tmp/general-$round-$path.csv" \
            >/dev/null ||
            echo "round $round, $path: bench failed or timed out" | tee -a "$OUT/general.txt"
    done
done
python3 - "$ROUNDS" "$OUT" <<'EOF' | tee -a "$OUT/general.txt"
import csv, os, statistics, sys
rounds, out = int(sys.argv[1]), sys.argv[2]
rates, header = {}, None
with open(f"{out}/general.csv", "w", newline="") as sink:
    writer = csv.writer(sink)
    for r in range(1, rounds + 1):
        for path in ("uniform", "general"):
            name = f"/tmp/general-{r}-{path}.csv"
            if not os.path.exists(name):
                continue
            with open(name) as f:
                rows = list(csv.DictReader(f))
            if header is None and rows:
                header = list(rows[0])
                writer.writerow(["round", "path"] + header)
            for row in rows:
                writer.writerow([r, path] + [row[k] for k in header])
                key = (row["method"], row["precision"], row["grains"])
                rates.setdefault(key, {}).setdefault(r, {})[path] = float(row["grain_steps_per_s"])
print("cost of the general chain: uniform / general grain-steps/s, median over rounds [min, max]")
for (method, precision, grains), by_round in sorted(rates.items()):
    pairs = [(v["uniform"], v["general"]) for v in by_round.values() if len(v) == 2]
    if not pairs:
        continue
    ratios = [u / g for u, g in pairs]
    print(f"{method:6s} {precision} {grains:>5s} grains: uniform {statistics.median(u for u, _ in pairs):.3e}, "
          f"general {statistics.median(g for _, g in pairs):.3e}, cost {statistics.median(ratios):.3f} "
          f"[{min(ratios):.3f}, {max(ratios):.3f}] ({len(pairs)} rounds)")
EOF
