//! `gchain._gchain`: the thin native layer under the `gchain` Python package. Each
//! function takes the keywords the Python wrapper normalised (axes as lists, enums as
//! their CLI names), builds the same library values the command line builds, runs with
//! the GIL released (and Ctrl-C turned into a stop request), and hands back numpy arrays
//! and plain dicts. The Python package (`gchain/__init__.py`) owns the documented API.

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::Duration;

use numpy::{PyArray1, PyArrayMethods};
use pyo3::create_exception;
use pyo3::exceptions::{PyKeyboardInterrupt, PyOSError, PyRuntimeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList};

use gchain::experiment::files::read_scatter;
use gchain::experiment::fit::{fit, Fits};
use gchain::experiment::locate::{Locate, Record};
use gchain::experiment::scatter::Separation;
use gchain::experiment::sweep::{ScatterTable, Sweep};
use gchain::integrate::Method;
use gchain::io::parquet::Column;
use gchain::model::general::{Disorder, DisorderLaw, DisorderOf};
use gchain::model::{Bottom, ChainSpec, Damping, DampingLaw, Forces, Impurities, Kick, Profile};
use gchain::simulate::plan::default_snapshots;
use gchain::simulate::{Integration, Observation, RunPlan};
use gchain::throughput::{BenchBackend, BenchChain, BenchGrid, BenchRow, GpuTuning};
use gchain::{BackendChoice, Ensemble, EnsembleSpec, Error, Precision, Results};

create_exception!(
    _gchain,
    GpuError,
    PyRuntimeError,
    "The GPU could not be used (no adapter, a lost device, a limit)."
);

/// The library's error as the Python exception a caller expects.
fn py_err(e: Error) -> PyErr {
    match e {
        Error::InvalidParameter { .. } => PyValueError::new_err(e.to_string()),
        Error::Gpu(_) => GpuError::new_err(e.to_string()),
        Error::Interrupted => PyKeyboardInterrupt::new_err(e.to_string()),
        Error::Io { .. } | Error::Csv { .. } => PyOSError::new_err(e.to_string()),
        Error::NonFinite { .. } => PyRuntimeError::new_err(e.to_string()),
    }
}

/// Runs `work` on another thread with the GIL released, checking for signals every 50 ms:
/// on Ctrl-C the run is asked to stop, joined (no thread is left running) and the
/// signal's exception (KeyboardInterrupt) raised.
fn interruptible<T: Send>(
    py: Python<'_>,
    stop: Arc<AtomicBool>,
    work: impl FnOnce() -> gchain::Result<T> + Send,
) -> PyResult<T> {
    std::thread::scope(|scope| {
        let handle = scope.spawn(work);
        while !handle.is_finished() {
            if let Err(signal) = py.check_signals() {
                stop.store(true, Ordering::SeqCst);
                py.detach(|| {
                    let _ = handle.join();
                });
                return Err(signal);
            }
            py.detach(|| std::thread::sleep(Duration::from_millis(50)));
        }
        let result = py.detach(|| handle.join());
        match result {
            Ok(result) => result.map_err(py_err),
            Err(_) => Err(PyRuntimeError::new_err("gchain: the run panicked (a bug: please report it)")),
        }
    })
}

/// The value of keyword `key` (the wrapper always passes every keyword).
fn get<'py, T: FromPyObjectOwned<'py>>(kw: &Bound<'py, PyDict>, key: &str) -> PyResult<T> {
    let value = kw.get_item(key)?.ok_or_else(|| PyValueError::new_err(format!("missing keyword {key}")))?;
    value.extract::<T>().map_err(|e| {
        let e: PyErr = e.into();
        PyValueError::new_err(format!("invalid {key}: {e}"))
    })
}

/// A keyword naming one of `names`, as on the command line.
fn choice<T: Copy>(kw: &Bound<'_, PyDict>, key: &str, names: &[(&str, T)]) -> PyResult<T> {
    named(key, &get::<String>(kw, key)?, names)
}

