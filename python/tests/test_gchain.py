"""The Python module against the command line and the library's promises: equal
results bit for bit, ensembles, the GPU through lavapipe, errors, Ctrl-C, a sweep and
its fits. The CLI binary is target/release/gchain (built by `cargo test --release`), or
$GCHAIN_BIN."""

import csv
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

import gchain

ROOT = Path(__file__).resolve().parents[2]
GCHAIN = os.environ.get("GCHAIN_BIN", str(ROOT / "target" / "release" / "gchain"))


def cli(*args, cwd=None):
    out = subprocess.run([GCHAIN, *args], capture_output=True, text=True, cwd=cwd)
    assert out.returncode == 0, out.stderr
    return out


def read_csv(path):
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


def has_adapter():
    return len(gchain.info()) > 0


SMALL = dict(grains=300, impurity_depth=150, probes=[40, 100], t_end=3.0)


@pytest.mark.parametrize("precision", ["f64", "f32"])
def test_results_equal_the_cli_files_bit_for_bit(tmp_path, precision):
    args = ["run", "--backend", "cpu", "--precision", precision, "--grains", "300", "--impurity-depth", "150"]
    args += ["--probe", "40,100", "--t-end", "3", "--impulse", "0.1,2", "--snapshot-at", "1,3", "--out", str(tmp_path)]
    cli(*args)
    r = gchain.run(impulse=[0.1, 2], snapshot_at=[1, 3], backend="cpu", precision=precision, **SMALL)
    assert r.v.dtype == (np.float32 if precision == "f32" else np.float64)
    rows = read_csv(tmp_path / "probes.csv")
    long = r.probes_long()
    assert len(rows) == len(long["t"])
    for k, row in enumerate(rows):
        assert int(row["chain"]) == long["chain"][k] and int(row["grain"]) == long["grain"][k]
        # Python's float() of Rust's shortest round-trip text is the same double.
        assert float(row["t"]) == long["t"][k]
        assert float(row["v"]) == float(long["v"][k])
        assert float(row["psi"]) == float(long["psi"][k])
    energy = read_csv(tmp_path / "energy.csv")
    assert [float(e["energy"]) for e in energy] == list(r.energy["energy"])
    snaps = read_csv(tmp_path / "snapshots.csv")
    assert [float(s["v"]) for s in snaps] == list(r.snapshots["v"])
    chains = read_csv(tmp_path / "chains.csv")
    assert [float(c["impulse"]) for c in chains] == list(r.chains["impulse"])
    assert r.info["plan"] == __import__("json").loads((tmp_path / "run.json").read_text())["plan"]


def test_a_list_for_an_axis_is_an_ensemble_over_every_combination():
    r = gchain.run(impulse=np.array([0.1, 1.0, 5.0]), impurity_mass=[0.1, 2.0], backend="cpu", **SMALL)
    assert r.v.shape == (6, 2, 301)
    # The command line's order: impulse, the last axis, varies fastest.
    assert list(r.chains["impulse"]) == [0.1, 1.0, 5.0] * 2
    assert list(r.chains["impurity_mass"]) == [0.1] * 3 + [2.0] * 3
    assert r.complete
    zipped = gchain.run(impulse=[0.1, 1.0], impurity_depth=[100, 200], zip=[["impulse", "impurity_depth"]], backend="cpu",
                        grains=300, probes=40, t_end=1.0)
    assert zipped.v.shape[0] == 2
    assert list(zipped.chains["impurity_depth"]) == [100, 200]


def test_default_run_is_the_paper_fig1_setup_with_its_shape():
    r = gchain.run(impulse=[0.1, 1], backend="cpu")
    assert r.v.shape == (2, 1, 2001)
    assert list(r.probes) == [300]
    # Energy is conserved to Verlet's accuracy at dt = 1e-3.
    e = r.energy["energy"][r.energy["chain"] == 0]
    assert abs(e - e[0]).max() / e[0] < 1e-3


