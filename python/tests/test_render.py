"""glyphmarch.render and glyphmarch.info from numpy arrays against the command line on the
same data written to NIfTI by nibabel: the images must be identical, pixel for pixel, and the
reports equal. A synthetic field runs without data; the FURY ROI needs ../shared/data."""

from __future__ import annotations

import threading

import numpy as np
import pytest

import glyphmarch
from conftest import load_nifti, read_png, save_nifti
from fields import AFFINE, eigen_field, fsl_components, tensor_of


@pytest.fixture(scope="module")
def synthetic(tmp_path_factory):
    """The synthetic field as arrays and as nibabel-written NIfTI files."""
    d = tmp_path_factory.mktemp("synthetic")
    evals, evecs = eigen_field()
    tensor = fsl_components(tensor_of(evals, evecs))
    cones = np.random.default_rng(1).uniform(-2.0, 40.0, evals.shape[:3]).astype(np.float32)
    mask = np.ones(evals.shape[:3], dtype=np.uint8)
    mask[5, 4, :] = 0
    files = {
        "evals": save_nifti(d / "evals.nii.gz", evals, AFFINE),
        "evecs": save_nifti(d / "evecs.nii.gz", evecs, AFFINE),
        "tensor": save_nifti(d / "tensor.nii.gz", tensor, AFFINE),
        "cones": save_nifti(d / "cones.nii.gz", cones, AFFINE),
        "mask": save_nifti(d / "mask.nii.gz", mask, AFFINE),
    }
    arrays = dict(evals=evals, evecs=evecs, tensor=tensor, cones=cones, mask=mask)
    return d, arrays, files


def assert_same_image(image: np.ndarray, png, size) -> None:
    """The array equals the PNG's colour channels, and something was drawn."""
    w, h = size
    expected = read_png(png)[..., :3]
    assert image.dtype == np.uint8 and image.shape == (h, w, 3)
    differ = np.argwhere(np.any(image != expected, axis=-1))
    assert differ.size == 0, f"{len(differ)} pixels differ, first at {differ[:5].tolist()}"
    assert np.count_nonzero(image.any(axis=-1)) > 50, "nothing was drawn"


@pytest.mark.parametrize("method", ["sdf", "analytic", "splat", "poly200", "sdf:proxy=box"])
def test_methods_match_the_cli(synthetic, cli, method):
    d, a, f = synthetic
    size = (96, 80)
    image = glyphmarch.render(a["evals"], a["evecs"], AFFINE, method=method, size=size)
    png = d / f"cli-{method.replace(':', '_')}.png"
    cli("render", "--evals", f["evals"], "--evecs", f["evecs"], "--method", method,
        "--size", "96x80", "--out", png)
    assert_same_image(image, png, size)


@pytest.mark.parametrize(
    "view, radiological, extra",
    [
        ("coronal", False, {}),
        ("axial", True, {}),
        ("sagittal", False, {"labels": True}),
        ("coronal", False, {"projection": "orthographic", "labels": True}),
    ],
)
def test_views_match_the_cli(synthetic, cli, view, radiological, extra):
    d, a, f = synthetic
    size = (90, 90)
    image = glyphmarch.render(
        a["evals"], a["evecs"], AFFINE, view=view, radiological=radiological, size=size,
        encoding="srgb", **extra,
    )
    png = d / f"cli-{view}-{radiological}-{extra.get('projection', 'perspective')}.png"
    args = ["--view", view, "--encoding", "srgb"]
    args += ["--radiological"] if radiological else []
    args += ["--labels"] if extra.get("labels") else []
    args += ["--projection", extra["projection"]] if "projection" in extra else []
    cli("render", "--evals", f["evals"], "--evecs", f["evecs"], "--size", "90x90", *args,
        "--out", png)
    assert_same_image(image, png, size)