/// A keyword naming a list of `names`.
fn choices<T: Copy>(kw: &Bound<'_, PyDict>, key: &str, names: &[(&str, T)]) -> PyResult<Vec<T>> {
    get::<Vec<String>>(kw, key)?.iter().map(|name| named(key, name, names)).collect()
}

/// What `name`, the value of keyword `key`, names among `names`.
fn named<T: Copy>(key: &str, name: &str, names: &[(&str, T)]) -> PyResult<T> {
    names.iter().find(|(n, _)| *n == name).map(|(_, v)| *v).ok_or_else(|| {
        let all: Vec<&str> = names.iter().map(|(n, _)| *n).collect();
        PyValueError::new_err(format!("invalid {key}: {name:?}; use one of {}", all.join(", ")))
    })
}

fn method(kw: &Bound<'_, PyDict>) -> PyResult<Method> {
    choice(kw, "method", &[("verlet", Method::Verlet), ("rk4", Method::Rk4), ("bs", Method::Bs)])
}

fn forces(kw: &Bound<'_, PyDict>) -> PyResult<Forces> {
    choice(kw, "forces", &Forces::ALL.map(|f| (f.name(), f)))
}

const PRECISIONS: [(&str, Precision); 2] = [("f32", Precision::F32), ("f64", Precision::F64)];

fn precision(kw: &Bound<'_, PyDict>) -> PyResult<Precision> {
    choice(kw, "precision", &PRECISIONS)
}

fn backend(kw: &Bound<'_, PyDict>) -> PyResult<BackendChoice> {
    choice(
        kw,
        "backend",
        &[("auto", BackendChoice::Auto), ("cpu", BackendChoice::Cpu), ("gpu", BackendChoice::Gpu)],
    )
}

/// The `kicks` keyword: further initial velocities `(grain, v)`.
fn kicks(kw: &Bound<'_, PyDict>) -> PyResult<Vec<Kick>> {
    let kicks: Vec<(usize, f64)> = get(kw, "kicks")?;
    Ok(kicks.into_iter().map(|(grain, velocity)| Kick { grain, velocity }).collect())
}

/// The ensemble of `gchain.run`'s keywords, as `gchain run` resolves its flags.
fn ensemble_of(kw: &Bound<'_, PyDict>) -> PyResult<Ensemble> {
    let profile_files: Vec<String> = get(kw, "profile")?;
    let profiles = profile_files.iter().map(|p| read_profile(p)).collect::<PyResult<Vec<_>>>()?;
    let spec = EnsembleSpec {
        grains: get(kw, "grains")?,
        exponent: get(kw, "exponent")?,
        eta: get(kw, "eta")?,
        gravity: get(kw, "gravity")?,
        impurity_count: get(kw, "impurity_count")?,
        impurity_mass: get(kw, "impurity_mass")?,
        impurity_depth: get(kw, "impurity_depth")?,
        impulse: get(kw, "impulse")?,
        taper: get(kw, "taper")?,
        decoration: get(kw, "decoration")?,
        disorder: get(kw, "disorder")?,
        disorder_seed: get(kw, "disorder_seed")?,
        profile: profiles,
        precompression: get(kw, "precompression")?,
        damping: get(kw, "damping")?,
        drag: get(kw, "drag")?,
        zip: get(kw, "zip")?,
        base: ChainSpec {
            grain_mass: get(kw, "grain_mass")?,
            diameter: get(kw, "diameter")?,
            impulse_grain: get(kw, "impulse_grain")?,
            bottom: choice(kw, "bottom", &[("wall", Bottom::Wall), ("free", Bottom::Free)])?,
            kicks: kicks(kw)?,
            blocks: blocks(kw)?,
            profile: Profile { disorder: disorder_shape(kw)?, ..Profile::default() },
            damping: Damping { law: damping_law(kw)?, ..Damping::default() },
            drive: drive(kw)?,
            ..ChainSpec::default()
        },
    };
    let t_end: f64 = get(kw, "t_end")?;
    let snapshot_at: Option<Vec<f64>> = get(kw, "snapshot_at")?;
    let plan = RunPlan {
        integration: Integration {
            method: method(kw)?,
            precision: precision(kw)?,
            dt: get(kw, "dt")?,
            rtol: get(kw, "rtol")?,
            atol: get(kw, "atol")?,
            t_end,
            allow_unstable: get(kw, "allow_unstable")?,
            forces: forces(kw)?,
        },
        observation: Observation {
            probes: get(kw, "probes")?,
            sample_dt: get(kw, "sample_dt")?,
            snapshot_times: snapshot_at.unwrap_or_else(|| default_snapshots(t_end)),
            energy_dt: get(kw, "energy_dt")?,
        },
    };
    plan.validate().map_err(py_err)?;
    let mut ensemble =
        Ensemble::new(&spec).map_err(py_err)?.plan(plan).backend(backend(kw)?).verify(get(kw, "verify")?);
    ensemble.adapter = get(kw, "adapter")?;
    ensemble.f32_fallback = get(kw, "f32_fallback")?;
    Ok(ensemble)
}

