"""Bad input raises glyphmarch.InputError, a ValueError, whose message (the engine's) names the
problem — never a panic (pyo3's PanicException) and never a crash."""

from __future__ import annotations

import numpy as np
import pytest

import glyphmarch
from fields import acquisition, dwi_of, eigen_field

EVALS, EVECS = eigen_field((3, 2, 2))


def raises(needle: str, call, *args, **kwargs) -> str:
    """Asserts `call` raises an InputError (a ValueError) whose message contains `needle`."""
    with pytest.raises(ValueError) as info:
        call(*args, **kwargs)
    e = info.value
    assert isinstance(e, glyphmarch.InputError) and isinstance(e, glyphmarch.Error), type(e)
    assert needle in str(e), str(e)
    assert "panicked" not in str(e)
    return str(e)


@pytest.mark.parametrize(
    "kwargs, needle",
    [
        ({"evals": EVALS[..., 0]}, "evals must be 4-D (X, Y, Z, 3); this image is (3, 2, 2)"),
        ({"evals": EVALS[:, :, 0, :]}, "evals must be 4-D"),
        ({"evecs": EVECS[..., 0]}, "evecs must be 5-D (X, Y, Z, 3, 3)"),
        ({"evecs": EVECS[:2]}, "evecs grid (2, 2, 2) does not match evals (3, 2, 2)"),
        ({"evals": np.zeros((0, 2, 2, 3))}, "holds no voxels"),
        ({"mask": np.ones((3, 2))}, "mask must be 3-D (3, 2, 2)"),
        ({"cones": np.ones((3, 2, 3))}, "cone angles must be 3-D (3, 2, 2)"),
        ({"affine": np.full((4, 4), np.nan)}, "affine: entry [0, 0] is NaN; every entry must be finite"),
        ({"affine": np.diag([1.0, 0.0, 1.0, 1.0])}, "is singular (the determinant of its 3×3 part is 0)"),
        ({"affine": np.eye(3)}, "must be a 4×4 voxel-to-world matrix"),
        ({"affine": np.diag([1.0, 1.0, 1.0, 2.0])}, "affine: the last row is [0.0, 0.0, 0.0, 2.0]"),
        ({"underlay": np.ones((3, 2, 2)), "slice": "z:0", "underlay_affine": np.eye(2)}, "underlay_affine must be a 4×4"),
        ({"evals": [["a"]]}, "evals: not an array of numbers"),
        ({"method": "sdf2"}, "unknown method \"sdf2\" (known: sdf, analytic"),
        ({"method": "sdf:steps=0"}, "steps"),
        ({"view": "transverse"}, "view \"transverse\": axial, coronal or sagittal"),
        ({"radiological": True}, "radiological needs a view"),
        ({"projection": "fisheye"}, "unknown projection \"fisheye\" (perspective or orthographic)"),
        ({"view": "axial", "camera": {"eye": (0, 0, 5), "target": (0, 0, 0)}}, "not both"),
        ({"camera": {"eye": (0, 0, 0), "target": (0, 0, 0)}}, "eye"),
        ({"slice": "q:1"}, "slice axis \"q\": expected one of x, y, z (or i, j, k)"),
        ({"slice": "z"}, "slice \"z\": expected AXIS:INDEX, e.g. z:15"),
        ({"slice": ("z", 1, 2)}, "slice ('z', 1, 2): expected"),
        ({"slice": "z:9"}, "slice index 9 is outside axis z (0..=1)"),
        ({"slice": "z:1", "extent": "0:1,0:1,0:1"}, "not both"),
        ({"extent": ((0, 5), (0, 1), (0, 1))}, "extent"),
        ({"scale": "absolute"}, "needs a factor"),
        ({"scale": -1.0}, "scale factor -1 must be finite and > 0"),
        ({"negative": "drop"}, "negative \"drop\": expected one of skip, clamp, abs, highlight"),
        ({"negative_color": (2, 0, 0)}, "negative_color"),
        ({"isotropic_fa": 1.5}, "isotropic_fa 1.5 must be in [0, 1]"),
        ({"order": "fsl"}, "order applies to tensor"),
        ({"size": (0, 10)}, "size (0, 10)"),
        ({"size": (10, -3)}, "size (10, -3)"),
        ({"background": (0.0, 0.0, 4.0)}, "background"),
        ({"cull": "some"}, "cull \"some\""),
        ({"encoding": "gamma"}, "encoding \"gamma\""),
        ({"underlay": np.ones((3, 2, 2))}, "give slice too"),
        ({"underlay_window": (0.0, 1.0)}, "underlay_window without an underlay"),
    ],
)
def test_render_errors(kwargs, needle):
    args = {"evals": EVALS, "evecs": EVECS, **kwargs}
    raises(needle, glyphmarch.render, **args)


