"""Type stubs of the extension module (src/lib.rs); the public interface is glyphmarch/__init__.py."""

from typing import Any, Dict, List, Optional, Sequence, Tuple

import numpy as np

__version__: str
DEFAULT_SIZE: Tuple[int, int]
BENCH_METHODS: str
BENCH_COUNTS: List[int]
BENCH_SECONDS: float
BENCH_WARMUP_FRAMES: int
BENCH_SIZE: Tuple[int, int]
BENCH_SEED: int
BENCH_ROUNDS: int
DEFAULT_BACKGROUND_FLOOR: float
DEFAULT_ISOTROPIC_FA: float
VIEW_FOV_DEG: float

def render(
    field: Dict[str, Any],
    method: str,
    size: Optional[Tuple[int, int]],
    view: Optional[str],
    radiological: bool,
    camera: Optional[Tuple[Sequence[float], Sequence[float], Sequence[float], float]],
    projection: Optional[str],
    background: Optional[Tuple[float, float, float]],
    cull: str,
    labels: bool,
    encoding: str,
    device: Optional[str],
    effects: Optional[str] = ...,
    light: Optional[Tuple[float, float, float]] = ...,
) -> Tuple[np.ndarray, List[str]]: ...
def info(field: Dict[str, Any]) -> Tuple[str, List[str]]: ...
def fit(
    dwi: np.ndarray,
    bvals: np.ndarray,
    bvecs: np.ndarray,
    mask: Optional[np.ndarray],
    sigma: Optional[float],
    sigma_from_b0: bool,
    confidence: float,
) -> Tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, str]: ...
def bench(
    methods: str,
    counts: List[int],
    seconds: float,
    frames: Optional[int],
    warmup_frames: int,
    size: Tuple[int, int],
    seed: int,
    rounds: int,
    cull: str,
    projection: Optional[str],
    scene: Optional[str],
    field: Optional[Dict[str, Any]],
    out: Optional[str],
    progress: bool,
    device: Optional[str],
) -> str: ...
def device_info(device: Optional[str]) -> str: ...
def devices() -> str: ...