/// The `impurity_blocks` keyword: `[(depth, count, mass), ...]`.
fn blocks(kw: &Bound<'_, PyDict>) -> PyResult<Vec<Impurities>> {
    let blocks: Vec<(usize, usize, f64)> = get(kw, "impurity_blocks")?;
    Ok(blocks.into_iter().map(|(depth, count, mass)| Impurities { depth, count, mass }).collect())
}

/// The disorder's `disorder_of` and `disorder_law` keywords (its spread and seed are axes
/// of an ensemble, one value each in a sweep).
fn disorder_shape(kw: &Bound<'_, PyDict>) -> PyResult<Disorder> {
    Ok(Disorder {
        of: choice(kw, "disorder_of", &[("mass", DisorderOf::Mass), ("radius", DisorderOf::Radius)])?,
        law: choice(
            kw,
            "disorder_law",
            &[("uniform", DisorderLaw::Uniform), ("lognormal", DisorderLaw::Lognormal)],
        )?,
        ..Disorder::default()
    })
}

/// The `damping_law` keyword.
fn damping_law(kw: &Bound<'_, PyDict>) -> PyResult<DampingLaw> {
    choice(kw, "damping_law", &[("hertz", DampingLaw::Hertz), ("linear", DampingLaw::Linear)])
}

/// The `drive` keyword, as `--drive` reads it (a samples file relative to the working
/// directory).
fn drive(kw: &Bound<'_, PyDict>) -> PyResult<Option<gchain::model::Drive>> {
    let drive: Option<String> = get(kw, "drive")?;
    drive
        .map(|d| gchain::config::general::parse_drive(&d, std::path::Path::new(".")))
        .transpose()
        .map_err(py_err)
}

/// A `grain,radius[,mass]` profile file.
fn read_profile(path: &str) -> PyResult<gchain::model::general::Listed> {
    gchain::config::general::read_profile(std::path::Path::new(path)).map_err(py_err)
}

/// `values` as a 1-d numpy array.
fn array<'py, T: numpy::Element>(py: Python<'py>, values: Vec<T>) -> Bound<'py, PyArray1<T>> {
    PyArray1::from_vec(py, values)
}

/// Probe series `[chain][probe][sample]`, in f32 for an f32 run (the values are f32's).
/// An f64 array takes the series' memory as it is; an f32 one is a new array of half the
/// size, the f64 values freed once it is made.
fn probe_array(
    py: Python<'_>,
    a: gchain::ensemble::ProbeArray,
    precision: Precision,
) -> PyResult<Bound<'_, PyAny>> {
    let shape = a.shape();
    let values = a.into_vec();
    Ok(match precision {
        Precision::F64 => array(py, values).reshape(shape)?.into_any(),
        Precision::F32 => {
            array(py, values.into_iter().map(|x| x as f32).collect()).reshape(shape)?.into_any()
        }
    })
}

