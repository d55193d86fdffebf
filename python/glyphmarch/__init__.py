"""glyphmarch: diffusion-tensor glyphs (ellipsoids, uncertainty cones) rendered on Vulkan,
from numpy arrays.

The same engine as the ``glyphmarch`` command line, without files: ``render`` draws a tensor
field to an (H, W, 3) image, ``info`` says what it would draw, ``fit`` fits tensors and cone
angles to a diffusion-weighted image, ``bench`` runs the paper's experiment. See the README's
"Python" section.

Arrays follow DIPY and FURY: ``evals`` (X, Y, Z, 3), ``evecs`` (X, Y, Z, 3, 3) with the
eigenvectors in the columns (``evecs[..., :, j]`` belongs to ``evals[..., j]``, as
``dipy.reconst.dti.TensorFit.evecs``), eigenvectors in the voxel axes, ``affine`` the 4×4
voxel-to-world matrix (``nibabel``'s ``img.affine``). Errors raise :class:`InputError` (a
``ValueError``), :class:`FileError` (an ``OSError``) or :class:`DeviceError` (a
``RuntimeError``), all :class:`Error`, with the engine's message.
"""

from __future__ import annotations

import json
import os
import warnings
from typing import Any, Dict, List, Mapping, Optional, Sequence, Tuple, Union

import numpy as np

from . import _native
from ._errors import DataWarning, DeviceError, Error, FileError, InputError

__all__ = [
    "render",
    "info",
    "fit",
    "bench",
    "device",
    "devices",
    "Error",
    "InputError",
    "FileError",
    "DeviceError",
    "DataWarning",
    "DEFAULT_SIZE",
    "__version__",
]

__version__: str = _native.__version__

#: Image size (width, height) when ``render`` is given none: the command line's default.
DEFAULT_SIZE: Tuple[int, int] = tuple(_native.DEFAULT_SIZE)  # type: ignore[assignment]

ArrayLike = Any
Color = Tuple[float, float, float]


def _array(value: ArrayLike, name: str, dtype: Any = np.float64) -> Optional[np.ndarray]:
    """``value`` as a numpy array of ``dtype`` (``None`` stays ``None``)."""
    if value is None:
        return None
    try:
        return np.asarray(value, dtype=dtype)
    except (TypeError, ValueError) as e:
        raise InputError(f"{name}: not an array of numbers ({e})") from None


def _axis_name(axis: Union[str, int]) -> str:
    if isinstance(axis, (int, np.integer)) and not isinstance(axis, bool):
        if 0 <= int(axis) <= 2:
            return "ijk"[int(axis)]
        raise InputError(f"slice axis {axis}: expected 0, 1 or 2 (or x, y, z)")
    return str(axis)


def _slice_text(value: Union[None, str, Tuple[Union[str, int], int]]) -> Optional[str]:
    """``"z:15"`` as given, or ``("z", 15)`` / ``(2, 15)`` written that way."""
    if value is None or isinstance(value, str):
        return value
    try:
        axis, index = value
    except (TypeError, ValueError):
        raise InputError(
            f"slice {value!r}: expected \"AXIS:INDEX\" (e.g. \"z:15\") or (axis, index)"
        ) from None
    return f"{_axis_name(axis)}:{int(index)}"


def _extent_text(value: Union[None, str, Sequence[Sequence[int]]]) -> Optional[str]:
    """``"x0:x1,y0:y1,z0:z1"`` as given, or ((x0, x1), (y0, y1), (z0, z1)) written that way."""
    if value is None or isinstance(value, str):
        return value
    try:
        return ",".join(f"{int(lo)}:{int(hi)}" for lo, hi in value)
    except (TypeError, ValueError):
        raise InputError(
            f"extent {value!r}: expected \"X0:X1,Y0:Y1,Z0:Z1\" or ((x0, x1), (y0, y1), (z0, z1))"
        ) from None


def _scale_text(value: Union[None, str, float]) -> Optional[str]:
    """``"max"``, ``"max:0.8"``, ``"absolute:1000"`` as given; a number is ``max`` times it."""
    if value is None or isinstance(value, str):
        return value
    return f"max:{float(value)!r}"