def test_effects_match_the_cli(synthetic, cli):
    d, a, f = synthetic
    size = (90, 90)
    image = glyphmarch.render(
        a["evals"], a["evecs"], AFFINE, size=size, effects="ao,shadows", light=(0, 1, 0.5),
    )
    png = d / "cli-effects.png"
    cli("render", "--evals", f["evals"], "--evecs", f["evecs"], "--size", "90x90",
        "--effects", "ao,shadows", "--light", "0,1,0.5", "--out", png)
    assert_same_image(image, png, size)
    plain = glyphmarch.render(a["evals"], a["evecs"], AFFINE, size=size)
    assert (plain != image).any()
    # The splat draws the same effects as the raster methods (to rounding).
    splat = glyphmarch.render(a["evals"], a["evecs"], AFFINE, size=size,
                              effects="aa,ao,shadows", light=(0, 1, 0.5), method="splat")
    analytic = glyphmarch.render(a["evals"], a["evecs"], AFFINE, size=size,
                                 effects="aa,ao,shadows", light=(0, 1, 0.5), method="analytic")
    assert np.abs(splat.astype(int) - analytic.astype(int)).max() <= 2
    assert (splat != glyphmarch.render(a["evals"], a["evecs"], AFFINE, size=size,
                                       method="splat")).any()
    reached = glyphmarch.render(
        a["evals"], a["evecs"], AFFINE, size=size, effects="ao,shadows", light=(0, 1, 0.5),
        ao_reach=3, shadow_reach=2, penumbra=2.5,
    )
    png = d / "cli-reaches.png"
    cli("render", "--evals", f["evals"], "--evecs", f["evecs"], "--size", "90x90",
        "--effects", "ao,shadows", "--light", "0,1,0.5", "--ao-reach", "3",
        "--shadow-reach", "2", "--penumbra", "2.5", "--out", png)
    assert_same_image(reached, png, size)
    assert (reached != image).any()
    smooth = glyphmarch.render(a["evals"], a["evecs"], AFFINE, size=size, effects="aa")
    png = d / "cli-aa.png"
    cli("render", "--evals", f["evals"], "--evecs", f["evecs"], "--size", "90x90",
        "--effects", "aa", "--out", png)
    assert_same_image(smooth, png, size)
    assert (plain != smooth).any()
    # Occlusion culling draws every effect as frustum culling does.
    every = glyphmarch.render(a["evals"], a["evecs"], AFFINE, size=size,
                              effects="aa,ao,shadows", light=(0, 1, 0.5))
    culled = glyphmarch.render(a["evals"], a["evecs"], AFFINE, size=size,
                               effects="aa,ao,shadows", light=(0, 1, 0.5), cull="occlusion")
    assert (every == culled).all()
    assert (every != smooth).any()
    with pytest.raises(glyphmarch.InputError, match="samples per silhouette pixel"):
        glyphmarch.render(a["evals"], a["evecs"], AFFINE, size=size, effects="aa=1")
    with pytest.raises(glyphmarch.InputError, match="applies to the sdf and analytic"):
        glyphmarch.render(a["evals"], a["evecs"], AFFINE, size=size, effects="ao",
                          method="boxes")
    with pytest.raises(glyphmarch.InputError, match="unknown effect"):
        glyphmarch.render(a["evals"], a["evecs"], AFFINE, size=size, effects="fog")
    with pytest.raises(glyphmarch.InputError, match="ao_reach 0"):
        glyphmarch.render(a["evals"], a["evecs"], AFFINE, size=size, effects="ao", ao_reach=0)
    with pytest.raises(glyphmarch.InputError, match="penumbra"):
        glyphmarch.render(a["evals"], a["evecs"], AFFINE, size=size, effects="shadows",
                          penumbra=float("nan"))
    with pytest.raises(glyphmarch.InputError, match="non-zero"):
        glyphmarch.render(a["evals"], a["evecs"], AFFINE, size=size, effects="shadows",
                          light=(0, 0, 0))


def test_tensor_mask_cones_and_options_match_the_cli(synthetic, cli):
    d, a, f = synthetic
    size = (100, 70)
    image = glyphmarch.render(
        tensor=a["tensor"], order="fsl", affine=AFFINE, mask=a["mask"], cones=a["cones"],
        extent=((1, 5), (0, 4), (1, 3)), scale=0.8, negative="abs", isotropic_fa=0.05,
        min_ratio=0.1, size=size, method="analytic",
    )
    png = d / "cli-tensor.png"
    cli("render", "--tensor", f["tensor"], "--order", "fsl", "--mask", f["mask"],
        "--cones", f["cones"], "--extent", "1:5,0:4,1:3", "--scale", "max:0.8",
        "--negative", "abs", "--isotropic-fa", "0.05", "--min-ratio", "0.1",
        "--size", "100x70", "--method", "analytic", "--out", png)
    assert_same_image(image, png, size)


