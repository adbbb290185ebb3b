"""gchain from Python: ensembles of vertical granular chains, advanced on the GPU (wgpu)
or the CPU by the gchain library, handed back as numpy arrays.

Keywords are the command line's flags with underscores (``--impurity-depth`` is
``impurity_depth``), with the same defaults and the same checks. A list (or a numpy
array) for an axis means an ensemble: every combination of the listed values, as on the
command line; ``zip=[["impulse", "impurity_depth"]]`` makes axes vary together.

>>> import gchain
>>> r = gchain.run(impulse=[0.1, 1.0], grains=400, impurity_depth=200, probes=100, t_end=4)
>>> r.v.shape  # [chain][probe][sample]
(2, 1, 401)

Bad input raises ``ValueError`` with the command line's message (naming the parameter),
a GPU that cannot be used ``gchain.GpuError``, and Ctrl-C ``KeyboardInterrupt`` within a
fraction of a second. The GIL is released while chains integrate.
"""

from __future__ import annotations

import json
import os
import warnings
from dataclasses import dataclass, field
from typing import Any, Callable, Dict, Iterable, List, Optional, Sequence, Tuple, Union

import numpy as np
import numpy.typing as npt

from . import _gchain
from ._gchain import GpuError

__version__ = _gchain.__version__
__all__ = ["run", "scatter", "fit", "locate", "info", "bench", "Result", "Table", "Located", "GpuError", "__version__"]

Axis = Union[float, int, Sequence[float], npt.NDArray[Any]]


def _values(name: str, value: Axis) -> npt.NDArray[Any]:
    if isinstance(value, (str, bytes)) or value is None:
        raise ValueError(f"invalid {name}: {value!r}; give a number or a list of numbers")
    a = np.atleast_1d(np.asarray(value))
    if a.ndim != 1:
        raise ValueError(f"invalid {name}: give a number or a 1-d list of numbers, not shape {a.shape}")
    if a.size == 0:
        raise ValueError(f"invalid {name}: the list is empty; give at least one value")
    if not np.issubdtype(a.dtype, np.number) or np.issubdtype(a.dtype, np.bool_):
        raise ValueError(f"invalid {name}: {value!r} is not a list of numbers")
    return a


def _floats(name: str, value: Axis) -> List[float]:
    return [float(x) for x in _values(name, value)]


def _wholes(name: str, value: Axis) -> List[int]:
    out = []
    for x in _values(name, value):
        if not (np.isfinite(x) and float(x).is_integer() and x >= 0):
            raise ValueError(f"invalid {name}: {x} is not a whole number >= 0")
        out.append(int(x))
    return out


def _tuples(name: str, items: Iterable[Any], form: str, kinds: Sequence[type]) -> List[Tuple[Any, ...]]:
    """Each item of ``items`` as a tuple of ``kinds``; an item of another shape raises,
    naming the shape expected (``form``)."""
    out = []
    for item in items:
        try:
            if len(item) != len(kinds):
                raise ValueError
            out.append(tuple(kind(x) for kind, x in zip(kinds, item)))
        except (TypeError, ValueError):
            raise ValueError(f"invalid {name}: {item!r} is not {form}") from None
    return out


def _blocks(impurity_blocks: Iterable[Any]) -> List[Tuple[Any, ...]]:
    return _tuples("impurity_blocks", impurity_blocks, "(depth, count, mass)", (int, int, float))


def _names(name: str, value: Union[str, Iterable[str]]) -> List[str]:
    return [value] if isinstance(value, str) else [str(v) for v in value]


def _zip(zip: Optional[Sequence[Sequence[str]]]) -> List[List[str]]:
    return [] if zip is None else [[str(n) for n in group] for group in zip]


def _optional_float(name: str, value: Optional[float]) -> Optional[float]:
    return None if value is None else float(_floats(name, value)[0])


