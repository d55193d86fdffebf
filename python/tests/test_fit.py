"""glyphmarch.fit from numpy arrays against `glyphmarch fit` on the same data in files: the
same float32 images, bit for bit, and the same summary (but for the sources' names and the
output paths). A synthetic acquisition runs without data; DIPY's small_64D needs
../shared/data."""

from __future__ import annotations

import numpy as np
import pytest

import glyphmarch
from conftest import load_nifti, read_png, save_nifti
from fields import acquisition, dwi_of

NAMES = ("evals", "evecs", "fa", "cone_deg")


def cli_fit(cli, tmp, dwi, bval, bvec, *extra):
    """`glyphmarch fit` on files: its summary and its four images."""
    prefix = tmp / "fit"
    summary = cli.json("fit", "--dwi", dwi, "--bval", bval, "--bvec", bvec, *extra,
                       "--out-prefix", prefix)
    images = {n: load_nifti(f"{prefix}_{n}.nii.gz")[0] for n in NAMES}
    return summary, images


def assert_same_fit(mine, summary, images, layout="three_rows"):
    """The same images bit for bit, the same summary but for the sources' names, the output
    paths (none for arrays) and the b-vectors' layout (`layout` for the arrays: the files
    are written in FSL's)."""
    for n in NAMES:
        a, b = mine[n], images[n]
        assert a.dtype == np.float32 and a.shape == b.shape, (n, a.shape, b.shape)
        np.testing.assert_array_equal(a, b, err_msg=n)
    theirs = dict(summary)
    for key in ("dwi", "bval", "bvec", "outputs", "bvec_layout"):
        theirs.pop(key)
    ours = dict(mine["summary"])
    assert (ours.pop("dwi"), ours.pop("bval"), ours.pop("bvec")) == ("dwi", "bvals", "bvecs")
    assert ours.pop("bvec_layout") == layout
    assert "outputs" not in ours
    assert ours == theirs


@pytest.fixture(scope="module")
def synthetic(tmp_path_factory):
    d = tmp_path_factory.mktemp("fit")
    bvals, bvecs = acquisition()
    dwi = dwi_of(bvals, bvecs)
    mask = np.ones(dwi.shape[:3], dtype=np.float32)
    mask[3, 2, 1] = 0.0
    files = {
        "dwi": save_nifti(d / "dwi.nii.gz", dwi, np.diag([2.0, 2.0, 2.0, 1.0])),
        "mask": save_nifti(d / "mask.nii.gz", mask, np.diag([2.0, 2.0, 2.0, 1.0])),
        "bval": d / "dwi.bval",
        "bvec": d / "dwi.bvec",
    }
    # FSL's layout on disk (3 rows of N), every digit of the float64 values kept.
    np.savetxt(files["bval"], bvals[None, :], fmt="%.17g")
    np.savetxt(files["bvec"], bvecs.T, fmt="%.17g")
    return d, (dwi, bvals, bvecs, mask), files


def test_synthetic_fit_matches_the_cli(synthetic, cli, tmp_path):
    _, (dwi, bvals, bvecs, mask), f = synthetic
    summary, images = cli_fit(cli, tmp_path, f["dwi"], f["bval"], f["bvec"], "--mask", f["mask"])
    for given, layout in ((bvecs, "row_per_volume"), (bvecs.T, "three_rows")):
        mine = glyphmarch.fit(dwi, bvals, given, mask)
        assert_same_fit(mine, summary, images, layout)
    assert summary["bvec_layout"] == "three_rows"
    # The synthetic volume's hard voxels: masked, all zero, a NaN signal.
    s = mine["summary"]["skipped"]
    assert (s["masked"], s["all_zero"], s["non_finite"]) == (1, 1, 1)


@pytest.mark.parametrize("sigma", [{"sigma_from_b0": True}, {"sigma": 12.5}])
def test_sigma_options_match_the_cli(synthetic, cli, tmp_path, sigma):
    _, (dwi, bvals, bvecs, _), f = synthetic
    extra = ["--sigma-from-b0"] if "sigma_from_b0" in sigma else ["--sigma", "12.5"]
    summary, images = cli_fit(cli, tmp_path, f["dwi"], f["bval"], f["bvec"], *extra,
                              "--confidence", "0.68")
    mine = glyphmarch.fit(dwi, bvals, bvecs.T, confidence=0.68, **sigma)
    assert_same_fit(mine, summary, images)


@pytest.fixture(scope="module")
def small_64d(data_dir):
    d = data_dir / "dipy"
    dwi, affine = load_nifti(d / "small_64D.nii")
    return d, dwi, affine, np.loadtxt(d / "small_64D.bval"), np.loadtxt(d / "small_64D.bvec")


def test_small_64d_matches_the_cli(small_64d, cli, tmp_path):
    d, dwi, _, bvals, bvecs = small_64d
    summary, images = cli_fit(cli, tmp_path, d / "small_64D.nii", d / "small_64D.bval",
                              d / "small_64D.bvec")
    mine = glyphmarch.fit(dwi, bvals, bvecs)
    assert_same_fit(mine, summary, images, "row_per_volume")  # small_64D.bvec's own layout
    # The README's numbers ("Tensor fitting"): 1000 fitted, 2 undefined directions.
    assert (mine["summary"]["voxels_fitted"], mine["summary"]["direction_undefined"]) == (1000, 2)


def test_fit_then_render_with_cones_matches_the_cli(small_64d, cli, tmp_path):
    """The arrays fit returns render as the command line renders the files fit writes (with
    the DWI's affine, which fit copies into them)."""
    d, dwi, affine, bvals, bvecs = small_64d
    cli_fit(cli, tmp_path, d / "small_64D.nii", d / "small_64D.bval", d / "small_64D.bvec")
    fitted = glyphmarch.fit(dwi, bvals, bvecs)
    image = glyphmarch.render(fitted["evals"], fitted["evecs"], affine,
                              cones=fitted["cone_deg"], slice="z:5", size=(120, 120))
    png = tmp_path / "cones.png"
    prefix = tmp_path / "fit"
    cli("render", "--evals", f"{prefix}_evals.nii.gz", "--evecs", f"{prefix}_evecs.nii.gz",
        "--cones", f"{prefix}_cone_deg.nii.gz", "--slice", "z:5", "--size", "120x120",
        "--out", png)
    np.testing.assert_array_equal(image, read_png(png)[..., :3])