def _field(
    evals: ArrayLike = None,
    evecs: ArrayLike = None,
    affine: ArrayLike = None,
    *,
    tensor: ArrayLike = None,
    order: Optional[str] = None,
    mask: ArrayLike = None,
    cones: ArrayLike = None,
    slice: Union[None, str, Tuple[Union[str, int], int]] = None,
    extent: Union[None, str, Sequence[Sequence[int]]] = None,
    scale: Union[None, str, float] = None,
    negative: Optional[str] = None,
    negative_color: Optional[Color] = None,
    background_floor: Optional[float] = None,
    isotropic_fa: Optional[float] = None,
    isotropic_color: Optional[Color] = None,
    fa_threshold: Optional[float] = None,
    frame: Optional[str] = None,
    min_ratio: Optional[float] = None,
    cone_color: Optional[Color] = None,
    underlay: ArrayLike = None,
    underlay_affine: ArrayLike = None,
    underlay_window: Optional[Tuple[float, float]] = None,
) -> Dict[str, Any]:
    """The field dictionary the extension module takes: arrays as float64, the options in the
    command line's spellings."""
    return {
        "evals": _array(evals, "evals"),
        "evecs": _array(evecs, "evecs"),
        "tensor": _array(tensor, "tensor"),
        "affine": _array(affine, "affine"),
        "mask": _array(mask, "mask"),
        "cones": _array(cones, "cones"),
        "underlay": _array(underlay, "underlay"),
        "underlay_affine": _array(underlay_affine, "underlay_affine"),
        "order": order,
        "slice": _slice_text(slice),
        "extent": _extent_text(extent),
        "scale": _scale_text(scale),
        "negative": negative,
        "negative_color": negative_color,
        "background_floor": background_floor,
        "isotropic_fa": isotropic_fa,
        "isotropic_color": isotropic_color,
        "fa_threshold": fa_threshold,
        "frame": frame,
        "min_ratio": min_ratio,
        "cone_color": cone_color,
        "underlay_window": underlay_window,
    }


def _warn(messages: List[str]) -> None:
    for m in messages:
        warnings.warn(m, DataWarning, stacklevel=3)


def _camera(camera: Optional[Mapping[str, Any]]) -> Optional[tuple]:
    """A scene file's camera (eye, target, up, fov_y_deg) as the extension module takes it."""
    if camera is None:
        return None
    if not isinstance(camera, Mapping):
        raise InputError(
            "camera: expected a dict with eye, target and optionally up, fov_y_deg"
        )
    unknown = set(camera) - {"eye", "target", "up", "fov_y_deg"}
    if unknown:
        raise InputError(
            f"camera: unknown key(s) {sorted(unknown)}; expected eye, target, up, fov_y_deg"
        )
    if "eye" not in camera or "target" not in camera:
        raise InputError("camera: eye and target are required")
    vec = lambda k, v: [float(x) for x in _array(v, f"camera {k}").reshape(-1)]  # noqa: E731
    return (
        vec("eye", camera["eye"]),
        vec("target", camera["target"]),
        vec("up", camera.get("up", (0.0, 1.0, 0.0))),
        float(camera.get("fov_y_deg", 40.0)),
    )