/// A table's columns as a dict of numpy arrays (lists for text), the file's names.
fn columns_dict(py: Python<'_>, columns: Vec<Column>) -> PyResult<Bound<'_, PyDict>> {
    let d = PyDict::new(py);
    for column in columns {
        match column {
            Column::Whole(name, v) => d.set_item(name, array(py, v))?,
            Column::Real(name, v) => d.set_item(name, array(py, v))?,
            Column::MaybeReal(name, v) => {
                d.set_item(name, array(py, v.into_iter().map(|x| x.unwrap_or(f64::NAN)).collect()))?
            }
            Column::Text(name, v) => d.set_item(name, PyList::new(py, v)?)?,
            Column::Flag(name, v) => d.set_item(name, array(py, v))?,
        }
    }
    Ok(d)
}

/// The Python form of `r`, which it consumes: the probe series, most of a large run's
/// memory, become numpy arrays without a copy.
fn results_dict(py: Python<'_>, mut r: Results) -> PyResult<Bound<'_, PyDict>> {
    // Before the series are taken from `r`.
    let info = gchain::io::run::run_json(&r, Vec::new());
    let d = PyDict::new(py);
    let precision = r.plan.integration.precision;
    d.set_item("t", array(py, std::mem::take(&mut r.t)))?;
    d.set_item("probes", array(py, r.probes.iter().map(|&p| p as u64).collect()))?;
    d.set_item("v", probe_array(py, std::mem::take(&mut r.v), precision)?)?;
    d.set_item("psi", probe_array(py, std::mem::take(&mut r.psi), precision)?)?;
    d.set_item("samples", array(py, r.chains.iter().map(|c| c.samples as u64).collect()))?;

    let specs = &r.specs;
    let chains = PyDict::new(py);
    let column = |f: &dyn Fn(&ChainSpec) -> f64| array(py, specs.iter().map(f).collect());
    let whole = |f: &dyn Fn(&ChainSpec) -> usize| array(py, specs.iter().map(|s| f(s) as u64).collect());
    chains.set_item("chain", array(py, (0..specs.len() as u64).collect()))?;
    chains.set_item("grains", whole(&|s| s.grains))?;
    chains.set_item("exponent", column(&|s| s.exponent))?;
    chains.set_item("eta", column(&|s| s.eta))?;
    chains.set_item("gravity", column(&|s| s.gravity))?;
    chains.set_item("grain_mass", column(&|s| s.grain_mass))?;
    chains.set_item("impurity_count", whole(&|s| s.impurities.count))?;
    chains.set_item("impurity_mass", column(&|s| s.impurities.mass))?;
    chains.set_item("impurity_depth", whole(&|s| s.impurities.depth))?;
    chains.set_item("bottom", PyList::new(py, specs.iter().map(|s| s.bottom.name()))?)?;
    chains.set_item("impulse_grain", whole(&|s| s.impulse_grain))?;
    chains.set_item("impulse", column(&|s| s.impulse))?;
    // The general parameters that are axes, numeric, for every run.
    chains.set_item("taper", column(&|s| s.profile.taper))?;
    chains.set_item("decoration", column(&|s| s.profile.decoration))?;
    chains.set_item("disorder", column(&|s| s.profile.disorder.spread))?;
    chains.set_item("disorder_seed", array(py, specs.iter().map(|s| s.profile.disorder.seed).collect()))?;
    chains.set_item("precompression", column(&|s| s.precompression))?;
    chains.set_item("damping", column(&|s| s.damping.coefficient))?;
    chains.set_item("drag", column(&|s| s.damping.drag))?;
    d.set_item("chains", chains)?;

    let every: Vec<usize> = (0..r.chains.len()).collect();
    d.set_item("energy", columns_dict(py, gchain::io::run::energy_table(&r, &every, true))?)?;
    d.set_item("snapshots", columns_dict(py, gchain::io::run::snapshot_table(&r, &every))?)?;

    d.set_item("verification", columns(py, &r.verification)?)?;
    d.set_item("info", info)?;
    d.set_item("notes", PyList::new(py, &r.notes)?)?;
    Ok(d)
}

/// `gchain.run`: integrates the ensemble of the keywords.
#[pyfunction]
fn run<'py>(py: Python<'py>, kw: &Bound<'py, PyDict>) -> PyResult<Bound<'py, PyDict>> {
    let stop = Arc::new(AtomicBool::new(false));
    let ensemble = ensemble_of(kw)?.stop_on(stop.clone());
    let results = interruptible(py, stop, move || ensemble.run())?;
    results_dict(py, results)
}

/// A sweep's measured table, kept native so that `fit` works on it as `gchain fit` does.
#[pyclass(module = "gchain._gchain", frozen)]
struct NativeTable {
    table: ScatterTable,
}

/// The columns of a table of serde rows (scatter.csv's, fit.csv's, verify.csv's), as
/// numpy arrays (floats with NaN for an unmeasured value, whole numbers as int64, flags
/// as bool) and lists of str; a column's kind is that of its cells, or of the default
/// row's where the table has none, so that an empty table's arrays have their types.
fn columns<'py, R: serde::Serialize + Default>(py: Python<'py>, rows: &[R]) -> PyResult<Bound<'py, PyDict>> {
    let values: Vec<serde_json::Value> =
        rows.iter().map(|r| serde_json::to_value(r).expect("rows serialise")).collect();
    let prototype = serde_json::to_value(R::default()).expect("rows serialise");
    let d = PyDict::new(py);
    for name in names_of::<R>() {
        let name = name.as_str();
        let cells: Vec<&serde_json::Value> = values.iter().map(|v| &v[name]).collect();
        let kind = |is: fn(&serde_json::Value) -> bool| {
            if cells.is_empty() {
                is(&prototype[name])
            } else {
                cells.iter().all(|c| is(c))
            }
        };
        if kind(serde_json::Value::is_string) {
            d.set_item(name, PyList::new(py, cells.iter().map(|c| c.as_str().unwrap_or("")))?)?;
        } else if kind(serde_json::Value::is_boolean) {
            d.set_item(name, array(py, cells.iter().map(|c| c.as_bool().unwrap_or(false)).collect()))?;
        } else if kind(|c| c.is_u64() || c.is_i64()) {
            d.set_item(name, array(py, cells.iter().map(|c| c.as_i64().unwrap_or(0)).collect()))?;
        } else {
            d.set_item(name, array(py, cells.iter().map(|c| c.as_f64().unwrap_or(f64::NAN)).collect()))?;
        }
    }
    Ok(d)
}

