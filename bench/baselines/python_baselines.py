#!/usr/bin/env python3
"""What users would otherwise write, measured beside gchain on the same machine.

The benchmark chain of `gchain bench` (N grains, Hertz contacts, wall below, impulse 1.0
on grain 1, five light impurities at depth N/2) advanced by the same velocity Verlet step
in three ways a physicist would write it without gchain:

- numpy: array code over (chains, grains), one expression per line, as in a notebook;
- numba: the plain two-pass loop of `throughput::plain_verlet_steps`, compiled by
  `@njit(parallel=True)` with chains spread over the cores by `prange`;
- jax: the numpy code under `jax.jit` with `lax.fori_loop` over the steps (XLA on CPU).

All three use gchain's arithmetic exactly (the same operations in the same order, the
subnormal flush included), so they compute the same numbers: before timing anything, each
one's whole-chain velocity after 3000 steps is compared with `gchain run --backend cpu`
and the script stops if they differ by more than the bound stated below. Then it times each
(the fastest of three runs, after a warm-up that compiles) and runs `gchain bench
--backend cpu` on the same ensemble on one thread and on all, and prints one CSV table
of grain-steps per second to stdout. Logs go to stderr.

Requirements: numpy, numba, jax (`pip install numpy numba jax`) and a built gchain
(`cargo build --release`). Example, from the repository root:

    python3 bench/baselines/python_baselines.py --gchain target/release/gchain

Figures and the machine they came from are in BENCHMARKS.md.
"""

import argparse
import csv
import io
import os
import subprocess
import sys
import tempfile
import time

import numpy as np

DT = 1e-3  # gchain's default step
VALIDATE_STEPS = 3000
# The agreement with gchain that a baseline must show before it is timed, relative to the
# largest |v| of the chain. numpy and numba do gchain's operations in gchain's order and
# agree bit for bit; XLA contracts multiply-adds into FMAs, so jax agrees only to rounding.
# In f64 the bound is the GPU engine's (1e-12). In f32 a baseline's error against gchain's
# f64 may be at most F32_SLACK times gchain's own f32 error against its f64.
F64_BOUND = 1e-12
F32_SLACK = 2.0
TINY = {"f64": 2.0**-511, "f32": 2.0**-63}  # Real::TINY
DTYPE = {"f64": np.float64, "f32": np.float32}


def log(msg):
    print(msg, file=sys.stderr, flush=True)


# --- the chain, as src/model/chain.rs builds it (in f64, then rounded to the precision) ---