def test_tensor_errors():
    t = np.zeros((3, 2, 2, 6))
    raises("a 4-D tensor image needs \"order\"", glyphmarch.render, tensor=t)
    raises("5 components per voxel", glyphmarch.render, tensor=t[..., :5], order="dipy")
    raises("order \"xyz\"", glyphmarch.render, tensor=t, order="xyz")
    raises("give evals and evecs, or tensor", glyphmarch.render, EVALS)
    raises("give evals and evecs, or tensor", glyphmarch.render, EVALS, EVECS, tensor=t)


def test_nan_voxels_are_counted_not_errors():
    """Non-finite voxels are data (skipped and counted), a non-finite affine is an error."""
    evals = EVALS.copy()
    evals[0, 0, 0, 1] = np.nan
    report = glyphmarch.info(evals, EVECS)
    assert report["skipped"]["nonfinite"] == 2  # and eigen_field's own NaN voxel


@pytest.fixture(scope="module")
def acq():
    bvals, bvecs = acquisition()
    return dwi_of(bvals, bvecs), bvals, bvecs


@pytest.mark.parametrize(
    "change, needle",
    [
        (lambda d, b, g: (d[..., :-1], b, g), "37 volume(s) in the image but 38 b-value(s) in bvals"),
        (lambda d, b, g: (d[..., 0], b, g), "expected a 4-D image (x, y, z, volume)"),
        (lambda d, b, g: (d, b, g[:, :2]), "expected 3 rows of 38 values (FSL) or 38 rows of 3"),
        (lambda d, b, g: (d, b, g.reshape(-1)), "bvecs must be 2-D"),
        (lambda d, b, g: (d, b, np.where(np.arange(38)[:, None] == 5, np.nan, g)), "volume 5 (b = 1000): b-vector (NaN, NaN, NaN) is not finite"),
        (lambda d, b, g: (d, b, g * 2.0), "has length 2.0000"),
        (lambda d, b, g: (d, np.where(np.arange(38) == 3, -1.0, b), g), "volume 3: b-value -1 is not a finite number ≥ 0"),
        (lambda d, b, g: (d, b[:7], g[:7]), "cannot determine a tensor"),
    ],
)
def test_fit_errors(acq, change, needle):
    dwi, bvals, bvecs = change(*acq)
    raises(needle, glyphmarch.fit, dwi, bvals, bvecs)


def test_fit_option_errors(acq):
    dwi, bvals, bvecs = acq
    raises("mask shape [4, 3] does not match the image's spatial shape [4, 3, 2]",
           glyphmarch.fit, dwi, bvals, bvecs, np.ones((4, 3)))
    raises("--confidence must lie strictly between 0 and 1, got 1.5",
           glyphmarch.fit, dwi, bvals, bvecs, confidence=1.5)
    raises("--sigma must be a finite number > 0, got -1", glyphmarch.fit, dwi, bvals, bvecs,
           sigma=-1.0)
    raises("not both", glyphmarch.fit, dwi, bvals, bvecs, sigma=1.0, sigma_from_b0=True)
    one_b0 = np.where(np.arange(38) == 1, 1000.0, bvals)
    raises("--sigma-from-b0 needs at least 2 b = 0 volumes", glyphmarch.fit, dwi, one_b0,
           np.nan_to_num(bvecs, nan=1.0 / np.sqrt(3.0)), sigma_from_b0=True)


def test_bench_errors(tmp_path):
    raises("unknown method", glyphmarch.bench, methods="sdf,nope", counts=[10], seconds=0.1)
    raises("--seconds must be in", glyphmarch.bench, methods="sdf", counts=[10], seconds=0.0)
    raises("--counts 0", glyphmarch.bench, methods="sdf", counts=[0], seconds=0.1)
    raises("--rounds must be in", glyphmarch.bench, methods="sdf", counts=[10], seconds=0.1,
           rounds=0)
    with pytest.raises(glyphmarch.FileError):
        glyphmarch.bench(methods="sdf", seconds=0.1, scene=tmp_path / "missing.json")