def test_forces_named_are_taken_and_auto_is_resolved_to_one_of_them():
    # Both forms give the same records to rounding; info says which one ran.
    runs = {f: gchain.run(backend="cpu", forces=f, **SMALL) for f in ["auto", "small-strain", "exact"]}
    assert runs["small-strain"].info["backend"]["forces"] == "small-strain"
    assert runs["exact"].info["backend"]["forces"] == "exact"
    taken = runs["auto"].info["backend"]["forces"]
    assert taken in ("small-strain", "exact")
    assert np.array_equal(runs["auto"].v, runs[taken].v)
    peak = np.abs(runs["exact"].v).max()
    assert 0 < np.abs(runs["small-strain"].v - runs["exact"].v).max() <= 1e-12 * peak
    with pytest.raises(ValueError, match="invalid forces"):
        gchain.run(backend="cpu", forces="fast", **SMALL)


@pytest.mark.skipif(not has_adapter() and not os.environ.get("GCHAIN_REQUIRE_GPU"), reason="no wgpu adapter")
def test_gpu_runs_through_lavapipe_and_matches_the_cpu():
    cpu = gchain.run(impulse=[0.1, 1.0], backend="cpu", **SMALL)
    gpu = gchain.run(impulse=[0.1, 1.0], backend="gpu", **SMALL)
    assert gpu.info["backend"]["backend"] == "gpu"
    peak = np.abs(cpu.v).max(axis=2, keepdims=True)
    assert (np.abs(gpu.v - cpu.v) / peak).max() < 1e-12


def test_verification_table_against_bulirsch_stoer():
    r = gchain.run(impulse=[0.1, 1.0], backend="cpu", verify=2, **SMALL)
    assert len(r.verification["chain"]) == 2
    assert r.verified
    assert (r.verification["deviation"] <= r.verification["allowed"]).all()
    assert r.verification["pass"].dtype == bool and r.verification["chain"].dtype == np.int64
    # Without verify the table is empty, its columns of the same types.
    empty = gchain.run(impulse=0.1, backend="cpu", **SMALL).verification
    assert all(len(c) == 0 for c in empty.values())
    assert empty["pass"].dtype == bool and empty["chain"].dtype == np.int64


@pytest.mark.parametrize(
    "kwargs, needle",
    [
        (dict(grains=1), "invalid grains"),
        (dict(dt=-1e-3), "invalid dt"),
        (dict(method="leapfrog"), "invalid method"),
        (dict(probes=5000), "invalid probe"),
        (dict(impulse=[]), "invalid impulse: the list is empty"),
        (dict(impurity_depth=2.5), "invalid impurity_depth"),
        (dict(sample_dt=0.0015), "invalid sample-dt"),
        (dict(precision="f16"), "invalid precision"),
        (dict(dt=0.05, sample_dt=0.05), "invalid dt: 0.05 exceeds the estimated stability limit"),
        (dict(kicks=[(1,)]), r"invalid kicks: \(1,\) is not \(grain, velocity\)"),
        (dict(impurity_blocks=[(300, "five", 1.0)]), "invalid impurity_blocks"),
        (dict(t_end=1e12), "invalid sample-dt: the run would hold"),
    ],
)
def test_bad_input_raises_value_error_naming_the_parameter(kwargs, needle):
    with pytest.raises(ValueError, match=needle):
        gchain.run(backend="cpu", **{**SMALL, **kwargs})


def test_bad_input_message_is_the_cli_message(tmp_path):
    out = subprocess.run([GCHAIN, "run", "--dt", "-1", "--out", str(tmp_path)], capture_output=True, text=True)
    assert out.returncode == 2
    with pytest.raises(ValueError) as e:
        gchain.run(dt=-1)
    assert str(e.value) in out.stderr


def test_gpu_errors_raise_gpu_error():
    if has_adapter():
        # An adapter name that matches none.
        with pytest.raises(gchain.GpuError):
            gchain.run(backend="gpu", adapter="no-such-adapter-anywhere", **SMALL)
    else:
        with pytest.raises(gchain.GpuError):
            gchain.run(backend="gpu", **SMALL)