def render(
    evals: ArrayLike = None,
    evecs: ArrayLike = None,
    affine: ArrayLike = None,
    *,
    tensor: ArrayLike = None,
    order: Optional[str] = None,
    mask: ArrayLike = None,
    cones: ArrayLike = None,
    slice: Union[None, str, Tuple[Union[str, int], int]] = None,
    extent: Union[None, str, Sequence[Sequence[int]]] = None,
    view: Optional[str] = None,
    radiological: bool = False,
    camera: Optional[Mapping[str, Any]] = None,
    projection: Optional[str] = None,
    method: str = "sdf",
    size: Tuple[int, int] = DEFAULT_SIZE,
    scale: Union[None, str, float] = None,
    background: Color = (0.0, 0.0, 0.0),
    negative: Optional[str] = None,
    negative_color: Optional[Color] = None,
    background_floor: Optional[float] = None,
    isotropic_fa: Optional[float] = None,
    isotropic_color: Optional[Color] = None,
    fa_threshold: Optional[float] = None,
    frame: Optional[str] = None,
    min_ratio: Optional[float] = None,
    cone_color: Optional[Color] = None,
    underlay: ArrayLike = None,
    underlay_affine: ArrayLike = None,
    underlay_window: Optional[Tuple[float, float]] = None,
    cull: str = "frustum",
    labels: bool = False,
    effects: Optional[str] = None,
    light: Optional[Tuple[float, float, float]] = None,
    ao_reach: Optional[float] = None,
    shadow_reach: Optional[float] = None,
    penumbra: Optional[float] = None,
    encoding: str = "linear",
    device: Optional[str] = None,
) -> np.ndarray:
    """Render a diffusion-tensor field to an image, as ``glyphmarch render`` does.

    The same image as ``glyphmarch render --evals E --evecs V [options]`` on NIfTI files
    holding the same arrays and affine, with the same defaults (tested pixel for pixel).

    Parameters
    ----------
    evals : array_like, (X, Y, Z, 3)
        Eigenvalues (any order; sorted here), e.g. ``TensorFit.evals`` of DIPY. A single slice
        is (X, Y, 1, 3).
    evecs : array_like, (X, Y, Z, 3, 3)
        Eigenvectors in the columns: ``evecs[i, j, k, :, n]`` belongs to ``evals[i, j, k, n]``
        (DIPY's ``TensorFit.evecs``, FURY's layout), in the voxel axes.
    affine : array_like, (4, 4), optional
        Voxel-to-world transform (``img.affine``); voxel (i, j, k) is drawn at
        ``affine @ [i, j, k, 1]`` and the eigenvectors are turned by its rotation. Default: the
        identity (voxel indices are world coordinates). Every entry must be finite.
    tensor : array_like, (X, Y, Z, 6) or (X, Y, Z, 1, 6), optional
        Six tensor components instead of evals/evecs, eigen-decomposed by the engine; a 4-D
        array needs ``order``.
    order : {"dipy", "fsl", "mrtrix"}, optional
        Component order of ``tensor``: dipy (xx, xy, yy, xz, yz, zz), fsl (xx, xy, xz, yy, yz,
        zz), mrtrix (xx, yy, zz, xy, xz, yz). A 5-D tensor is DIPY's order unless told.
    mask : array_like, (X, Y, Z), optional
        Voxels where it is 0 (or not finite) are not drawn.
    cones : array_like, (X, Y, Z), optional
        Uncertainty-cone half-angles in degrees (``fit(...)["cone_deg"]``): a cone about e1 in
        every drawn voxel whose angle is in (0, 90).
    slice : str or (axis, index), optional
        One plane of voxels: ``"z:15"``, ``("y", 15)`` or ``(2, 15)`` (axis 0, 1, 2 = x, y, z).
    extent : str or ((x0, x1), (y0, y1), (z0, z1)), optional
        A box of voxels, inclusive indices; not with ``slice``.
    view : {"axial", "coronal", "sagittal"}, optional
        Look along the slice normal in world (RAS) space, framed to the glyphs, neurological
        (the subject's right on the image's right); see the README's "Views".
    radiological : bool
        With ``view`` axial or coronal: the subject's right on the image's left.
    camera : dict, optional
        ``{"eye": (x, y, z), "target": (x, y, z), "up": (0, 1, 0), "fov_y_deg": 40}`` (world
        coordinates; up and fov optional) instead of a view. Default: on +z looking at the
        glyphs' centre, framing them all.
    projection : {"perspective", "orthographic"}, optional
        The camera's projection (default perspective): orthographic rays are parallel, the
        view as high as the perspective one is at the target, as mrview and FSLeyes show a
        slice; see the README's "Camera convention".
    method : str
        ``"sdf"`` (default), ``"analytic"``, ``"splat"``, ``"poly724"``, any ``polyN``,
        ``"superquadric"``, ``"boxes"``, with settings after colons (``"sdf:steps=32"``,
        ``"splat:march=sdf"``, ``"sdf:proxy=box"``): the command line's methods.
    size : (int, int)
        Image width and height in pixels; the result is (height, width, 3).
    scale : str or float, optional
        Glyph size: ``"max"`` (default: each voxel's largest eigenvalue fills the voxel),
        ``"max:0.8"`` or ``0.8`` (that fraction of it), ``"absolute:1000"`` (semi-axis =
        1000 × eigenvalue).
    background : (float, float, float)
        Background colour, linear RGB in [0, 1].
    negative : {"skip", "clamp", "abs", "highlight"}, optional
        Voxels with a negative eigenvalue (default highlight, in ``negative_color``).
    negative_color, isotropic_color, cone_color : (float, float, float), optional
        Colours, RGB in [0, 1].
    background_floor : float, optional
        Voxels whose largest |eigenvalue| is at most this are background (default 1e-8).
    isotropic_fa : float, optional
        Voxels with FA below this are drawn as spheres (default 0.01; 0 turns it off).
    fa_threshold : float, optional
        Voxels with FA below this are not drawn.
    frame : {"voxel", "world"}, optional
        Axes of the eigenvectors: voxel (DIPY, FSL; default) or world (MRtrix).
    min_ratio : float, optional
        Raise every semi-axis to at least this fraction of the largest (FURY uses 0.05).
    underlay : array_like, (X', Y', Z'), optional
        A scalar image (FA map, b0) drawn as the slice plane under the glyphs; needs ``slice``.
    underlay_affine : array_like, (4, 4), optional
        The underlay's voxel-to-world transform (default: ``affine``); it is resampled through
        both.
    underlay_window : (float, float), optional
        The underlay's window in its own units (default its 2nd–98th percentile).
    cull : {"frustum", "none", "occlusion"}
        Which glyphs are skipped before drawing (the image is the same).
    labels : bool
        Draw orientation letters (R/L, A/P, S/I) at the edges.
    effects : str, optional
        ``"ao"``, ``"shadows"``, ``"ao,shadows"`` (``",map=N"`` for the per-glyph maps'
        resolution, default 12; 24 in a scene with cones): ambient occlusion and soft shadows;
        ``"aa"`` (``"aa=N"``: N shaded samples per silhouette pixel, default 8): antialiasing;
        ``"aa=coverage"``: its cheaper form, each glyph's edge blended by its coverage in closed form
        (sdf and analytic, not cones); any combination, for the sdf, analytic and splat methods, ao and shadows also for the
        polygons (``--effects``; the README's "Effects").
    light : (float, float, float), optional
        The direction towards the shadows' light, world coordinates (``--light``; default over
        the camera's left shoulder).
    ao_reach, shadow_reach : float, optional
        The effects' reaches in scene units (the median largest glyph radius), 0.01 to 16;
        defaults 1 and 4 (``--ao-reach``, ``--shadow-reach``).
    penumbra : float, optional
        The shadows' sharpness, 0.5 to 1000, default 8 (``--penumbra``).
    encoding : {"linear", "srgb"}
        ``"linear"``: the rendered values (the command line's PNG, what tests measure);
        ``"srgb"``: sRGB-encoded for display (``--encoding srgb``).
    device : str, optional
        Use the Vulkan device whose name contains this (case-insensitive).

    Returns
    -------
    numpy.ndarray
        uint8, shape (height, width, 3), row 0 at the top.

    Raises
    ------
    InputError
        Wrong shapes, a non-finite or singular affine, an unknown method, view or option value,
        out-of-range numbers (the engine's message names the problem).
    DeviceError
        No usable Vulkan device, out of device memory, validation errors.

    Warns
    -----
    DataWarning
        Doubts about the data (a tensor order that makes many diagonals negative).
    """
    field = _field(
        evals,
        evecs,
        affine,
        tensor=tensor,
        order=order,
        mask=mask,
        cones=cones,
        slice=slice,
        extent=extent,
        scale=scale,
        negative=negative,
        negative_color=negative_color,
        background_floor=background_floor,
        isotropic_fa=isotropic_fa,
        isotropic_color=isotropic_color,
        fa_threshold=fa_threshold,
        frame=frame,
        min_ratio=min_ratio,
        cone_color=cone_color,
        underlay=underlay,
        underlay_affine=underlay_affine,
        underlay_window=underlay_window,
    )
    image, messages = _native.render(
        field,
        method,
        None if size is None else tuple(size),
        view,
        bool(radiological),
        _camera(camera),
        projection,
        None if background is None else tuple(background),
        cull,
        bool(labels),
        encoding,
        device,
        effects,
        None if light is None else tuple(float(x) for x in light),
        None if ao_reach is None else float(ao_reach),
        None if shadow_reach is None else float(shadow_reach),
        None if penumbra is None else float(penumbra),
    )
    _warn(messages)
    return image