/// The column names of a table of serde rows, in order: the header its files have
/// ([`gchain::io::header_of`]).
fn names_of<R: serde::Serialize + Default>() -> Vec<String> {
    gchain::io::header_of::<R>().expect("rows serialise").iter().map(String::from).collect()
}

#[pymethods]
impl NativeTable {
    /// scatter.csv's columns.
    fn columns<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        columns(py, &self.table.rows)
    }

    /// fit.csv's columns for rows with `min_depth <= d_imp`.
    fn fit<'py>(&self, py: Python<'py>, min_depth: usize) -> PyResult<Bound<'py, PyDict>> {
        let fits: Fits = fit(&self.table, min_depth);
        columns(py, &fits.rows)
    }

    /// The probe series behind row `point`: times, with impurities, and the twin's (or None).
    fn series<'py>(&self, py: Python<'py>, point: usize) -> PyResult<Bound<'py, PyAny>> {
        let s = self.table.series.get(point).ok_or_else(|| {
            PyValueError::new_err(format!(
                "invalid point: {point}; the table has {} series",
                self.table.series.len()
            ))
        })?;
        let twin = s.twin.clone().map(|tw| array(py, tw).into_any());
        Ok((array(py, s.times.clone()), array(py, s.with_impurities.clone()), twin)
            .into_pyobject(py)?
            .into_any())
    }

    fn __len__(&self) -> usize {
        self.table.rows.len()
    }
}