@dataclass
class Result:
    """The results of :func:`run`, for the chains of the ensemble in order.

    Attributes:
        t: sample times, shape (samples,).
        v: probe velocities, shape (chains, probes, samples); float32 for f32 runs. A
            chain that failed has NaN after its last sample (``samples`` says where).
        psi: probe displacements from equilibrium, laid out as ``v``.
        probes: the probe grain numbers (1 = top), the middle axis of ``v``.
        samples: samples recorded per chain.
        chains: each chain's parameters as arrays: chains.csv's paper columns, and the general
            axes taper, decoration, disorder, disorder_seed, precompression, damping, drag.
        energy: energy.csv's columns (``chain``, ``t``, ``energy``, ``dissipated``, ``work``).
        snapshots: snapshots.csv's columns (``chain``, ``t``, ``grain``, ``v``).
        verification: verify.csv's columns, for ``verify=K``.
        info: what run.json says (plan, chains, backend, statistics, version).
        notes: what the choice of backend means (why ``auto`` used the CPU, ...).
    """

    t: npt.NDArray[np.float64]
    v: npt.NDArray[np.floating[Any]]
    psi: npt.NDArray[np.floating[Any]]
    probes: npt.NDArray[np.uint64]
    samples: npt.NDArray[np.uint64]
    chains: Dict[str, Any]
    energy: Dict[str, npt.NDArray[Any]]
    snapshots: Dict[str, npt.NDArray[Any]]
    verification: Dict[str, npt.NDArray[Any]]
    info: Dict[str, Any]
    notes: List[str] = field(default_factory=list)

    @property
    def complete(self) -> bool:
        """Whether every chain ran to the end time."""
        return bool(self.info["complete"])

    @property
    def verified(self) -> bool:
        """Whether every verified chain passed (True when none was verified)."""
        return bool(np.all(self.verification["pass"]))

    def probes_long(self) -> Dict[str, npt.NDArray[Any]]:
        """probes.csv's columns (``chain``, ``grain``, ``t``, ``v``, ``psi``), long format."""
        chain: List[npt.NDArray[Any]] = []
        grain: List[npt.NDArray[Any]] = []
        t: List[npt.NDArray[Any]] = []
        v: List[npt.NDArray[Any]] = []
        psi: List[npt.NDArray[Any]] = []
        for c in range(self.v.shape[0]):
            n = int(self.samples[c])
            for p, g in enumerate(self.probes):
                chain.append(np.full(n, c))
                grain.append(np.full(n, g))
                t.append(self.t[:n])
                v.append(self.v[c, p, :n])
                psi.append(self.psi[c, p, :n])

        def cat(xs: List[npt.NDArray[Any]], dtype: Any) -> npt.NDArray[Any]:
            return np.concatenate(xs) if xs else np.empty(0, dtype)

        return {
            "chain": cat(chain, np.int64),
            "grain": cat(grain, np.uint64),
            "t": cat(t, np.float64),
            "v": cat(v, self.v.dtype),
            "psi": cat(psi, self.psi.dtype),
        }

    def to_pandas(self, table: str = "probes") -> Any:
        """One table as a pandas DataFrame: "probes" (long format, as probes.csv),
        "chains", "energy", "snapshots" or "verification". Needs pandas."""
        import pandas as pd

        tables: Dict[str, Callable[[], Dict[str, Any]]] = {
            "probes": self.probes_long,
            "chains": lambda: self.chains,
            "energy": lambda: self.energy,
            "snapshots": lambda: self.snapshots,
            "verification": lambda: self.verification,
        }
        if table not in tables:
            raise ValueError(f"invalid table: {table!r}; use one of {', '.join(tables)}")
        return pd.DataFrame(tables[table]())


class Table:
    """A table of named columns (scatter.csv's or fit.csv's): ``t["r22"]`` is a numpy
    array (NaN where a value was not measured), ``t.columns`` the names in file order."""

    def __init__(self, columns: Dict[str, Any], native: Optional[_gchain.NativeTable] = None) -> None:
        self._columns = columns
        self._native = native

    @property
    def columns(self) -> List[str]:
        return list(self._columns)

    def __getitem__(self, name: str) -> Any:
        if name not in self._columns:
            raise KeyError(f"{name!r}; the columns are {', '.join(self._columns)}")
        return self._columns[name]

    def __len__(self) -> int:
        first: Any = next(iter(self._columns.values()), [])
        return len(first)

    def __repr__(self) -> str:
        return f"<gchain.Table: {len(self)} rows, columns {', '.join(self._columns)}>"

    def series(
        self, point: int
    ) -> Tuple[npt.NDArray[np.float64], npt.NDArray[np.float64], Optional[npt.NDArray[np.float64]]]:
        """The probe series behind row ``point`` of a sweep: ``(t, v, v_twin)``, with
        ``v_twin`` None for the raw separation."""
        if self._native is None:
            raise ValueError("invalid point: this table holds no series")
        return self._native.series(point)

    def to_pandas(self) -> Any:
        """The table as a pandas DataFrame. Needs pandas."""
        import pandas as pd

        return pd.DataFrame(self._columns)