def test_info_matches_the_cli(synthetic, cli):
    d, a, f = synthetic
    mine = glyphmarch.info(a["evals"], a["evecs"], AFFINE, mask=a["mask"], slice=(2, 0))
    theirs = cli.json("info", "--evals", f["evals"], "--evecs", f["evecs"], "--mask", f["mask"],
                      "--slice", "z:0")
    # What differs: the names of the sources.
    (field,) = mine["fields"]
    assert (field["files"], field["entry"], field["affine_source"]) == (
        ["evals", "evecs", "mask"], "glyphmarch.info", "array")
    for report in (mine, theirs):
        for field in report["fields"]:
            for key in ("files", "entry", "affine_source"):
                del field[key]
    assert mine == theirs
    # One voxel of each hard kind in the plane z = 0 (fields.eigen_field, the mask).
    skipped = mine["skipped"]
    assert (skipped["masked"], skipped["background"], skipped["nonfinite"]) == (1, 1, 1)
    assert (mine["adjusted"]["negative"], mine["adjusted"]["isotropic"]) == (1, 1)


def test_evecs_are_columns():
    """evecs[..., :, 0] is e1 (DIPY): a prolate glyph whose first column points along y is
    drawn tall by the default camera (on +z, y up); read as rows, e1 would point at the camera
    and the glyph would be wider than tall."""
    evals = np.array([1.7e-3, 0.3e-3, 0.2e-3]).reshape(1, 1, 1, 3)
    columns = np.array([[0.0, 0.0, 1.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])
    assert np.allclose(columns[:, 0], [0, 1, 0])
    image = glyphmarch.render(evals, columns.reshape(1, 1, 1, 3, 3), size=(64, 64))
    rows, cols = np.nonzero(image.any(axis=-1))
    height, width = np.ptp(rows) + 1, np.ptp(cols) + 1
    assert height > 3 * width, (height, width)


def test_list_inputs_and_threads():
    """Plain lists are converted; renders in two threads (the GIL released) give the image a
    single thread gives."""
    evals, evecs = eigen_field((3, 3, 1))
    single = glyphmarch.render(evals.tolist(), evecs.tolist(), size=(48, 40))
    out = [None, None]

    def work(k):
        out[k] = glyphmarch.render(evals, evecs, size=(48, 40))

    threads = [threading.Thread(target=work, args=(k,)) for k in range(2)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    for image in out:
        np.testing.assert_array_equal(image, single)


def test_a_doubtful_order_warns(synthetic):
    _, a, _ = synthetic
    with pytest.warns(glyphmarch.DataWarning, match="order mrtrix"):
        glyphmarch.info(tensor=a["tensor"], order="mrtrix")


# --- The FURY ROI (../shared/data/fury-dmri) -------------------------------------------------


@pytest.fixture(scope="module")
def roi(data_dir, tmp_path_factory):
    """The FURY ROI's evals/evecs as arrays (read with nibabel) and written back by nibabel."""
    src = data_dir / "fury-dmri"
    evals, affine = load_nifti(src / "roi_evals.nii.gz")
    evecs, _ = load_nifti(src / "roi_evecs.nii.gz")
    d = tmp_path_factory.mktemp("roi")
    files = {
        "evals": save_nifti(d / "evals.nii.gz", evals, affine),
        "evecs": save_nifti(d / "evecs.nii.gz", evecs, affine),
    }
    return d, (evals, evecs, affine), files, src


def test_fury_roi_coronal_slice_matches_the_cli(roi, cli):
    d, (evals, evecs, affine), f, src = roi
    size = (240, 240)
    image = glyphmarch.render(evals, evecs, affine, slice=("y", 15), view="coronal", size=size)
    for name, (ev, vec) in {
        "rewritten": (f["evals"], f["evecs"]),
        "original": (src / "roi_evals.nii.gz", src / "roi_evecs.nii.gz"),
    }.items():
        png = d / f"coronal-{name}.png"
        cli("render", "--evals", ev, "--evecs", vec, "--slice", "y:15", "--view", "coronal",
            "--size", "240x240", "--out", png)
        assert_same_image(image, png, size)


def test_fury_roi_whole_with_splat_matches_the_cli(roi, cli):
    d, (evals, evecs, affine), f, _ = roi
    size = (160, 120)
    image = glyphmarch.render(evals, evecs, affine, method="splat", size=size)
    png = d / "whole-splat.png"
    cli("render", "--evals", f["evals"], "--evecs", f["evecs"], "--method", "splat",
        "--size", "160x120", "--out", png)
    assert_same_image(image, png, size)


def test_fury_roi_info(roi):
    _, (evals, evecs, affine), _, _ = roi
    report = glyphmarch.info(evals, evecs, affine)
    # The README's numbers ("glyphmarch info"): 27,000 voxels, 22,202 glyphs, 4,798 background.
    assert (report["selected"], report["glyphs"]) == (27000, 22202)
    assert report["skipped"]["background"] == 4798
    assert report["fields"][0]["affine"][0] == [2.0, 0.0, 0.0, -80.0]