/// A chain beyond what is swept or searched, one value each, as `gchain scatter` and
/// `gchain locate` take it (a sweep's impurity-free twin keeps all of it but the blocks).
fn one_chain(kw: &Bound<'_, PyDict>) -> PyResult<ChainSpec> {
    let profile: Option<String> = get(kw, "profile")?;
    Ok(ChainSpec {
        gravity: get(kw, "gravity")?,
        eta: get(kw, "eta")?,
        grain_mass: get(kw, "grain_mass")?,
        precompression: get(kw, "precompression")?,
        blocks: blocks(kw)?,
        profile: Profile {
            taper: get(kw, "taper")?,
            decoration: get(kw, "decoration")?,
            disorder: Disorder {
                spread: get(kw, "disorder")?,
                seed: get(kw, "disorder_seed")?,
                ..disorder_shape(kw)?
            },
            listed: profile.map(|p| read_profile(&p)).transpose()?,
        },
        damping: Damping { coefficient: get(kw, "damping")?, law: damping_law(kw)?, drag: get(kw, "drag")? },
        drive: drive(kw)?,
        ..ChainSpec::default()
    })
}

/// `gchain.scatter`: a scattering sweep of the keywords, in memory.
#[pyfunction]
fn scatter(py: Python<'_>, kw: &Bound<'_, PyDict>) -> PyResult<NativeTable> {
    let integration = Integration {
        method: method(kw)?,
        precision: precision(kw)?,
        dt: get(kw, "dt")?,
        forces: forces(kw)?,
        ..Integration::default()
    };
    let sweep = Sweep {
        impurity_depth: get(kw, "impurity_depth")?,
        probe_distance: get(kw, "probe_distance")?,
        impulse: get(kw, "impulse")?,
        impurity_mass: get(kw, "impurity_mass")?,
        impurity_count: get(kw, "impurity_count")?,
        exponent: get(kw, "exponent")?,
        zip: get(kw, "zip")?,
        separation: choice(kw, "separation", &[("twin", Separation::Twin), ("raw", Separation::Raw)])?,
        grains: get(kw, "grains")?,
        t_end: get(kw, "t_end")?,
        noise: get(kw, "noise")?,
        integration,
        sample_dt: get(kw, "sample_dt")?,
        base: ChainSpec { kicks: kicks(kw)?, ..one_chain(kw)? },
    };
    let chosen = sweep
        .choose_backend(backend(kw)?, get::<Option<String>>(kw, "adapter")?.as_deref())
        .map_err(py_err)?;
    let stop = Arc::new(AtomicBool::new(false));
    let backend = chosen.backend;
    let flag = stop.clone();
    let table = interruptible(py, stop, move || sweep.run(&backend, Some(&flag)))?;
    Ok(NativeTable { table })
}

/// `gchain.locate`: the buried block of a measured record, as `gchain locate` finds it.
#[pyfunction]
fn locate<'py>(
    py: Python<'py>,
    t: Vec<f64>,
    v: Vec<f64>,
    kw: &Bound<'py, PyDict>,
) -> PyResult<Bound<'py, PyDict>> {
    let record = Record::new(t, v).map_err(py_err)?;
    let chain = ChainSpec {
        grains: get(kw, "grains")?,
        impulse: get(kw, "impulse")?,
        impulse_grain: get(kw, "impulse_grain")?,
        exponent: get(kw, "exponent")?,
        bottom: choice(kw, "bottom", &[("wall", Bottom::Wall), ("free", Bottom::Free)])?,
        impurities: gchain::model::Impurities::NONE,
        ..one_chain(kw)?
    };
    chain.validate().map_err(py_err)?;
    let probe: usize = get(kw, "probe")?;
    let count_range: (usize, usize) = get(kw, "count_range")?;
    let depth_range: Option<(usize, usize)> = get(kw, "depth_range")?;
    let search = Locate {
        depth_range: depth_range
            .unwrap_or_else(|| Locate::whole_depth_range(chain.grains, probe, count_range.1)),
        chain,
        probe,
        mass_range: get(kw, "mass_range")?,
        count_range,
        integration: Integration {
            method: method(kw)?,
            precision: precision(kw)?,
            dt: get(kw, "dt")?,
            forces: forces(kw)?,
            ..Integration::default()
        },
        coarse_step: get(kw, "coarse_step")?,
    };
    search.validate(&record).map_err(py_err)?;
    let adapter: Option<String> = get(kw, "adapter")?;
    let chosen = search.choose_backend(backend(kw)?, adapter.as_deref()).map_err(py_err)?;
    let stop = Arc::new(AtomicBool::new(false));
    let backend = chosen.backend;
    let flag = stop.clone();
    let found =
        interruptible(py, stop, || search.run(&record, &backend, &gchain::progress::Silent, Some(flag)))?;
    let d = PyDict::new(py);
    d.set_item("summary", serde_json::to_string(&found).expect("results serialise"))?;
    d.set_item("misfit_warning", found.misfit_warning())?;
    let c = &found.candidates;
    let candidates = PyDict::new(py);
    candidates.set_item("depth", array(py, c.iter().map(|x| x.depth as u64).collect()))?;
    candidates.set_item("count", array(py, c.iter().map(|x| x.count as u64).collect()))?;
    candidates.set_item("mass", array(py, c.iter().map(|x| x.mass).collect()))?;
    candidates.set_item("misfit", array(py, c.iter().map(|x| x.misfit).collect()))?;
    d.set_item("candidates", candidates)?;
    d.set_item("best_fit", array(py, found.best_fit.clone()))?;
    d.set_item("clean_fit", array(py, found.clean_fit.clone()))?;
    Ok(d)
}