def run(
    grains: Axis = 1000,
    impulse: Axis = 0.1,
    impurity_depth: Axis = 500,
    impurity_count: Axis = 5,
    impurity_mass: Axis = 0.1,
    gravity: Axis = 1.0,
    eta: Axis = 5657.0,
    exponent: Axis = 1.5,
    *,
    grain_mass: float = 1.0,
    diameter: float = 100.0,
    impulse_grain: int = 1,
    bottom: str = "wall",
    kicks: Sequence[Tuple[int, float]] = (),
    impurity_blocks: Sequence[Tuple[int, int, float]] = (),
    taper: Axis = 0.0,
    decoration: Axis = 1.0,
    disorder: Axis = 0.0,
    disorder_of: str = "mass",
    disorder_law: str = "uniform",
    disorder_seed: Axis = 0,
    profile: Union[str, Sequence[str], None] = None,
    precompression: Axis = 0.0,
    damping: Axis = 0.0,
    damping_law: str = "hertz",
    drag: Axis = 0.0,
    drive: Optional[str] = None,
    zip: Optional[Sequence[Sequence[str]]] = None,
    method: str = "verlet",
    dt: float = 1e-3,
    rtol: float = 1e-10,
    atol: Optional[float] = None,
    t_end: float = 20.0,
    probes: Axis = 300,
    sample_dt: float = 0.01,
    energy_dt: Optional[float] = 0.1,
    snapshot_at: Optional[Axis] = None,
    precision: str = "f64",
    backend: str = "auto",
    adapter: Optional[str] = None,
    f32_fallback: bool = False,
    verify: int = 0,
    allow_unstable: bool = False,
    forces: str = "auto",
) -> Result:
    """Integrates one chain or an ensemble, as ``gchain run`` does.

    Chain axes (a number, or a list for an ensemble over every combination): ``grains``
    (N), ``impulse`` (v_i of the kicked grain), ``impurity_depth`` (centre grain of the
    impurity block), ``impurity_count`` (0 for none), ``impurity_mass``, ``gravity`` (0 for
    a horizontal chain), ``eta``, ``exponent`` (1.5 = Hertz). ``method`` is "verlet",
    "rk4" or "bs" (Bulirsch-Stoer, CPU only); ``backend`` "auto", "cpu" or "gpu" (any
    adapter, lavapipe included). ``probes`` are grain numbers, ``snapshot_at`` times of
    whole-chain velocity snapshots (default 5, 10, 15, 20 within ``t_end``);
    ``energy_dt=None`` records no energy series (``energy`` empty; damped chains then run
    without summing their dissipated work, on the CPU and the GPU alike, as
    ``--no-energy``). With ``verify=K``, K chains are re-run on the CPU reference and
    compared. ``forces`` is "small-strain" (the polynomial where |u/delta| <= 1/16),
    "exact", or "auto" (the default: whichever measured faster on such hardware, the same
    results to rounding).

    General chains (PHYSICS.md, "General chains"; as ``gchain run``'s flags): ``kicks``
    further initial velocities ``[(grain, v), ...]`` beside ``impulse``;
    ``impurity_blocks`` ``[(depth, count, mass), ...]`` beside the main block; the axes
    ``taper``, ``decoration``, ``disorder`` (with ``disorder_of`` "mass"|"radius",
    ``disorder_law`` "uniform"|"lognormal", ``disorder_seed``), ``precompression``,
    ``damping`` (``damping_law`` "hertz"|"linear") and ``drag``; ``profile`` CSV files
    ``grain,radius[,mass]``; ``drive`` as ``--drive``, e.g. "bottom:displacement:sine:1e-3:2".
    ``energy`` then has the columns ``dissipated`` and ``work``.
    """
    kw = {
        "grains": _wholes("grains", grains),
        "impulse": _floats("impulse", impulse),
        "impurity_depth": _wholes("impurity_depth", impurity_depth),
        "impurity_count": _wholes("impurity_count", impurity_count),
        "impurity_mass": _floats("impurity_mass", impurity_mass),
        "gravity": _floats("gravity", gravity),
        "eta": _floats("eta", eta),
        "exponent": _floats("exponent", exponent),
        "grain_mass": float(grain_mass),
        "diameter": float(diameter),
        "impulse_grain": _wholes("impulse_grain", impulse_grain)[0],
        "bottom": str(bottom),
        "kicks": _tuples("kicks", kicks, "(grain, velocity)", (int, float)),
        "impurity_blocks": _blocks(impurity_blocks),
        "taper": _floats("taper", taper),
        "decoration": _floats("decoration", decoration),
        "disorder": _floats("disorder", disorder),
        "disorder_of": str(disorder_of),
        "disorder_law": str(disorder_law),
        "disorder_seed": _wholes("disorder_seed", disorder_seed),
        "profile": [] if profile is None else [str(p) for p in ([profile] if isinstance(profile, (str, bytes)) or hasattr(profile, "__fspath__") else profile)],
        "precompression": _floats("precompression", precompression),
        "damping": _floats("damping", damping),
        "damping_law": str(damping_law),
        "drag": _floats("drag", drag),
        "drive": None if drive is None else str(drive),
        "zip": _zip(zip),
        "method": str(method),
        "dt": float(dt),
        "rtol": float(rtol),
        "atol": _optional_float("atol", atol),
        "t_end": float(t_end),
        "probes": _wholes("probes", probes),
        "sample_dt": float(sample_dt),
        "energy_dt": _optional_float("energy_dt", energy_dt),
        "snapshot_at": None if snapshot_at is None else [float(x) for x in np.atleast_1d(np.asarray(snapshot_at, float))],
        "precision": str(precision),
        "backend": str(backend),
        "adapter": adapter,
        "f32_fallback": bool(f32_fallback),
        "verify": _wholes("verify", verify)[0],
        "allow_unstable": bool(allow_unstable),
        "forces": str(forces),
    }
    d = _gchain.run(kw)
    d["info"] = json.loads(d["info"])
    return Result(**d)