def info(
    evals: ArrayLike = None,
    evecs: ArrayLike = None,
    affine: ArrayLike = None,
    **options: Any,
) -> Dict[str, Any]:
    """What ``render`` would draw from these arrays, as ``glyphmarch info`` reports it.

    Takes the tensor-field arguments of :func:`render` (``tensor``, ``order``, ``mask``,
    ``cones``, ``slice``, ``extent``, ``scale``, ``negative``, ``background_floor``,
    ``isotropic_fa``, ``fa_threshold``, ``frame``, ``min_ratio``, …) and returns the report as
    a dict: ``glyphs``, ``selected``, ``skipped`` (``background``, ``nonfinite``, ``negative``,
    ``masked``, ``fa_threshold``, ``invalid``), ``adjusted``, ``fa`` and ``md`` (mean, min,
    max), world ``bounds``, ``gpu_bytes`` and per field its ``dims``, ``affine`` and
    ``files`` (the argument names).
    """
    text, messages = _native.info(_field(evals, evecs, affine, **options))
    _warn(messages)
    return json.loads(text)


def fit(
    dwi: ArrayLike,
    bvals: ArrayLike,
    bvecs: ArrayLike,
    mask: ArrayLike = None,
    *,
    sigma: Optional[float] = None,
    sigma_from_b0: bool = False,
    confidence: float = 0.95,
) -> Dict[str, Any]:
    """Fit diffusion tensors and e1's uncertainty cone in every voxel, as ``glyphmarch fit``.

    Two-pass weighted least squares (DIPY's WLS) and first-order perturbation cones; the same
    numbers as ``glyphmarch fit`` writes for the same data (float32, as its files).

    Parameters
    ----------
    dwi : array_like, (X, Y, Z, N)
        Diffusion-weighted signals, one volume per gradient (kept as float32, as the command
        line keeps a DWI).
    bvals : array_like, (N,)
        b-values in s/mm²; b ≤ 50 counts as b = 0.
    bvecs : array_like, (N, 3) or (3, N)
        Gradient directions in the voxel axes (FSL's and DIPY's convention), either layout;
        unit length for b > 0 (within 5 %, renormalised), anything (NaN too) for b = 0.
    mask : array_like, (X, Y, Z), optional
        Voxels where it is 0 (or not finite) are not fitted.
    sigma : float, optional
        Noise standard deviation of the signal (default: estimated from the fit residuals).
    sigma_from_b0 : bool
        Estimate sigma from the spread of the b = 0 volumes (needs at least two).
    confidence : float
        Fraction of fitted directions each cone should hold, in (0, 1).

    Returns
    -------
    dict
        ``evals`` (X, Y, Z, 3) descending, ``evecs`` (X, Y, Z, 3, 3) eigenvectors in columns
        (``evecs[..., :, j]`` belongs to ``evals[..., j]``), ``fa`` (X, Y, Z), ``cone_deg``
        (X, Y, Z) half-angles in degrees (−1: direction undefined, −2: not fitted), all
        float32, and ``summary``: the JSON summary the command prints (voxels fitted and
        skipped by reason, sigma, mean FA, median cone, the table's facts) without
        ``outputs``.
    """
    dwi_a = _array(dwi, "dwi", np.float32)
    bvecs_a = _array(bvecs, "bvecs")
    evals, evecs, fa, cone, summary = _native.fit(
        dwi_a,
        _array(bvals, "bvals"),
        bvecs_a,
        _array(mask, "mask"),
        None if sigma is None else float(sigma),
        bool(sigma_from_b0),
        float(confidence),
    )
    return {
        "evals": evals,
        "evecs": evecs,
        "fa": fa,
        "cone_deg": cone,
        "summary": json.loads(summary),
    }


