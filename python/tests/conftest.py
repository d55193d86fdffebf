"""Shared helpers of the Python package's tests: the command line to compare with, the real
data, NIfTI files written by nibabel (an independent writer), and a PNG reader.

The command line is ``$GLYPHMARCH_BIN`` (python/run-tests.sh builds it and sets it), else the
debug or release build under ``$CARGO_TARGET_DIR`` (default: the repository's target/). The
data is ``$GLYPHMARCH_DATA``, default ``../shared/data`` beside the repository, as for the Rust
tests. Either missing fails the tests that need it under ``CI=true`` and skips them elsewhere,
saying why.
"""

from __future__ import annotations

import json
import os
import struct
import subprocess
import zlib
from pathlib import Path

import numpy as np
import pytest

REPO = Path(__file__).resolve().parents[2]


def _missing(what: str) -> None:
    """Fails under CI (where everything must be there), skips elsewhere."""
    if os.environ.get("CI") == "true":
        pytest.fail(f"{what}; under CI it must exist")
    pytest.skip(f"SKIPPED: {what}; this test did not run")


def _binary() -> Path | None:
    given = os.environ.get("GLYPHMARCH_BIN")
    if given:
        return Path(given)
    target = Path(os.environ.get("CARGO_TARGET_DIR", REPO / "target"))
    for profile in ("debug", "release"):
        p = target / profile / "glyphmarch"
        if p.is_file():
            return p
    return None


@pytest.fixture(scope="session")
def glyphmarch_bin() -> Path:
    """The ``glyphmarch`` command line the images and fits are compared with."""
    p = _binary()
    if p is None or not p.is_file():
        _missing(
            f"the glyphmarch binary was not found ({p or 'no GLYPHMARCH_BIN, no build under target/'}"
            "; cargo build --bin glyphmarch, or set GLYPHMARCH_BIN)"
        )
    return p


@pytest.fixture(scope="session")
def data_dir() -> Path:
    """``$GLYPHMARCH_DATA`` or ``../shared/data`` beside the repository."""
    d = Path(os.environ.get("GLYPHMARCH_DATA", REPO.parent / "shared" / "data"))
    if not d.is_dir():
        _missing(f"test data not found at {d} (set GLYPHMARCH_DATA)")
    return d


class Cli:
    """Runs the command line and returns its stdout; a failure shows its stderr."""

    def __init__(self, binary: Path):
        self.binary = binary

    def __call__(self, *args: object) -> str:
        out = subprocess.run(
            [str(self.binary), *map(str, args)], capture_output=True, text=True
        )
        assert out.returncode == 0, f"glyphmarch {' '.join(map(str, args))}:\n{out.stderr}"
        return out.stdout

    def json(self, *args: object) -> dict:
        return json.loads(self(*args))


@pytest.fixture(scope="session")
def cli(glyphmarch_bin: Path) -> Cli:
    return Cli(glyphmarch_bin)


def save_nifti(path: Path, data: np.ndarray, affine: np.ndarray) -> Path:
    """Writes ``data`` with ``affine`` through nibabel, keeping its dtype."""
    import nibabel as nib

    nib.Nifti1Image(data, affine).to_filename(str(path))
    return path


def load_nifti(path: Path) -> tuple[np.ndarray, np.ndarray]:
    """The stored values (no scaling applied to float data; integers as stored) and affine."""
    import nibabel as nib

    img = nib.load(str(path))
    return np.asanyarray(img.dataobj), img.affine


def read_png(path: Path) -> np.ndarray:
    """An 8-bit RGB or RGBA PNG (what the engine writes: non-interlaced) as (H, W, C) uint8,
    decoded here with zlib so the comparison depends on no image library."""
    raw = Path(path).read_bytes()
    assert raw[:8] == b"\x89PNG\r\n\x1a\n", f"{path}: not a PNG"
    pos, idat, header = 8, b"", None
    while pos < len(raw):
        (length,) = struct.unpack(">I", raw[pos : pos + 4])
        kind = raw[pos + 4 : pos + 8]
        body = raw[pos + 8 : pos + 8 + length]
        pos += 12 + length
        if kind == b"IHDR":
            header = struct.unpack(">IIBBBBB", body)
        elif kind == b"IDAT":
            idat += body
        elif kind == b"IEND":
            break
    width, height, depth, color, _, _, interlace = header
    assert depth == 8 and color in (2, 6) and interlace == 0, header
    bpp = 4 if color == 6 else 3
    stride = width * bpp
    data = zlib.decompress(idat)
    out = np.zeros((height, stride), dtype=np.uint8)
    prev = np.zeros(stride, dtype=np.int32)
    for y in range(height):
        kind = data[y * (stride + 1)]
        line = np.frombuffer(data, np.uint8, stride, y * (stride + 1) + 1).astype(np.int32)
        if kind == 0:
            cur = line
        elif kind == 1:  # Sub: a running sum per channel.
            cur = np.cumsum(line.reshape(width, bpp), axis=0).reshape(-1) & 0xFF
        elif kind == 2:  # Up.
            cur = (line + prev) & 0xFF
        else:  # Average, Paeth: pixel by pixel.
            cur = np.zeros(stride, dtype=np.int32)
            for x in range(stride):
                a = int(cur[x - bpp]) if x >= bpp else 0
                b = int(prev[x])
                c = int(prev[x - bpp]) if x >= bpp else 0
                if kind == 3:
                    p = (a + b) // 2
                else:
                    pa, pb, pc = abs(b - c), abs(a - c), abs(a + b - 2 * c)
                    p = a if pa <= pb and pa <= pc else (b if pb <= pc else c)
                cur[x] = (int(line[x]) + p) & 0xFF
        out[y] = cur
        prev = cur
    return out.reshape(height, width, bpp)