# Each call runs for many seconds uninterrupted.
LONG_CALLS = {
    "run": "gchain.run(grains=20000, impurity_depth=10000, probes=100, t_end=500, backend='cpu')",
    "scatter": "gchain.scatter(impurity_depth=[20000, 30000], impulse=1.0, backend='cpu')",
    "bench": "gchain.bench(grains=[1000] * 60, chains=1, precision='f64', method='rk4', budget=5e7)",
}


@pytest.mark.parametrize("call", LONG_CALLS)
def test_ctrl_c_raises_keyboard_interrupt_within_a_second_and_leaves_no_thread(call):
    code = (
        "import gchain, threading, sys\n"
        "try:\n"
        f"    {LONG_CALLS[call]}\n"
        "except KeyboardInterrupt:\n"
        "    print('interrupted', threading.active_count(), flush=True)\n"
        "    sys.exit(3)\n"
    )
    p = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    time.sleep(2.0)
    assert p.poll() is None, "the run ended before the signal"
    sent = time.monotonic()
    p.send_signal(signal.SIGINT)
    out, err = p.communicate(timeout=30)
    took = time.monotonic() - sent
    assert p.returncode == 3, err
    assert out.split() == ["interrupted", "1"], out
    assert took < 1.0, f"{took:.2f} s from Ctrl-C to KeyboardInterrupt"


def test_scatter_and_fit_match_the_cli(tmp_path):
    cli("scatter", "--impurity-depth", "300:500:100", "--impulse", "0.1", "--backend", "cpu", "--out", str(tmp_path))
    s = gchain.scatter(impurity_depth=range(300, 501, 100), impulse=0.1, backend="cpu")
    rows = read_csv(tmp_path / "scatter.csv")
    assert s.columns == list(rows[0])
    assert len(s) == len(rows) == 3
    for k, row in enumerate(rows):
        for name in ("r11", "r22", "r21", "inc1", "ref1_t"):
            assert (float(row[name]) if row[name] else float("nan")) == pytest.approx(s[name][k], abs=0, nan_ok=True)
        assert row["flags"] == s["flags"][k]
    fits = gchain.fit(s)
    from_file = gchain.fit(tmp_path / "scatter.csv")
    cli_fits = read_csv(tmp_path / "fit.csv")
    assert list(fits["beta"]) == list(from_file["beta"]) == [float(f["beta"]) for f in cli_fits]
    t, v, twin = s.series(0)
    assert len(t) == len(v) == len(twin)


def test_scatter_takes_the_chain_and_general_keywords_as_the_cli_flags(tmp_path):
    # A horizontal chain under F0 = 100, damped, of heavier grains: the same rows as the
    # command line's; an unloaded horizontal chain is refused naming the precompression.
    flags = ["--gravity", "0", "--precompression", "100", "--grain-mass", "2", "--damping", "1e-4", "--drag", "1e-3"]
    cli("scatter", "--impurity-depth", "300", "--impulse", "0.01", "--backend", "cpu", *flags, "--out", str(tmp_path))
    s = gchain.scatter(
        impurity_depth=300, impulse=0.01, backend="cpu", gravity=0, precompression=100, grain_mass=2, damping=1e-4, drag=1e-3
    )
    row = read_csv(tmp_path / "scatter.csv")[0]
    for name in ("r11", "r22", "ref1_t", "t_ref_estimate", "grains"):
        assert float(row[name]) == pytest.approx(s[name][0], abs=0)
    column = gchain.scatter(impurity_depth=300, impulse=0.01, backend="cpu")
    assert s["t_ref_estimate"][0] > 1.3 * column["t_ref_estimate"][0]
    with pytest.raises(ValueError, match="precompression"):
        gchain.scatter(impurity_depth=300, impulse=0.01, backend="cpu", gravity=0)