def bench(
    methods: Union[str, Sequence[str]] = _native.BENCH_METHODS,
    counts: Sequence[int] = tuple(_native.BENCH_COUNTS),
    seconds: float = _native.BENCH_SECONDS,
    *,
    frames: Optional[int] = None,
    warmup_frames: int = _native.BENCH_WARMUP_FRAMES,
    size: Tuple[int, int] = tuple(_native.BENCH_SIZE),
    seed: int = _native.BENCH_SEED,
    rounds: int = _native.BENCH_ROUNDS,
    cull: str = "frustum",
    projection: Optional[str] = None,
    scene: Union[None, str, os.PathLike] = None,
    field: Optional[Mapping[str, Any]] = None,
    out: Union[None, str, os.PathLike] = None,
    progress: bool = False,
    device: Optional[str] = None,
) -> Dict[str, Any]:
    """Run the bench (the paper's experiment), as ``glyphmarch bench``.

    For each glyph count the seeded tensor grid (or ``scene`` / ``field``) turns about its
    centre while each method draws it for ``seconds`` (or exactly ``frames`` frames), timed
    with GPU timestamps. The defaults are the command line's (60 s a cell: the paper's protocol).

    Parameters
    ----------
    methods : str or sequence of str
        Methods and settings, e.g. ``["sdf", "splat"]`` or ``"poly724,sdf:proxy=box"``.
    counts : sequence of int
        Glyph counts of the generated grid (ignored with ``scene`` or ``field``).
    seconds : float
        Timed seconds per (method, count) cell.
    frames : int, optional
        A fixed number of timed frames per cell on a fixed camera path instead of ``seconds``.
    warmup_frames, size, seed, rounds, cull, projection
        As ``glyphmarch bench --warmup-frames --size --seed --rounds --cull --projection``.
    scene : path, optional
        A scene JSON file to bench instead of the grids.
    field : dict, optional
        A tensor field to bench instead: the tensor-field arguments of :func:`render`
        (``dict(evals=..., evecs=..., affine=..., slice="z:15")``).
    out : path, optional
        Also write ``summary.json``, ``frames.csv``, ``table.md`` and ``fps.svg`` there.
    progress : bool
        Print progress on stderr (one line per cell when stderr is not a terminal).
    device : str, optional
        Use the Vulkan device whose name contains this.

    Returns
    -------
    dict
        The contents of ``summary.json``: ``tool``, ``device``, ``size``, ``cells`` (one per
        method and count: ``method``, ``count``, ``frames``, ``seconds``, ``fps``, ``cpu_ms``
        and ``gpu_ms`` statistics, pipeline counters, ``bytes_per_glyph``, ``covered_px``),
        ``build``, ``machine``, ``date`` and the run's settings (README, "Outputs").
    """
    if not isinstance(methods, str):
        methods = ",".join(methods)
    field_dict = None if field is None else _field(**dict(field))
    text = _native.bench(
        methods,
        [int(c) for c in counts],
        float(seconds),
        None if frames is None else int(frames),
        int(warmup_frames),
        tuple(size),
        int(seed),
        int(rounds),
        cull,
        projection,
        None if scene is None else os.fspath(scene),
        field_dict,
        None if out is None else os.fspath(out),
        bool(progress),
        device,
    )
    return json.loads(text)


def device(device: Optional[str] = None) -> Dict[str, Any]:
    """The Vulkan device calls render on (with this ``device`` name filter), as result files
    record it: ``name``, ``type``, ``driver``, ``api``, ``api_path``, ``vendor_id``,
    ``device_id``, ``driver_version``. Opens it if no call has yet."""
    return json.loads(_native.device_info(device))


def devices() -> List[Dict[str, Any]]:
    """Every Vulkan device the loader reports, usable or not (``glyphmarch --list-devices``)."""
    return json.loads(_native.devices())
