#!/usr/bin/env python3
"""The reference integration as users would otherwise do it: SciPy's solve_ivp.

One chain, the paper's Fig. 1 setup (`gchain run` defaults: N = 1000, five impurities of
mass 0.1 around grain 500, v_i = 0.1, wall below, probe at grain 300 every 0.01, to
t = 20), integrated by `scipy.integrate.solve_ivp` with DOP853 (its most accurate
explicit method) at gchain's reference tolerance (rtol 1e-10, atol = rtol * v_i), and by
`gchain run --method bs` at the same tolerance (and by gchain's fixed-step RK4 and
Verlet at dt = 1e-3, for their errors); since equal tolerances do not give equal
errors, solve_ivp also runs at tighter ones. Every probe series is compared with
`gchain run --method bs --rtol 1e-12`, and the script prints one CSV table of wall time,
right-hand-side evaluations and error to stdout. Logs go to stderr.

The right-hand side is vectorised NumPy, with gchain's cancellation-free Hertz force, so
the comparison is of integrators and their overhead, not of a careless force.

Requirements: numpy, scipy and a built gchain. From the repository root:

    python3 bench/baselines/scipy_reference.py --gchain target/release/gchain

Figures and the machine they came from are in BENCHMARKS.md.
"""

import argparse
import csv
import os
import subprocess
import sys
import tempfile
import time

import numpy as np

N, V_I, PROBE, T_END, SAMPLE_DT, RTOL = 1000, 0.1, 300, 20.0, 0.01, 1e-10


def log(msg):
    print(msg, file=sys.stderr, flush=True)


def fig1_chain():
    """(mass, delta, sqrt_delta, load, eta) of the default ChainSpec (src/model/chain.rs)."""
    eta, gravity, p = 5657.0, 1.0, 1.5
    mass = np.ones(N)
    mass[500 - 2 - 1 : 500 + 2] = 0.1  # grains 498..502, 1-based
    load = gravity * np.cumsum(mass)
    delta = np.array([(x / eta) ** (1.0 / p) for x in load])
    return mass, delta, np.sqrt(delta), load, eta


def make_rhs():
    mass, delta, sqrt_delta, load, eta = fig1_chain()
    inv_mass = 1.0 / mass
    calls = [0]

    def rhs(_t, y):
        calls[0] += 1
        psi, v = y[:N], y[N:]
        u = np.empty(N)
        u[:-1] = psi[:-1] - psi[1:]
        u[-1] = psi[-1]  # the wall contact
        a = delta + u
        s = np.sqrt(np.maximum(a, 0.0))
        g = np.where(a > 0.0, eta * u * (a + s * sqrt_delta + delta) / (s + sqrt_delta), -load)
        g_above = np.concatenate(([0.0], g[:-1]))
        return np.concatenate((v, (g_above - g) * inv_mass))

    return rhs, calls


def gchain_probe(gchain, method, rtol=RTOL):
    """(integration wall seconds, force evaluations, probe velocities) of `gchain run`."""
    with tempfile.TemporaryDirectory() as out:
        cmd = [gchain, "run", "--backend", "cpu", "--method", method, "--rtol", repr(rtol), "--out", out]
        done = subprocess.run(cmd, check=True, capture_output=True, text=True)
        line = next(l for l in done.stderr.splitlines() if "integrated in" in l)
        wall = float(line.split("integrated in ")[1].split(" s")[0])
        evals = int(line.split(", ")[-1].split(" force")[0])
        with open(os.path.join(out, "probes.csv"), newline="") as f:
            v = np.array([float(r["v"]) for r in csv.DictReader(f)])
    return wall, evals, v


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--gchain", default="target/release/gchain", help="the gchain binary")
    ap.add_argument("--method", default="DOP853", help="solve_ivp method")
    ap.add_argument("--scipy-rtol", default="1e-10,1e-11,1e-12,1e-13",
                    help="solve_ivp tolerances to try: its error at equal rtol is not gchain's")
    args = ap.parse_args()
    from scipy import __version__ as scipy_version
    from scipy.integrate import solve_ivp

    _, _, truth = gchain_probe(args.gchain, "bs", 1e-12)
    scale = np.abs(truth).max()
    rows = []
    # gchain's fixed-step schemes (dt = 1e-3) beside its reference, for the error each has.
    for method in ("bs", "rk4", "verlet"):
        wall, evals, v = gchain_probe(args.gchain, method)
        err = np.abs(v - truth).max() / scale
        rows.append((f"gchain {method}", "", RTOL if method == "bs" else "", wall, evals, err))
        log(f"gchain {method}: {wall:.3g} s, {evals} force evaluations, error {err:.2g}")

    y0 = np.zeros(2 * N)
    y0[N] = V_I
    t_eval = np.arange(int(round(T_END / SAMPLE_DT)) + 1) * SAMPLE_DT
    for rtol in (float(r) for r in args.scipy_rtol.split(",")):
        rhs, calls = make_rhs()
        start = time.perf_counter()
        sol = solve_ivp(rhs, (0.0, T_END), y0, method=args.method, rtol=rtol, atol=rtol * V_I, t_eval=t_eval)
        wall = time.perf_counter() - start
        if not sol.success:
            sys.exit(f"solve_ivp failed at rtol {rtol}: {sol.message}")
        err = np.abs(sol.y[N + PROBE - 1] - truth).max() / scale
        rows.append((f"scipy solve_ivp {args.method}", scipy_version, rtol, wall, calls[0], err))
        log(f"scipy {args.method} rtol {rtol:g}: {wall:.3g} s, {calls[0]} right-hand sides, error {err:.2g}")

    out = csv.writer(sys.stdout)
    out.writerow(["date", "code", "version", "rtol", "wall_s", "force_evaluations",
                  "max_rel_error_vs_gchain_bs_rtol_1e-12"])
    date = time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())
    version = subprocess.run([args.gchain, "--version"], capture_output=True, text=True).stdout.strip()
    for code, ver, rtol, wall, evals, err in rows:
        out.writerow([date, code, ver or version, rtol, f"{wall:.4g}", evals, f"{err:.2g}"])


if __name__ == "__main__":
    main()