def test_scatter_takes_further_kicks_as_a_sweep_files_general_kick(tmp_path):
    # `gchain scatter` refuses --kick but takes `[general] kick` from a sweep file; the
    # keyword gives the same row, a kick changes the record, and one outside the chain
    # is refused naming the kick.
    (tmp_path / "sweep.toml").write_text(
        '[sweep]\nimpurity_depth = 300\nimpulse = 0.1\n\n[general]\nkick = ["250:-0.05"]\n'
    )
    cli("scatter", "--config", str(tmp_path / "sweep.toml"), "--backend", "cpu", "--out", str(tmp_path / "out"))
    row = read_csv(tmp_path / "out" / "scatter.csv")[0]
    s = gchain.scatter(impurity_depth=300, impulse=0.1, backend="cpu", kicks=[(250, -0.05)])
    for name in ("r11", "r22", "inc1", "ref1_t", "grains"):
        assert float(row[name]) == pytest.approx(s[name][0], abs=0)
    plain = gchain.scatter(impurity_depth=300, impulse=0.1, backend="cpu")
    assert s["inc1"][0] != plain["inc1"][0]
    with pytest.raises(ValueError, match="kick"):
        gchain.scatter(impurity_depth=300, impulse=0.1, backend="cpu", kicks=[(100000, 1.0)])


def test_scatter_and_locate_take_the_forces_as_the_cli_flag(tmp_path):
    # A named form is taken as `--forces` takes it (the CLI's row exactly); the two forms
    # differ by rounding only, so the ratios agree far inside any physical tolerance.
    cli("scatter", "--impurity-depth", "300", "--impulse", "0.1", "--backend", "cpu", "--forces", "small-strain", "--out", str(tmp_path))
    row = read_csv(tmp_path / "scatter.csv")[0]
    rows = {f: gchain.scatter(impurity_depth=300, impulse=0.1, backend="cpu", forces=f) for f in ("small-strain", "exact")}
    for name in ("r11", "r22", "inc1"):
        assert float(row[name]) == pytest.approx(rows["small-strain"][name][0], abs=0)
        assert rows["small-strain"][name][0] == pytest.approx(rows["exact"][name][0], rel=1e-9)
    with pytest.raises(ValueError, match="invalid forces"):
        gchain.scatter(impurity_depth=300, impulse=0.1, backend="cpu", forces="fast")
    with pytest.raises(ValueError, match="invalid forces"):
        gchain.locate(np.arange(50) * 0.01, np.linspace(0, 1e-3, 50), probe=100, backend="cpu", forces="fast")


def test_to_pandas_tables():
    pd = pytest.importorskip("pandas")
    r = gchain.run(impulse=[0.1, 1.0], backend="cpu", **SMALL)
    df = r.to_pandas()
    assert list(df.columns) == ["chain", "grain", "t", "v", "psi"]
    assert len(df) == 2 * 2 * 301
    assert isinstance(r.to_pandas("chains"), pd.DataFrame)
    with pytest.raises(ValueError, match="invalid table"):
        r.to_pandas("nope")


def test_bench_reports_throughput():
    b = gchain.bench(backend="cpu", precision="f64", method="verlet", chains=[1, 4], grains=200, budget=1e6)
    assert len(b) == 2
    assert (b["grain_steps_per_s"] > 0).all()
    assert list(b["backend"]) == ["cpu", "cpu"]


def test_bench_measures_the_general_chain_as_the_cli_does():
    b = gchain.bench(
        backend="cpu", precision="f32", method=["verlet", "rk4"], chains=2, grains=200, budget=1e5, general=True
    )
    assert list(b["backend"]) == ["cpu-general", "cpu-general"]
    assert (b["grain_steps_per_s"] > 0).all()


def test_parquet_files_read_by_pandas_equal_the_csv_files(tmp_path):
    pd = pytest.importorskip("pandas")
    pytest.importorskip("pyarrow")
    run = ["run", "--backend", "cpu", "--grains", "300", "--impurity-depth", "150", "--probe", "40,100", "--t-end", "3"]
    for fmt in ("csv", "parquet"):
        cli(*run, "--impulse", "0.1,2", "--snapshot-at", "1,3", "--format", fmt, "--out", str(tmp_path / fmt))
    for table in ("probes", "snapshots", "energy"):
        # Python's float() reads Rust's shortest round-trip text back to the same double.
        reals = {name: float for name in ("t", "v", "psi", "energy")}
        from_csv = pd.read_csv(tmp_path / "csv" / f"{table}.csv", converters=reals)
        from_parquet = pd.read_parquet(tmp_path / "parquet" / f"{table}.parquet")
        assert list(from_parquet.columns) == list(from_csv.columns)
        # Typed columns: whole numbers stay integers, values are the same doubles.
        pd.testing.assert_frame_equal(from_parquet, from_csv, check_dtype=False, check_exact=True)
        assert str(from_parquet["chain"].dtype) == "uint64"


