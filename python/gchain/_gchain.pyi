# Type stubs of the native module under the gchain package (its API is gchain's);
# `python -m mypy.stubtest gchain._gchain` checks them against the built module.
from typing import Any, Dict, List, Optional, Tuple, final

import numpy as np
import numpy.typing as npt

__all__ = [
    "GpuError",
    "NativeTable",
    "run",
    "scatter",
    "read_table",
    "locate",
    "info",
    "bench",
    "__version__",
]

__version__: str

class GpuError(RuntimeError): ...

@final
class NativeTable:
    def columns(self) -> Dict[str, Any]: ...
    def fit(self, min_depth: int) -> Dict[str, Any]: ...
    def series(
        self, point: int
    ) -> Tuple[npt.NDArray[np.float64], npt.NDArray[np.float64], Optional[npt.NDArray[np.float64]]]: ...
    def __len__(self) -> int: ...

def run(kw: Dict[str, Any]) -> Dict[str, Any]: ...
def scatter(kw: Dict[str, Any]) -> NativeTable: ...
def read_table(path: str) -> NativeTable: ...
def locate(t: List[float], v: List[float], kw: Dict[str, Any]) -> Dict[str, Any]: ...
def info() -> str: ...
def bench(kw: Dict[str, Any]) -> str: ...