def bench_chain(grains, prec):
    """(inv_mass, delta, sqrt_delta, static_force, eta) of `throughput::bench_spec`."""
    eta, gravity, p = 5657.0, 1.0, 1.5
    mass = np.ones(grains)
    count, depth = 5, grains // 2
    first = max(depth - count // 2, 0)
    mass[first - 1 : first - 1 + count] = 0.1  # grain numbers are 1-based
    load = gravity * np.cumsum(mass)
    delta = np.array([(x / eta) ** (1.0 / p) for x in load])  # libm pow, as Rust's powf
    t = DTYPE[prec]
    return (
        (1.0 / mass).astype(t),
        delta.astype(t),
        np.sqrt(delta).astype(t),
        load.astype(t),
        t(eta),
    )


def initial_state(chains, grains, prec):
    t = DTYPE[prec]
    psi = np.zeros((chains, grains), dtype=t)
    v = np.zeros((chains, grains), dtype=t)
    v[:, 0] = t(1.0)
    return psi, v, np.zeros_like(psi)


# --- numpy ---


def numpy_steps(c, state, steps, prec):
    inv_mass, delta, sqrt_delta, static_force, eta = c
    t = DTYPE[prec]
    dt, h, tiny, zero = t(DT), t(0.5 * DT), t(TINY[prec]), t(0.0)
    psi, v, acc = state
    g_above = np.zeros_like(psi)
    for _ in range(steps):
        v = v + h * acc
        psi = psi + dt * v
        psi = np.where(np.abs(psi) < tiny, zero, psi)
        u = np.empty_like(psi)
        u[:, :-1] = psi[:, :-1] - psi[:, 1:]
        u[:, -1] = psi[:, -1]  # the wall contact
        a = delta + u
        s = np.sqrt(np.maximum(a, zero))
        g = np.where(a > zero, eta * u * (a + s * sqrt_delta + delta) / (s + sqrt_delta), -static_force)
        g_above[:, 1:] = g[:, :-1]
        acc = (g_above - g) * inv_mass
        v = v + h * acc
    return psi, v, acc


# --- numba ---


def make_numba_steps():
    import numba

    @numba.njit(parallel=True, fastmath=False)
    def steps_numba(inv_mass, delta, sqrt_delta, static_force, eta, psi, v, acc, dt, h, tiny, steps):
        chains, n = psi.shape
        zero = psi.dtype.type(0.0)
        for c in numba.prange(chains):
            for _ in range(steps):
                for j in range(n):
                    v[c, j] += h * acc[c, j]
                    x = psi[c, j] + dt * v[c, j]
                    psi[c, j] = zero if abs(x) < tiny else x
                g_above = zero
                for j in range(n):
                    below = psi[c, j + 1] if j + 1 < n else zero
                    u = psi[c, j] - below
                    a = delta[j] + u
                    s = np.sqrt(max(a, zero))
                    g = eta * u * (a + s * sqrt_delta[j] + delta[j]) / (s + sqrt_delta[j]) if a > zero else -static_force[j]
                    acc[c, j] = (g_above - g) * inv_mass[j]
                    v[c, j] += h * acc[c, j]
                    g_above = g

    def run(c, state, steps, prec):
        t = DTYPE[prec]
        psi, v, acc = (np.ascontiguousarray(x) for x in state)
        steps_numba(*c, psi, v, acc, t(DT), t(0.5 * DT), t(TINY[prec]), steps)
        return psi, v, acc

    return run


# --- jax ---


def make_jax_steps():
    import jax

    jax.config.update("jax_enable_x64", True)
    import jax.numpy as jnp

    @jax.jit(static_argnames=("steps",))
    def steps_jax(c, psi, v, acc, steps):
        inv_mass, delta, sqrt_delta, static_force, eta = c
        t = psi.dtype
        dt, h = jnp.asarray(DT, t), jnp.asarray(0.5 * DT, t)
        tiny = jnp.asarray(TINY["f64"] if t == jnp.float64 else TINY["f32"], t)
        zero = jnp.zeros((), t)

        def step(_, carry):
            psi, v, acc = carry
            v = v + h * acc
            psi = psi + dt * v
            psi = jnp.where(jnp.abs(psi) < tiny, zero, psi)
            u = jnp.concatenate([psi[:, :-1] - psi[:, 1:], psi[:, -1:]], axis=1)
            a = delta + u
            s = jnp.sqrt(jnp.maximum(a, zero))
            g = jnp.where(a > zero, eta * u * (a + s * sqrt_delta + delta) / (s + sqrt_delta), -static_force)
            g_above = jnp.concatenate([jnp.zeros_like(g[:, :1]), g[:, :-1]], axis=1)
            acc = (g_above - g) * inv_mass
            return psi, v + h * acc, acc

        return jax.lax.fori_loop(0, steps, step, (psi, v, acc))

    def run(c, state, steps, prec):
        out = steps_jax(tuple(jnp.asarray(x) for x in c), *(jnp.asarray(x) for x in state), steps=steps)
        return tuple(np.asarray(jax.block_until_ready(x)) for x in out)

    return run


# --- gchain ---


def gchain_velocity(gchain, grains, prec, steps):
    """Whole-chain velocity of `gchain run --backend cpu` after `steps` Verlet steps."""
    t_end = steps * DT
    with tempfile.TemporaryDirectory() as out:
        cmd = [gchain, "run", "-q", "--backend", "cpu", "--precision", prec, "--grains", str(grains),
               "--impulse", "1", "--impurity-depth", str(grains // 2), "--probe", "1",
               "--t-end", repr(t_end), "--sample-dt", repr(t_end), "--energy-dt", repr(t_end),
               "--snapshot-at", repr(t_end), "--out", out]
        subprocess.run(cmd, check=True)
        with open(os.path.join(out, "snapshots.csv"), newline="") as f:
            rows = [r for r in csv.DictReader(f) if r["chain"] == "0"]
    v = np.zeros(grains)
    for r in rows:
        v[int(r["grain"]) - 1] = float(r["v"])
    return v


def gchain_rate(gchain, chains, grains, prec, budget, threads):
    """grain-steps/s of `gchain bench --backend cpu` (Verlet) on `threads` threads."""
    env = dict(os.environ, RAYON_NUM_THREADS=str(threads))
    with tempfile.NamedTemporaryFile(suffix=".csv") as out:
        cmd = [gchain, "bench", "-q", "--backend", "cpu", "--precision", prec, "--method", "verlet",
               "--chains", str(chains), "--grains", str(grains), "--budget", str(int(budget)),
               "--out", out.name]
        subprocess.run(cmd, check=True, env=env, stdout=subprocess.DEVNULL)
        rows = list(csv.DictReader(io.StringIO(open(out.name).read())))
    return max(float(r["grain_steps_per_s"]) for r in rows)


# --- timing ---


def fastest_rate(run, c, chains, grains, prec, seconds):
    """Grain-steps/s, the fastest of three runs each about `seconds` long."""
    run(c, initial_state(chains, grains, prec), 20, prec)  # compiles (numba, jax)
    start = time.perf_counter()
    run(c, initial_state(chains, grains, prec), 20, prec)
    per_step = max((time.perf_counter() - start) / 20, 1e-9)
    steps = max(20, int(seconds / per_step))
    best = float("inf")
    for _ in range(3):
        state = initial_state(chains, grains, prec)
        start = time.perf_counter()
        run(c, state, steps, prec)
        best = min(best, time.perf_counter() - start)
    return chains * grains * steps / best


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--gchain", default="target/release/gchain", help="the gchain binary")
    ap.add_argument("--chains", type=int, default=64)
    ap.add_argument("--grains", type=int, default=1000)
    ap.add_argument("--precision", default="f32,f64")
    ap.add_argument("--only", default="numpy,numba,jax", help="which baselines to run")
    ap.add_argument("--seconds", type=float, default=1.0, help="length of each timed run")
    args = ap.parse_args()

    makers = {"numpy": lambda: numpy_steps, "numba": make_numba_steps, "jax": make_jax_steps}
    runs = {name: makers[name]() for name in args.only.split(",")}
    cores = os.cpu_count()
    table = []
    exact = gchain_velocity(args.gchain, args.grains, "f64", VALIDATE_STEPS)
    scale = np.abs(exact).max()

    def deviation(v, reference):
        return max(np.abs(v[k].astype(np.float64) - reference).max() for k in range(len(v))) / scale

    for prec in args.precision.split(","):
        c = bench_chain(args.grains, prec)
        reference = gchain_velocity(args.gchain, args.grains, prec, VALIDATE_STEPS)
        own_error = deviation(reference[None, :], exact)
        bound = F64_BOUND if prec == "f64" else F32_SLACK * own_error
        for name, run in runs.items():
            _, v, _ = run(c, initial_state(2, args.grains, prec), VALIDATE_STEPS, prec)
            err = deviation(v, reference)
            log(f"{name} {prec}: after {VALIDATE_STEPS} steps, max |v - gchain {prec}| = {err:.1e} of max |v|")
            if prec == "f32":
                err_exact = deviation(v, exact)
                log(f"  against gchain f64 {err_exact:.1e}; gchain f32 itself {own_error:.1e}")
            else:
                err_exact = err
            if err_exact > bound:
                sys.exit(f"{name} {prec}: error {err_exact:.1e} > bound {bound:.1e}: not timed")
            rate = fastest_rate(run, c, args.chains, args.grains, prec, args.seconds)
            threads = cores if name in ("numba", "jax") else 1
            table.append((name, prec, threads, rate, err))
            log(f"{name} {prec}: {rate:.3g} grain-steps/s")
        budget = 3 * table[-1][3] * args.seconds  # a few seconds of gchain at most
        for threads in (1, cores):
            rate = gchain_rate(args.gchain, args.chains, args.grains, prec, max(budget, 2e8), threads)
            table.append((f"gchain native CPU, {threads} thread(s)", prec, threads, rate, 0.0))
            log(f"gchain {prec} on {threads} thread(s): {rate:.3g} grain-steps/s")

    date = time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())
    machine = f"{cpu_model()}, {cores} threads"
    versions = code_versions(args.gchain, runs)
    out = csv.writer(sys.stdout)
    out.writerow(["date", "machine", "code", "version", "precision", "threads_available", "chains", "grains",
                  "grain_steps_per_s", "max_rel_diff_to_gchain"])
    for name, prec, threads, rate, err in table:
        version = versions["gchain" if name.startswith("gchain") else name]
        out.writerow([date, machine, name, version, prec, threads, args.chains, args.grains, f"{rate:.4g}",
                      f"{err:.2g}"])


def cpu_model():
    try:
        with open("/proc/cpuinfo") as f:
            return next(l.split(":", 1)[1].strip() for l in f if l.startswith("model name"))
    except (OSError, StopIteration):
        import platform

        return platform.machine()


def code_versions(gchain, runs):
    import importlib.metadata as md

    found = {name: md.version(name) for name in runs}
    found["gchain"] = subprocess.run([gchain, "--version"], capture_output=True, text=True).stdout.strip()
    return found


if __name__ == "__main__":
    main()