def test_locate_finds_a_buried_block_in_a_noisy_record_and_rejects_bad_ones():
    kw = dict(grains=300, probes=30, t_end=16.0, backend="cpu")
    with_block = gchain.run(impurity_depth=150, impurity_count=3, impurity_mass=0.23, **kw)
    clean = gchain.run(impurity_count=0, **kw)
    v, c = with_block.v[0, 0], clean.v[0, 0]
    sigma = 0.02 * np.abs(v - c).max()
    # Seed 7 as in tests/locate.rs; EXPERIMENTS.md gives the intervals' measured coverage.
    noisy = v + np.random.default_rng(7).normal(0.0, sigma, v.size)
    found = gchain.locate(with_block.t, noisy, probe=30, grains=300, impurity_count=3, backend="cpu")
    assert found.detected
    assert abs(found.depth - 150) <= 2 and abs(found.mass / 0.23 - 1) < 0.1
    assert found.mass_interval[0] <= 0.23 <= found.mass_interval[1]
    assert len(found.best_fit) == v.size and len(found.candidates["depth"]) > 100
    with pytest.raises(ValueError, match="invalid measured"):
        gchain.locate(with_block.t[5:], noisy[5:], probe=30, grains=300, impurity_count=3)
    with pytest.raises(ValueError, match="invalid probe"):
        gchain.locate(with_block.t, noisy, probe=301, grains=300)


def test_locate_takes_the_columns_general_chain_keywords():
    # As tests/locate.rs: a horizontal column held by F0 = 100, with hertz dampers and a
    # slight taper, described to the search by the keywords that built the record.
    column = dict(gravity=0.0, precompression=100.0, damping=1e-4, taper=1e-4)
    kw = dict(grains=300, probes=30, t_end=16.0, backend="cpu", **column)
    with_block = gchain.run(impurity_depth=150, impurity_count=3, impurity_mass=0.23, **kw)
    clean = gchain.run(impurity_count=0, **kw)
    v, c = with_block.v[0, 0], clean.v[0, 0]
    sigma = 0.02 * np.abs(v - c).max()
    noisy = v + np.random.default_rng(7).normal(0.0, sigma, v.size)
    found = gchain.locate(with_block.t, noisy, probe=30, grains=300, impurity_count=3, backend="cpu", **column)
    assert found.detected
    assert abs(found.depth - 150) <= 2 and abs(found.mass / 0.23 - 1) < 0.1
    assert abs(found.noise / sigma - 1) < 0.2, "the clean model is the column's"
    with pytest.raises(ValueError, match="invalid gravity"):
        gchain.locate(with_block.t, noisy, probe=30, grains=300, gravity=0.0)
    with pytest.raises(ValueError, match="invalid damping"):
        gchain.locate(with_block.t, noisy, probe=30, grains=300, damping=-1.0)


def test_locate_warns_when_its_models_miss_a_record_by_more_than_its_noise():
    # As tests/locate.rs: a record without noise searched with f32 models.
    kw = dict(grains=300, probes=30, t_end=16.0, backend="cpu")
    r = gchain.run(impurity_depth=150, impurity_count=3, impurity_mass=0.23, **kw)
    search = dict(probe=30, grains=300, impurity_count=3, depth_range=(140, 160), backend="cpu")
    with pytest.warns(UserWarning, match="miss the record by more than its noise"):
        found = gchain.locate(r.t, r.v[0, 0], precision="f32", **search)
    assert found.misfit > 4