def _one_chain(given: Dict[str, Any]) -> Dict[str, Any]:
    """The general-chain keywords of a sweep's or a search's chain (one value each), from
    the caller's arguments, as the native module takes them."""
    profile, drive = given["profile"], given["drive"]
    return {
        "taper": float(given["taper"]),
        "decoration": float(given["decoration"]),
        "disorder": float(given["disorder"]),
        "disorder_of": str(given["disorder_of"]),
        "disorder_law": str(given["disorder_law"]),
        "disorder_seed": _wholes("disorder_seed", given["disorder_seed"])[0],
        "profile": None if profile is None else os.fspath(profile),
        "precompression": float(given["precompression"]),
        "damping": float(given["damping"]),
        "damping_law": str(given["damping_law"]),
        "drag": float(given["drag"]),
        "drive": None if drive is None else str(drive),
    }


def scatter(
    impurity_depth: Axis = range(300, 1101, 100),
    probe_distance: Axis = 200,
    impulse: Axis = 1.0,
    impurity_mass: Axis = 0.1,
    impurity_count: Axis = 5,
    exponent: Axis = 1.5,
    *,
    zip: Optional[Sequence[Sequence[str]]] = None,
    separation: str = "twin",
    grains: Optional[int] = None,
    t_end: Optional[float] = None,
    noise: float = 0.05,
    sample_dt: float = 0.005,
    method: str = "verlet",
    dt: float = 1e-3,
    precision: str = "f64",
    backend: str = "auto",
    adapter: Optional[str] = None,
    gravity: float = 1.0,
    eta: float = 5657.0,
    grain_mass: float = 1.0,
    kicks: Sequence[Tuple[int, float]] = (),
    impurity_blocks: Sequence[Tuple[int, int, float]] = (),
    taper: float = 0.0,
    decoration: float = 1.0,
    disorder: float = 0.0,
    disorder_of: str = "mass",
    disorder_law: str = "uniform",
    disorder_seed: int = 0,
    profile: Union[str, "os.PathLike[str]", None] = None,
    precompression: float = 0.0,
    damping: float = 0.0,
    damping_law: str = "hertz",
    drag: float = 0.0,
    drive: Optional[str] = None,
    forces: str = "auto",
) -> Table:
    """A scattering sweep, as ``gchain scatter`` runs it, in memory: one row per point
    with scatter.csv's columns (``d_imp``, ``d``, ``v_i``, ..., ``r11``, ``r22``, ``r21``,
    ``flags``). The probe sits at grain ``d_imp - d``; ``separation`` is "twin" (an
    impurity-free twin beside each chain) or "raw" (the paper's windows). ``grains`` and
    ``t_end`` default to what the physics needs for each point.

    The chain beyond the swept axes takes one value of each of :func:`run`'s chain and
    general-chain keywords (``gravity``, ``eta``, ``grain_mass``, ``impurity_blocks``,
    ``taper``, ..., ``drive``), as ``gchain scatter``'s flags do; the impurity-free twin
    keeps all of it but the impurity blocks. ``kicks`` are further initial velocities
    ``[(grain, v), ...]`` beside the swept ``impulse`` of grain 1, as a sweep file's
    ``[general] kick`` (``gchain scatter`` takes them from the file, not as ``--kick``).
    A horizontal chain (``gravity=0``) needs a ``precompression``. ``forces`` is as in
    :func:`run`.
    """
    kw = {
        "impurity_depth": _wholes("impurity_depth", list(impurity_depth) if isinstance(impurity_depth, range) else impurity_depth),
        "probe_distance": _wholes("probe_distance", probe_distance),
        "impulse": _floats("impulse", impulse),
        "impurity_mass": _floats("impurity_mass", impurity_mass),
        "impurity_count": _wholes("impurity_count", impurity_count),
        "exponent": _floats("exponent", exponent),
        "zip": _zip(zip),
        "separation": str(separation),
        "grains": None if grains is None else _wholes("grains", grains)[0],
        "t_end": _optional_float("t_end", t_end),
        "noise": float(noise),
        "sample_dt": float(sample_dt),
        "method": str(method),
        "dt": float(dt),
        "precision": str(precision),
        "backend": str(backend),
        "adapter": adapter,
        "gravity": float(gravity),
        "eta": float(eta),
        "grain_mass": float(grain_mass),
        "impurity_blocks": _blocks(impurity_blocks),
        "kicks": _tuples("kicks", kicks, "(grain, velocity)", (int, float)),
        "forces": str(forces),
        **_one_chain(locals()),
    }
    native = _gchain.scatter(kw)
    return Table(native.columns(), native)


