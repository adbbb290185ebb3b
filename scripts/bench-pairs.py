#!/usr/bin/env python3
"""Alternated pairs of `gchain bench` runs, the way BENCHMARKS.md's cost and speed-up
figures are measured on hosts whose speed drifts: each round runs every variant once,
the order reversed every other round, and each variant is compared to the first by the
median of the per-round ratios (with quartiles) and by the ratio of the best runs,
which interference can only lower.

    scripts/bench-pairs.py ROUNDS PRECISION METHOD LABEL=BINARY[:general] ...

e.g. the general chain's cost on one pinned CPU thread:
    scripts/bench-pairs.py 15 f32 rk4 uniform=target/release/gchain general=target/release/gchain:general
or two builds of the lavapipe kernels (LP_NUM_THREADS=1 keeps lavapipe on one thread):
    LP_NUM_THREADS=1 BACKEND=gpu CHAINS=256 BUDGET=8e8 COLUMN=device_grain_steps_per_s \\
        scripts/bench-pairs.py 7 f32 verlet old=/tmp/gchain-old new=target/release/gchain

Environment: BUDGET (grain-steps a run, default 1e8; prefer runs of 3000 steps or more,
whose fixed costs dilute a ratio less), GRAINS (1000), CHAINS (32), BACKEND (cpu), CPU
(the core `taskset` pins each run to, 1), COLUMN (the rate compared, default
grain_steps_per_s: wall time; device_grain_steps_per_s is the kernels' time).
"""
import csv
import os
import statistics
import subprocess
import sys
import tempfile


def main() -> None:
    if len(sys.argv) < 5:
        sys.exit(__doc__)
    rounds, precision, method = int(sys.argv[1]), sys.argv[2], sys.argv[3]
    env = os.environ.get
    variants = []
    for arg in sys.argv[4:]:
        label, binary = arg.split("=", 1)
        general = binary.endswith(":general")
        variants.append((label, binary.removesuffix(":general"), general))

    def rate(binary: str, general: bool) -> float:
        with tempfile.TemporaryDirectory() as tmp:
            out = os.path.join(tmp, "bench.csv")
            command = ["taskset", "-c", env("CPU", "1"), binary, "bench", "-q", "--backend", env("BACKEND", "cpu"),
                       "--chains", env("CHAINS", "32"), "--grains", env("GRAINS", "1000"), "--forces", "exact",
                       "--budget", env("BUDGET", "1e8"), "--precision", precision, "--method", method, "--out", out]
            if general:
                command.append("--general")
            subprocess.run(command, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
            with open(out) as f:
                return float(next(csv.DictReader(f))[env("COLUMN", "grain_steps_per_s")])

    rates = {label: [] for label, _, _ in variants}
    for r in range(rounds):
        for label, binary, general in variants if r % 2 == 0 else variants[::-1]:
            rates[label].append(rate(binary, general))
    base = rates[variants[0][0]]
    for label, _, _ in variants:
        xs = rates[label]
        ratios = [b / x for b, x in zip(base, xs)]
        q = statistics.quantiles(ratios, n=4) if len(ratios) > 1 else ratios * 3
        print(f"{precision} {method} {label:10s} median {statistics.median(xs):.4e} best {max(xs):.4e}  "
              f"first/this {statistics.median(ratios):.3f} [{q[0]:.3f}, {q[2]:.3f}] by best {max(base) / max(xs):.3f}")


if __name__ == "__main__":
    main()