def test_bench_refuses_what_the_cli_refuses():
    for kwargs, needle in [(dict(chains=0), "invalid chains"), (dict(budget=float("nan")), "invalid budget")]:
        with pytest.raises(ValueError, match=needle):
            gchain.bench(backend="cpu", precision="f64", method="verlet", **kwargs)


def test_general_chain_keywords_reach_the_library_and_energy_balances():
    # A damped, dragged, tapered chain with two kicks and a heavy block: E + W = E(0).
    r = gchain.run(
        grains=80,
        impurity_count=0,
        impulse=0.2,
        kicks=[(40, -0.1)],
        impurity_blocks=[(60, 3, 4.0)],
        taper=0.002,
        damping=1e-3,
        drag=0.01,
        t_end=2.0,
        probes=[10, 70],
        backend="cpu",
        method="rk4",
    )
    e = np.asarray(r.energy["energy"])
    w = np.asarray(r.energy["dissipated"])
    assert w[-1] > 0.01 * e[0]
    assert r.chains["taper"][0] == 0.002 and r.chains["damping"][0] == 1e-3 and r.chains["drag"][0] == 0.01
    # RK4 at dt = 1e-3 balances to its own accuracy (orders: tests/general_chains.rs).
    assert np.max(np.abs(e + w - e[0])) < 1e-6 * e[0]
    with pytest.raises(ValueError, match="kick"):
        gchain.run(grains=80, impurity_count=0, kicks=[(81, 1.0)], backend="cpu", t_end=0.1)


def test_energy_dt_none_records_no_energy_and_the_same_probes():
    # As --no-energy: no series, and the damped chain's probes and snapshots unchanged.
    kw = dict(grains=80, impurity_count=0, damping=1e-3, drag=0.01, t_end=1.0, probes=[10], backend="cpu")
    with_energy = gchain.run(**kw)
    without = gchain.run(energy_dt=None, **kw)
    assert len(without.energy["energy"]) == 0 and len(with_energy.energy["energy"]) > 5
    assert np.array_equal(with_energy.v, without.v) and np.array_equal(with_energy.psi, without.psi)
    assert np.array_equal(with_energy.snapshots["v"], without.snapshots["v"])


@pytest.mark.skipif(not has_adapter() and not os.environ.get("GCHAIN_REQUIRE_GPU"), reason="no wgpu adapter")
def test_a_driven_damped_chain_runs_on_the_gpu_as_on_the_cpu():
    kw = dict(
        grains=120,
        impurity_depth=60,
        precompression=1.0,
        damping=1e-3,
        drive="top:displacement:gaussian:1e-3:0.4:0.1",
        t_end=1.0,
        probes=[1, 60],
        energy_dt=0.25,
        method="rk4",
    )
    cpu = gchain.run(backend="cpu", **kw)
    gpu = gchain.run(backend="gpu", **kw)
    assert gpu.info["backend"]["backend"] == "gpu"
    peak = np.abs(cpu.v).max(axis=2, keepdims=True)
    assert (np.abs(gpu.v - cpu.v) / peak).max() < 1e-12
    work = np.asarray(cpu.energy["work"])
    assert work[-1] > 0
    assert np.max(np.abs(np.asarray(gpu.energy["work"]) - work)) < 1e-12 * work[-1]


def test_the_package_and_its_examples_type_check_strictly_with_the_native_stubs():
    # The settings of python/pyproject.toml ([tool.mypy]: strict), on the package's source
    # and on the example scripts, which use it as a user would.
    python_dir = Path(__file__).resolve().parents[1]
    examples = python_dir.parent / "examples" / "python"
    done = subprocess.run(
        [sys.executable, "-m", "mypy", "gchain", str(examples)], cwd=python_dir, capture_output=True, text=True
    )
    assert done.returncode == 0, done.stdout + done.stderr


def test_the_native_stubs_match_the_built_module():
    # stubtest imports the installed module and compares every name, parameter and class
    # flag with gchain/_gchain.pyi as installed beside it.
    done = subprocess.run(
        [sys.executable, "-m", "mypy.stubtest", "gchain._gchain"], capture_output=True, text=True
    )
    assert done.returncode == 0, done.stdout + done.stderr