def fit(table: Union[Table, str, "os.PathLike[str]"], min_depth: int = 0) -> Table:
    """The power-law fits ratio ~ d_imp^-beta of every (d, v_i, m_imp, n_imp, exponent,
    method) group of a sweep, as ``gchain fit`` makes them (fit.csv's columns): of a
    :class:`Table` from :func:`scatter`, or of a scatter.csv file."""
    if isinstance(table, Table):
        if table._native is None:
            raise ValueError("invalid table: fit takes a table from gchain.scatter or a scatter.csv path")
        native = table._native
    else:
        native = _gchain.read_table(os.fspath(table))
    return Table(native.fit(_wholes("min_depth", min_depth)[0]))


@dataclass
class Located:
    """What :func:`locate` found (the fields of ``gchain locate``'s locate.json).

    Attributes:
        detected: whether the best candidate beats the impurity-free column by more than
            the detection threshold in chi2.
        depth, count, mass: the best candidate (reported even when not detected).
        depth_interval, mass_interval: 95% profile-likelihood intervals.
        misfit, misfit_clean: chi2 per sample of the best candidate and the clean column.
        delta_chi2: their difference in chi2, with the best fit's noise level.
        noise, noise_fit: the noise (rms) from the record's quiet part, and of the best
            fit's residual.
        candidates: every candidate tried (``depth``, ``count``, ``mass``, ``misfit``).
        best_fit, clean_fit: the probe velocity of the best candidate and the clean
            column at the record's times.
    """

    detected: bool
    depth: int
    count: int
    mass: float
    depth_interval: List[int]
    mass_interval: List[float]
    misfit: float
    misfit_clean: float
    delta_chi2: float
    noise: float
    noise_fit: float
    quiet_until: float
    samples: int
    candidates: Dict[str, npt.NDArray[Any]]
    best_fit: npt.NDArray[np.float64]
    clean_fit: npt.NDArray[np.float64]