/// A scatter.csv read back, for `gchain.fit(path)`.
#[pyfunction]
fn read_table(path: std::path::PathBuf) -> PyResult<NativeTable> {
    Ok(NativeTable { table: read_scatter(&path).map_err(py_err)? })
}

/// `gchain.info`: the adapters wgpu sees.
#[pyfunction]
fn info(py: Python<'_>) -> PyResult<String> {
    let adapters = py.detach(gchain::gpu::context::adapter_summaries);
    Ok(serde_json::to_string(&adapters).expect("adapters serialise"))
}

/// `gchain.bench`: throughput of each (backend, precision, method, chains, grains).
#[pyfunction(name = "bench")]
fn bench_rows(py: Python<'_>, kw: &Bound<'_, PyDict>) -> PyResult<String> {
    let grid = BenchGrid {
        backends: choices(kw, "backend", &[("cpu", BenchBackend::Cpu), ("gpu", BenchBackend::Gpu)])?,
        precisions: choices(kw, "precision", &PRECISIONS)?,
        // The fixed-step schemes, as `gchain bench --method` takes them.
        methods: choices(kw, "method", &[("verlet", Method::Verlet), ("rk4", Method::Rk4)])?,
        chains: get(kw, "chains")?,
        grains: get(kw, "grains")?,
        chain: if get::<bool>(kw, "general")? { BenchChain::General } else { BenchChain::Uniform },
        forces: Forces::Auto,
        budget: get(kw, "budget")?,
        grains_per_thread: vec![None],
        tuning: GpuTuning::default(),
        threads: rayon_threads(),
    };
    grid.validate().map_err(py_err)?;
    let stop = Arc::new(AtomicBool::new(false));
    let flag = stop.clone();
    let rows: Vec<BenchRow> = interruptible(py, stop, move || {
        let ctx = if grid.backends.contains(&BenchBackend::Gpu) {
            Some(gchain::gpu::GpuContext::open(gchain::gpu::AdapterChoice::Any, None)?)
        } else {
            None
        };
        let mut rows = Vec::new();
        grid.run(ctx.as_ref(), Some(&flag), |m| rows.push(m.row()))?;
        Ok(rows)
    })?;
    Ok(serde_json::to_string(&rows).expect("rows serialise"))
}

fn rayon_threads() -> usize {
    std::thread::available_parallelism().map(|n| n.get()).unwrap_or(1)
}

#[pymodule]
fn _gchain(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add("GpuError", m.py().get_type::<GpuError>())?;
    m.add_class::<NativeTable>()?;
    m.add_function(wrap_pyfunction!(run, m)?)?;
    m.add_function(wrap_pyfunction!(scatter, m)?)?;
    m.add_function(wrap_pyfunction!(read_table, m)?)?;
    m.add_function(wrap_pyfunction!(locate, m)?)?;
    m.add_function(wrap_pyfunction!(info, m)?)?;
    m.add_function(wrap_pyfunction!(bench_rows, m)?)?;
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    Ok(())
}
