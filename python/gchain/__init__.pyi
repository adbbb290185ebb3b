# Type stubs of the gchain Python package (see __init__.py for the documentation).
import os
from typing import Any, Dict, Iterable, List, Optional, Sequence, Tuple, Union

import numpy as np
import numpy.typing as npt

Axis = Union[float, int, Sequence[float], npt.NDArray[Any]]

__version__: str

class GpuError(RuntimeError): ...

class Result:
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
    notes: List[str]
    @property
    def complete(self) -> bool: ...
    @property
    def verified(self) -> bool: ...
    def probes_long(self) -> Dict[str, npt.NDArray[Any]]: ...
    def to_pandas(self, table: str = "probes") -> Any: ...

class Table:
    def __init__(self, columns: Dict[str, Any], native: Any = None) -> None: ...
    @property
    def columns(self) -> List[str]: ...
    def __getitem__(self, name: str) -> Any: ...
    def __len__(self) -> int: ...
    def series(
        self, point: int
    ) -> Tuple[npt.NDArray[np.float64], npt.NDArray[np.float64], Optional[npt.NDArray[np.float64]]]: ...
    def to_pandas(self) -> Any: ...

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
    energy_dt: float = 0.1,
    snapshot_at: Optional[Axis] = None,
    precision: str = "f64",
    backend: str = "auto",
    adapter: Optional[str] = None,
    f32_fallback: bool = False,
    verify: int = 0,
    allow_unstable: bool = False,
    forces: str = "auto",
) -> Result: ...
def scatter(
    impurity_depth: Union[Axis, range] = ...,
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
    profile: Union[str, os.PathLike[str], None] = None,
    precompression: float = 0.0,
    damping: float = 0.0,
    damping_law: str = "hertz",
    drag: float = 0.0,
    drive: Optional[str] = None,
    forces: str = "auto",
) -> Table: ...
def fit(table: Union[Table, str, os.PathLike[str]], min_depth: int = 0) -> Table: ...
class Located:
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
) -> Located: ...
def info() -> List[Dict[str, Any]]: ...
def bench(
    backend: Union[str, Iterable[str]] = "cpu",
    precision: Union[str, Iterable[str]] = ("f32", "f64"),
    method: Union[str, Iterable[str]] = ("verlet", "rk4"),
    chains: Axis = (1, 16, 256),
    grains: Axis = 1000,
    budget: float = 2e8,
    general: bool = False,
) -> Table: ...