def locate(
    t: Axis,
    v: Axis,
    probe: int,
    *,
    grains: int = 1000,
    impulse: float = 0.1,
    impulse_grain: int = 1,
    gravity: float = 1.0,
    eta: float = 5657.0,
    exponent: float = 1.5,
    grain_mass: float = 1.0,
    bottom: str = "wall",
    impurity_count: int = 5,
    count_range: Optional[Sequence[int]] = None,
    depth_range: Optional[Sequence[int]] = None,
    mass_range: Sequence[float] = (0.01, 10.0),
    coarse_step: int = 0,
    method: str = "verlet",
    dt: float = 1e-3,
    precision: str = "f64",
    backend: str = "auto",
    adapter: Optional[str] = None,
    taper: float = 0.0,
    decoration: float = 1.0,
    disorder: float = 0.0,
    disorder_of: str = "mass",
    disorder_law: str = "uniform",
    disorder_seed: int = 0,
    profile: Union[str, "os.PathLike[str]", None] = None,
    precompression: float = 0.0,
    damping: float = 0.0,
    damping_law: str = "hertz",
    drag: float = 0.0,
    drive: Optional[str] = None,
    forces: str = "auto",
) -> Located:
    """Finds the impurity block buried in a known column from the velocity ``v`` of grain
    ``probe`` at times ``t`` (uniform from 0, the kick), as ``gchain locate`` does: its
    depth, mass and size (``count_range=(a, b)`` searches it) with 95% intervals, or
    that there is none. ``depth_range`` defaults to every depth below the probe.

    The known column takes one value of each of :func:`run`'s general-chain keywords
    (``taper``, ..., ``drive``) but kicks and further blocks, as ``gchain locate``'s flags
    do. A horizontal column (``gravity=0``) needs a ``precompression``. ``forces`` is as
    in :func:`run`."""
    kw = {
        "probe": _wholes("probe", probe)[0],
        "grains": _wholes("grains", grains)[0],
        "impulse": float(impulse),
        "impulse_grain": _wholes("impulse_grain", impulse_grain)[0],
        "gravity": float(gravity),
        "eta": float(eta),
        "exponent": float(exponent),
        "grain_mass": float(grain_mass),
        "bottom": str(bottom),
        "count_range": tuple(_wholes("count_range", count_range if count_range is not None else [impurity_count] * 2)),
        "depth_range": None if depth_range is None else tuple(_wholes("depth_range", depth_range)),
        "mass_range": tuple(_floats("mass_range", mass_range)),
        "coarse_step": _wholes("coarse_step", coarse_step)[0],
        "method": str(method),
        "dt": float(dt),
        "precision": str(precision),
        "backend": str(backend),
        "adapter": adapter,
        "impurity_blocks": [],
        "forces": str(forces),
        **_one_chain(locals()),
    }
    for name, pair in (("count_range", kw["count_range"]), ("depth_range", kw["depth_range"]), ("mass_range", kw["mass_range"])):
        if pair is not None and len(pair) != 2:
            raise ValueError(f"invalid {name}: give two values (lo, hi)")
    d = _gchain.locate(_floats("t", t), _floats("v", v), kw)
    summary = json.loads(d.pop("summary"))
    misfit_warning = d.pop("misfit_warning")
    if misfit_warning is not None:
        # What the command line logs; here a warning, since a log line would not reach Python.
        warnings.warn(misfit_warning, stacklevel=2)
    return Located(**summary, **d)


def info() -> List[Dict[str, Any]]:
    """The adapters wgpu sees, as ``gchain info`` lists them: name, description,
    hardware (used by ``backend="auto"``), small_strain_kernels (whether
    ``forces="auto"`` takes them there), shader_f64, subgroup sizes and limits."""
    adapters: List[Dict[str, Any]] = json.loads(_gchain.info())
    return adapters


def bench(
    backend: Union[str, Iterable[str]] = "cpu",
    precision: Union[str, Iterable[str]] = ("f32", "f64"),
    method: Union[str, Iterable[str]] = ("verlet", "rk4"),
    chains: Axis = (1, 16, 256),
    grains: Axis = 1000,
    budget: float = 2e8,
    general: bool = False,
) -> Table:
    """Throughput in grain-steps per second, as ``gchain bench`` measures it, for every
    combination of the lists; each measurement integrates about ``budget`` grain-steps.
    ``general=True`` measures the general chain (hertz damping, drag, a taper and a
    precompression), as ``gchain bench --general``; its backend column reads
    ``cpu-general`` or ``gpu-general``."""
    kw = {
        "backend": _names("backend", backend),
        "precision": _names("precision", precision),
        "method": _names("method", method),
        "chains": _wholes("chains", chains),
        "grains": _wholes("grains", grains),
        "budget": float(budget),
        "general": bool(general),
    }
    rows = json.loads(_gchain.bench(kw))
    names = list(rows[0]) if rows else []
    columns: Dict[str, Any] = {}
    for name in names:
        values = [r[name] for r in rows]
        if all(isinstance(x, str) for x in values):
            columns[name] = values
        else:
            columns[name] = np.array([np.nan if x is None else x for x in values])
    return Table(columns)
