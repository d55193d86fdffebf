"""Synthetic tensor fields and acquisitions for the tests, seeded, in float32 (what NIfTI files
store), so that arrays and files hold exactly the same numbers."""

from __future__ import annotations

import numpy as np

# A 90° turn about z with x mirrored (det < 0), voxels 2 × 2 × 2.5 mm, an offset: every entry
# exact in float32 (NIfTI's sform), so the files' affine is the array's.
AFFINE = np.array(
    [
        [0.0, -2.0, 0.0, 10.0],
        [-2.0, 0.0, 0.0, -4.0],
        [0.0, 0.0, 2.5, 3.0],
        [0.0, 0.0, 0.0, 1.0],
    ]
)


def random_rotations(rng: np.random.Generator, n: int) -> np.ndarray:
    """n random orthonormal 3×3 matrices (QR of Gaussian matrices)."""
    q, r = np.linalg.qr(rng.normal(size=(n, 3, 3)))
    return q * np.sign(np.diagonal(r, axis1=1, axis2=2))[:, None, :]


def eigen_field(shape=(6, 5, 4), seed: int = 3) -> tuple[np.ndarray, np.ndarray]:
    """evals (X, Y, Z, 3) and evecs (X, Y, Z, 3, 3), eigenvectors in columns, with one voxel
    of each hard kind in the plane z = 0: background, a negative eigenvalue, a NaN, an
    isotropic tensor."""
    rng = np.random.default_rng(seed)
    n = int(np.prod(shape))
    evecs = random_rotations(rng, n).reshape(*shape, 3, 3)
    l1 = rng.uniform(1.2e-3, 2.0e-3, shape)
    l2 = l1 * rng.uniform(0.15, 0.9, shape)
    l3 = l2 * rng.uniform(0.3, 1.0, shape)
    evals = np.stack([l1, l2, l3], axis=-1)
    # The hard voxels, in the plane z = 0 along x (then y).
    at = [(k % shape[0], k // shape[0] % shape[1], 0) for k in range(4)]
    evals[at[0]] = 0.0  # background
    evals[at[1]][2] = -2e-4  # negative: highlighted
    evals[at[2]][0] = np.nan  # not finite: skipped
    evals[at[3]] = 1.5e-3  # isotropic: a sphere
    return evals.astype(np.float32), evecs.astype(np.float32)


def tensor_of(evals: np.ndarray, evecs: np.ndarray) -> np.ndarray:
    """D = V diag(λ) Vᵀ per voxel, as a (3, 3) array per voxel (float64)."""
    lam = np.nan_to_num(evals.astype(np.float64))
    v = evecs.astype(np.float64)
    return np.einsum("...ij,...j,...kj->...ik", v, lam, v)


def fsl_components(d: np.ndarray) -> np.ndarray:
    """(X, Y, Z, 6) in FSL's order: xx, xy, xz, yy, yz, zz."""
    return np.stack(
        [d[..., 0, 0], d[..., 0, 1], d[..., 0, 2], d[..., 1, 1], d[..., 1, 2], d[..., 2, 2]],
        axis=-1,
    ).astype(np.float32)


def acquisition(seed: int = 11) -> tuple[np.ndarray, np.ndarray]:
    """bvals (N,) and bvecs (N, 3): two b = 0 volumes (NaN vectors, as small_64D's), 30
    directions at b = 1000 and 6 at b = 2000, unit vectors."""
    rng = np.random.default_rng(seed)
    g = rng.normal(size=(36, 3))
    g /= np.linalg.norm(g, axis=1, keepdims=True)
    bvecs = np.vstack([np.full((2, 3), np.nan), g])
    bvals = np.concatenate([[0.0, 5.0], np.full(30, 1000.0), np.full(6, 2000.0)])
    return bvals, bvecs


def dwi_of(bvals, bvecs, shape=(4, 3, 2), seed: int = 5, noise: float = 8.0) -> np.ndarray:
    """Noisy (Rician) signals of random tensors, float32 (X, Y, Z, N), with an all-zero voxel and
    a voxel holding a NaN."""
    rng = np.random.default_rng(seed)
    evals, evecs = eigen_field(shape, seed)
    evals = np.abs(np.nan_to_num(evals, nan=1e-3)) + 1e-4
    d = tensor_of(evals, evecs)
    g = np.nan_to_num(bvecs)
    b = np.where(bvals <= 50, 0.0, bvals)
    adc = np.einsum("ni,...ij,nj->...n", g, d, g)
    s = 400.0 * np.exp(-b * adc)
    s = np.hypot(s + rng.normal(0, noise, s.shape), rng.normal(0, noise, s.shape))
    s[0, 0, 0] = 0.0
    s[1, 0, 0, 7] = np.nan
    return s.astype(np.float32)
