//! `glyphmarch fit`: diffusion-tensor fitting of a diffusion-weighted image, with the
//! uncertainty cone of each voxel's principal direction.
//!
//! [`gradients`] reads and checks the b-value/b-vector table, [`dti`] fits the log-linear
//! tensor model by two-pass weighted least squares (as DIPY's WLS), [`uncertainty`] turns the
//! fit's covariance into a cone half-angle by first-order perturbation theory, and [`volume`]
//! reads and writes NIfTI. [`run`] is the whole command; [`VoxelFitter`] is one voxel, for
//! callers (and tests) that bring their own signals.

pub mod dti;
pub mod gradients;
pub mod uncertainty;
pub mod volume;

use std::ffi::OsString;
use std::path::{Path, PathBuf};

use glam::DMat3;
use serde::Serialize;

use crate::error::{Error, Result};
use crate::scene::tensor::{fractional_anisotropy, symmetric_eigen};
use dti::{Design, TensorFit};
use gradients::{BvecLayout, GradientTable, B0_THRESHOLD, UNIT_TOLERANCE};

/// Cone value written where the voxel was fitted but its principal direction is undefined
/// (λ1 ≤ 0, (λ1 − λ2)/λ1 < [`uncertainty::REL_GAP_MIN`], or a non-finite covariance).
pub const CONE_UNDEFINED: f32 = -1.0;
/// Cone value written where the voxel was not fitted (masked out or skipped).
pub const CONE_NOT_FITTED: f32 = -2.0;

/// Where the noise standard deviation σ of the signal comes from.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Sigma {
    /// Given by the user, in signal units.
    Given(f64),
    /// Pooled spread of the b = 0 volumes across the fitted voxels (needs ≥ 2 of them).
    FromB0,
    /// Pooled residuals of the fits: σ̂² = Σ (S − Ŝ)² / Σ (n − 7) over fitted voxels.
    FromResiduals,
}

/// What `glyphmarch fit` reads, how it estimates the noise, and where it writes.
#[derive(Clone, Debug)]
pub struct FitOptions {
    /// The 4-D diffusion-weighted image (x, y, z, volume): NIfTI-1, MRtrix or NRRD.
    pub dwi: PathBuf,
    /// FSL `.bval`: one b-value (s/mm²) per volume. With `bvec`; without both, the table is
    /// the DWI's own (MRtrix, NRRD) or the `.bval`/`.bvec` beside it (see [`gradient_source`]).
    pub bval: Option<PathBuf>,
    /// FSL `.bvec`: one gradient direction per volume (either layout).
    pub bvec: Option<PathBuf>,
    /// An MRtrix gradient file (`x y z b` per volume, scanner coordinates) instead of
    /// `bval`/`bvec`.
    pub grad: Option<PathBuf>,
    /// Voxels where this 3-D image is 0 (or not finite) are not fitted.
    pub mask: Option<PathBuf>,
    /// Where the noise sd σ of the cones comes from.
    pub sigma: Sigma,
    /// Coverage of each cone, in (0, 1) (e.g. 0.95).
    pub confidence: f64,
    /// Output paths are this plus `_evals.nii.gz`, `_evecs.nii.gz`, `_fa.nii.gz` and
    /// `_cone_deg.nii.gz`; its directory must exist.
    pub out_prefix: PathBuf,
}

/// Why a voxel was not fitted.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Skip {
    /// Zero (or non-finite) in the mask.
    Masked,
    /// A non-finite signal in some volume.
    NonFinite,
    /// Every signal ≤ 0 (background, or masked out by earlier processing).
    AllZero,
    /// Every b = 0 signal ≤ 0 while some diffusion-weighted one is positive: S0 is unknown.
    B0NotPositive,
    /// A weighted system was singular or the result was not finite.
    FitFailed,
}

/// One fitted voxel.
#[derive(Clone, Debug)]
pub struct VoxelResult {
    /// Eigenvalues, descending, clamped from below to the minimum diffusivity (what is written
    /// and what FA is computed from, as DIPY does).
    pub evals: [f64; 3],
    /// Eigenvalues as fitted (may be negative): the perturbation theory uses these.
    pub evals_raw: [f64; 3],
    /// Eigenvectors in the columns, matching `evals`.
    pub evecs: DMat3,
    /// Fractional anisotropy of `evals`.
    pub fa: f64,
    /// Whether any eigenvalue was raised to the minimum diffusivity.
    pub clamped: bool,
    /// C = J Σ_D Jᵀ for σ = 1; `None` when the direction is undefined.
    pub direction_cov_unit: Option<[[f64; 2]; 2]>,
    /// The confidence radius r (tangent of the half-angle) for σ = 1; r scales with σ.
    /// `None` when the direction is undefined.
    pub radius_unit_sigma: Option<f64>,
    /// The tensor fit itself (parameters, covariance, residuals).
    pub fit: TensorFit,
}

impl VoxelResult {
    /// The cone half-angle in degrees for noise sd `sigma`; `None` when undefined.
    pub fn cone_deg(&self, sigma: f64) -> Option<f64> {
        self.radius_unit_sigma
            .map(|r| uncertainty::half_angle_deg(r, sigma))
    }

    /// The principal eigenvector (unit; its sign is arbitrary).
    pub fn e1(&self) -> glam::DVec3 {
        self.evecs.x_axis
    }
}

/// Everything needed to fit one voxel of a given acquisition.
#[derive(Clone, Debug)]
pub struct VoxelFitter {
    /// The acquisition's design matrix.
    pub design: Design,
    b0: Vec<usize>,
    /// Signals are raised to this before the logarithm.
    pub floor: f64,
    /// Eigenvalues are raised to this (DIPY's floor, ~1e-6 / b_max).
    pub min_diffusivity: f64,
    /// Coverage of the cones, in (0, 1).
    pub confidence: f64,
}

impl VoxelFitter {
    /// `None` when the gradient table cannot determine a tensor. `confidence` must lie in
    /// (0, 1) (checked by [`run`]; otherwise no voxel gets a cone).
    pub fn new(table: &GradientTable, confidence: f64) -> Option<Self> {
        let design = Design::new(table)?;
        Some(VoxelFitter {
            b0: table.b0_volumes(),
            floor: dti::MIN_SIGNAL,
            // Eigenvalues are clamped from below as DIPY does: ~1e-9 mm²/s at b = 1000.
            min_diffusivity: design.min_diffusivity(),
            confidence,
            design,
        })
    }

    /// Fits one voxel's signals (one per volume, in table order); `Err` says why it was
    /// skipped.
    pub fn fit(&self, signal: &[f64]) -> std::result::Result<VoxelResult, Skip> {
        if signal.iter().any(|s| !s.is_finite()) {
            return Err(Skip::NonFinite);
        }
        if signal.iter().all(|&s| s <= 0.0) {
            return Err(Skip::AllZero);
        }
        if !self.b0.is_empty() && self.b0.iter().all(|&i| signal[i] <= 0.0) {
            return Err(Skip::B0NotPositive);
        }
        let fit = self.design.fit(signal, self.floor).ok_or(Skip::FitFailed)?;
        let (evals_raw, evecs) = symmetric_eigen(fit.tensor()).ok_or(Skip::FitFailed)?;
        let evals = evals_raw.map(|l| l.max(self.min_diffusivity));
        let clamped = evals_raw.iter().any(|&l| l < self.min_diffusivity);
        let direction_cov_unit =
            uncertainty::direction_covariance(evals_raw, evecs, &fit.tensor_cov_unit());
        let radius_unit_sigma =
            direction_cov_unit.and_then(|c| uncertainty::gaussian_radius(c, self.confidence));
        Ok(VoxelResult {
            evals,
            evals_raw,
            evecs,
            fa: fractional_anisotropy(evals),
            clamped,
            direction_cov_unit,
            radius_unit_sigma,
            fit,
        })
    }
}

/// Voxels not fitted, by reason ([`Skip`]).
#[derive(Clone, Debug, Default, Serialize)]
pub struct SkipCounts {
    /// Zero (or not finite) in the mask.
    pub masked: usize,
    /// Every signal ≤ 0.
    pub all_zero: usize,
    /// A non-finite signal.
    pub non_finite: usize,
    /// Every b = 0 signal ≤ 0 while a diffusion-weighted one is positive.
    pub b0_not_positive: usize,
    /// Singular system or non-finite result.
    pub fit_failed: usize,
}

/// The flag values the cone image uses where there is no angle (so readers need not
/// hard-code them).
#[derive(Clone, Debug, Serialize)]
pub struct ConeFlags {
    /// [`CONE_UNDEFINED`].
    pub direction_undefined: f32,
    /// [`CONE_NOT_FITTED`].
    pub not_fitted: f32,
}

/// The four images written, as paths.
#[derive(Clone, Debug, Serialize)]
pub struct Outputs {
    /// (X, Y, Z, 3) eigenvalues, descending.
    pub evals: String,
    /// (X, Y, Z, 3, 3) eigenvectors in columns.
    pub evecs: String,
    /// (X, Y, Z) fractional anisotropy.
    pub fa: String,
    /// (X, Y, Z) cone half-angles in degrees, or the [`ConeFlags`] values.
    pub cone_deg: String,
}

/// What `glyphmarch fit` prints (as JSON) to stdout.
#[derive(Clone, Debug, Serialize)]
pub struct FitSummary {
    /// The diffusion-weighted image read.
    pub dwi: String,
    /// Where the b-values came from (the `.bval` file, or the DWI for its own table).
    pub bval: String,
    /// Where the b-vectors came from.
    pub bvec: String,
    /// `given` (--bval/--bvec), `beside the DWI` (found by name) or `DWI header` (MRtrix
    /// `dw_scheme`, NRRD `DWMRI_` keys).
    pub gradients: &'static str,
    /// Its dimensions (x, y, z, volumes).
    pub shape: Vec<usize>,
    /// Number of volumes (table entries).
    pub volumes: usize,
    /// Volumes with b ≤ `b0_threshold`.
    pub b0_volumes: usize,
    /// Largest b-value, s/mm².
    pub b_max: f64,
    /// How the `.bvec` file was laid out.
    pub bvec_layout: BvecLayout,
    /// Diffusion-weighted b-vectors renormalised to unit length.
    pub bvecs_renormalised: usize,
    /// [`B0_THRESHOLD`], s/mm².
    pub b0_threshold: f64,
    /// [`UNIT_TOLERANCE`]: accepted relative deviation of a b-vector's length from 1.
    pub unit_tolerance: f64,
    /// Spatial voxels of the image (x·y·z).
    pub voxels: usize,
    /// Voxels fitted (the others are counted in `skipped`).
    pub voxels_fitted: usize,
    /// Voxels not fitted, by reason.
    pub skipped: SkipCounts,
    /// Fitted voxels whose principal direction is undefined (cone [`CONE_UNDEFINED`]).
    pub direction_undefined: usize,
    /// Fitted voxels with an eigenvalue raised to `min_diffusivity`.
    pub eigenvalues_clamped: usize,
    /// Mean FA over the fitted voxels; `None` when none was fitted.
    pub mean_fa: Option<f64>,
    /// Median cone half-angle (degrees) over the voxels that have one.
    pub median_cone_deg: Option<f64>,
    /// Coverage of the cones.
    pub confidence: f64,
    /// The noise sd σ the cones use, in signal units.
    pub sigma: f64,
    /// Where σ came from: `given`, `b0` or `residuals`.
    pub sigma_source: &'static str,
    /// σ estimated from the fit residuals, pooled over fitted voxels (reported whichever
    /// σ is used).
    pub sigma_residuals: Option<f64>,
    /// σ estimated from the spread of the b = 0 volumes; `None` with fewer than two.
    pub sigma_b0: Option<f64>,
    /// Signals were raised to this before the logarithm.
    pub signal_floor: f64,
    /// Eigenvalues were raised to this (mm²/s when b is in s/mm²).
    pub min_diffusivity: f64,
    /// The cone image's flag values.
    pub cone_flags: ConeFlags,
    /// The images written; `None` (and absent from the JSON) for a fit of arrays in memory
    /// ([`fit_arrays`]), which writes nothing.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub outputs: Option<Outputs>,
}

impl FitSummary {
    /// The summary as pretty-printed JSON (what stdout gets).
    pub fn to_json(&self) -> String {
        // Serialising plain numbers, strings and options cannot fail.
        serde_json::to_string_pretty(self).unwrap_or_else(|e| format!("{{\"error\": \"{e}\"}}"))
    }
}

/// Per-voxel outcome kept between the fitting pass and the writing pass (σ, hence the cone
/// angles, is only known once every voxel is fitted when it is estimated from the data).
#[derive(Clone, Copy)]
struct Compact {
    evals: [f32; 3],
    evecs: [f32; 9],
    fa: f32,
    radius: Option<f64>,
    clamped: bool,
    rss: f64,
    /// Σ (S_b0 − mean)² over the voxel's b = 0 volumes.
    b0_ss: f64,
}

fn output_path(prefix: &Path, suffix: &str) -> PathBuf {
    let mut s = OsString::from(prefix.as_os_str());
    s.push(suffix);
    PathBuf::from(s)
}

/// The whole `glyphmarch fit` command: read, fit every voxel, write the four images, summarise.
pub fn run(opts: &FitOptions) -> Result<FitSummary> {
    let paths = check_options(opts)?;
    let (gradients, early_dwi) = gradient_source(opts)?;
    let fitter = voxel_fitter(opts.sigma, opts.confidence, &gradients)?;
    let dwi = match early_dwi {
        Some(dwi) => check_dwi(&opts.dwi, dwi, &gradients)?,
        None => check_dwi(&opts.dwi, volume::read(&opts.dwi)?, &gradients)?,
    };
    let spatial = dwi.spatial_dims();
    let mask = match &opts.mask {
        Some(path) => Some(mask_flags(&volume::read(path)?, spatial, path)?),
        None => None,
    };
    let fitted = fit_image(fitter, &dwi, mask.as_deref(), opts.sigma, &opts.dwi)?;
    write_images(&paths, &dwi, spatial, &fitted.images)?;
    let show = |p: &Path| p.display().to_string();
    let outputs = Outputs {
        evals: show(&paths[0]),
        evecs: show(&paths[1]),
        fa: show(&paths[2]),
        cone_deg: show(&paths[3]),
    };
    Ok(summarize(
        &opts.dwi,
        opts.confidence,
        &gradients,
        &dwi,
        &fitted,
        Some(outputs),
    ))
}

/// A diffusion-weighted acquisition held in memory (the Python package's arrays), for
/// [`fit_arrays`]: what `glyphmarch fit` would read from its files.
#[derive(Clone, Debug)]
pub struct FitArrays {
    /// The 4-D image (x, y, z, volume) ([`volume::Image::from_array`]).
    pub dwi: volume::Image,
    /// One b-value per volume (s/mm²).
    pub bvals: Vec<f64>,
    /// The b-vectors as rows of numbers, as a `.bvec` file holds them: 3 rows of N values (FSL)
    /// or N rows of 3 (see [`GradientTable::from_rows`]).
    pub bvecs: Vec<Vec<f64>>,
    /// A 3-D image on the DWI's grid; voxels where it is 0 (or not finite) are not fitted.
    pub mask: Option<volume::Image>,
    /// Where the noise sd σ of the cones comes from.
    pub sigma: Sigma,
    /// Coverage of each cone, in (0, 1).
    pub confidence: f64,
}

/// What [`fit_arrays`] returns: the four images [`run`] writes, in file order (the first index
/// fastest, then the component), and the summary it prints.
#[derive(Clone, Debug)]
pub struct FitImages {
    /// Spatial size (x, y, z).
    pub dims: [usize; 3],
    /// (x, y, z, 3) eigenvalues, descending (0 where not fitted).
    pub evals: Vec<f32>,
    /// (x, y, z, 3, 3) eigenvectors in columns: `[…, i, j]` is component i of eigenvector j.
    pub evecs: Vec<f32>,
    /// (x, y, z) fractional anisotropy.
    pub fa: Vec<f32>,
    /// (x, y, z) cone half-angles in degrees, or [`CONE_UNDEFINED`] / [`CONE_NOT_FITTED`].
    pub cone_deg: Vec<f32>,
    /// The summary `glyphmarch fit` prints, without `outputs`.
    pub summary: FitSummary,
}

/// `glyphmarch fit` on arrays held in memory: the same checks (in the same order), gradient
/// table, fitter, noise estimate and summary as [`run`], nothing read or written. Errors name
/// the arrays `dwi`, `bvals`, `bvecs` and `mask` where the command names its files.
pub fn fit_arrays(input: FitArrays) -> Result<FitImages> {
    check_numbers(input.sigma, input.confidence)?;
    let (dwi_name, bval, bvec) = (Path::new("dwi"), Path::new("bvals"), Path::new("bvecs"));
    let gradients = Gradients {
        table: GradientTable::from_rows(input.bvals, &input.bvecs, bval, bvec)?,
        bval: bval.to_path_buf(),
        bvec: bvec.to_path_buf(),
        origin: "given",
    };
    let fitter = voxel_fitter(input.sigma, input.confidence, &gradients)?;
    let dwi = check_dwi(dwi_name, input.dwi, &gradients)?;
    let spatial = dwi.spatial_dims();
    let mask = match &input.mask {
        Some(m) => Some(mask_flags(m, spatial, Path::new("mask"))?),
        None => None,
    };
    let fitted = fit_image(fitter, &dwi, mask.as_deref(), input.sigma, dwi_name)?;
    let summary = summarize(dwi_name, input.confidence, &gradients, &dwi, &fitted, None);
    let OutputImages {
        evals,
        evecs,
        fa,
        cone,
        ..
    } = fitted.images;
    Ok(FitImages {
        dims: spatial,
        evals,
        evecs,
        fa,
        cone_deg: cone,
        summary,
    })
}

/// One image fitted: the fitter as used (its signal floor set from the data), the noise
/// estimate and the output images.
struct Fitted {
    fitter: VoxelFitter,
    noise: NoiseEstimate,
    images: OutputImages,
}

/// Fits every voxel of a checked `dwi` (`mask`: one keep flag per voxel), estimates σ as
/// `sigma` asks and lays the results out as images; `dwi_path` names the image in errors.
fn fit_image(
    mut fitter: VoxelFitter,
    dwi: &volume::Image,
    mask: Option<&[bool]>,
    sigma: Sigma,
    dwi_path: &Path,
) -> Result<Fitted> {
    let nvox = dwi.spatial_voxels();
    let nvol = dwi.volumes();
    let in_mask = |v: usize| mask.is_none_or(|m| m[v]);
    fitter.floor = signal_floor(&dwi.data, nvox, nvol, &in_mask);
    let outcomes = fit_all(&fitter, &dwi.data, nvox, nvol, &fitter.b0, &in_mask);
    let noise = estimate_noise(sigma, dwi_path, &outcomes, nvol, fitter.b0.len())?;
    let images = assemble_images(&outcomes, nvox, noise.sigma);
    Ok(Fitted {
        fitter,
        noise,
        images,
    })
}

/// Checks the options that need no file (confidence, σ, the output prefix and its directory)
/// and returns the four output paths: evals, evecs, FA, cone angles.
fn check_options(opts: &FitOptions) -> Result<[PathBuf; 4]> {
    check_numbers(opts.sigma, opts.confidence)?;
    if opts.out_prefix.file_name().is_none() {
        return Err(Error::input(
            &opts.out_prefix,
            "--out-prefix needs a file-name part (e.g. out/subject)",
        ));
    }
    if let Some(dir) = opts
        .out_prefix
        .parent()
        .filter(|d| !d.as_os_str().is_empty())
    {
        if !dir.is_dir() {
            return Err(Error::input(dir, "output directory does not exist"));
        }
    }
    Ok([
        output_path(&opts.out_prefix, "_evals.nii.gz"),
        output_path(&opts.out_prefix, "_evecs.nii.gz"),
        output_path(&opts.out_prefix, "_fa.nii.gz"),
        output_path(&opts.out_prefix, "_cone_deg.nii.gz"),
    ])
}

/// The confidence must lie in (0, 1) and a given σ be finite and > 0.
fn check_numbers(sigma: Sigma, confidence: f64) -> Result<()> {
    if !(confidence > 0.0 && confidence < 1.0) {
        return Err(Error::Usage(format!(
            "--confidence must lie strictly between 0 and 1, got {confidence}"
        )));
    }
    if let Sigma::Given(s) = sigma {
        if !(s.is_finite() && s > 0.0) {
            return Err(Error::Usage(format!(
                "--sigma must be a finite number > 0, got {s}"
            )));
        }
    }
    Ok(())
}

/// The fitter of the acquisition, once the table is known to support the requested σ
/// (`--sigma-from-b0` needs two b = 0 volumes, `b0`) and to determine a tensor.
fn voxel_fitter(sigma: Sigma, confidence: f64, gradients: &Gradients) -> Result<VoxelFitter> {
    let table = &gradients.table;
    let b0 = table.b0_volumes();
    if sigma == Sigma::FromB0 && b0.len() < 2 {
        return Err(Error::input(
            &gradients.bval,
            format!(
                "--sigma-from-b0 needs at least 2 b = 0 volumes (b ≤ {B0_THRESHOLD}); this table \
                 has {}. Give --sigma instead, or leave both out to estimate σ from the fit \
                 residuals",
                b0.len()
            ),
        ));
    }
    VoxelFitter::new(table, confidence).ok_or_else(|| {
        Error::input(
            &gradients.bvec,
            "the gradient table cannot determine a tensor: it needs at least 6 non-coplanar \
             diffusion directions and b = 0 volumes or a second b-value",
        )
    })
}

/// The gradient table and where it came from (the files, or the DWI for its own table).
pub struct Gradients {
    /// The checked table.
    pub table: GradientTable,
    /// The b-value source named in messages and the summary.
    pub bval: PathBuf,
    /// The b-vector source.
    pub bvec: PathBuf,
    /// `given`, `beside the DWI` or `DWI header`.
    pub origin: &'static str,
}

/// The `.bval`/`.bvec` pair dcm2niix and BIDS write beside a DWI: the same name with the image
/// extension replaced.
pub fn tables_beside(dwi: &Path) -> (PathBuf, PathBuf) {
    let name = dwi.to_string_lossy();
    let stem = [
        ".nii.gz", ".nii", ".mif.gz", ".mif", ".mih", ".nrrd", ".nhdr",
    ]
    .iter()
    .find_map(|ext| name.strip_suffix(ext))
    .unwrap_or(&name);
    (
        PathBuf::from(format!("{stem}.bval")),
        PathBuf::from(format!("{stem}.bvec")),
    )
}

/// The gradient table: `--bval`/`--bvec` when given (both); else the DWI's own table (MRtrix
/// `dw_scheme`, NRRD `DWMRI_` keys), which means reading the DWI now (returned, so it is read
/// once); else the `.bval`/`.bvec` beside the DWI (dcm2niix, BIDS). An error names what was
/// looked for.
fn gradient_source(opts: &FitOptions) -> Result<(Gradients, Option<volume::Image>)> {
    if let Some(grad) = &opts.grad {
        if opts.bval.is_some() || opts.bvec.is_some() {
            return Err(Error::Usage(
                "--grad replaces --bval/--bvec: give one or the other".into(),
            ));
        }
        // Scanner directions need the DWI's affine to reach the voxel axes.
        let dwi = volume::read(&opts.dwi)?;
        let rows = volume::in_voxel_axes(
            &GradientTable::read_mrtrix_grad(grad)?,
            &crate::scene::field::header_affine(&dwi.header),
            &opts.dwi,
        )?;
        let gradients = Gradients {
            table: GradientTable::from_header_rows(&rows, grad)?,
            bval: grad.clone(),
            bvec: grad.clone(),
            origin: "given",
        };
        return Ok((gradients, Some(dwi)));
    }
    match (&opts.bval, &opts.bvec) {
        (Some(bval), Some(bvec)) => Ok((
            Gradients {
                table: GradientTable::load(bval, bvec)?,
                bval: bval.clone(),
                bvec: bvec.clone(),
                origin: "given",
            },
            None,
        )),
        (None, None) => {
            let (bval, bvec) = tables_beside(&opts.dwi);
            // A non-NIfTI DWI is read here for its own table, and kept (read once).
            let mut read_dwi = None;
            if crate::volume::Format::of(&opts.dwi) != crate::volume::Format::Nifti {
                let (dwi, rows) = volume::read_with_gradients(&opts.dwi)?;
                if let Some(rows) = rows {
                    let gradients = Gradients {
                        table: GradientTable::from_header_rows(&rows, &opts.dwi)?,
                        bval: opts.dwi.clone(),
                        bvec: opts.dwi.clone(),
                        origin: "DWI header",
                    };
                    return Ok((gradients, Some(dwi)));
                }
                read_dwi = Some(dwi);
            }
            if bval.is_file() && bvec.is_file() {
                return Ok((
                    Gradients {
                        table: GradientTable::load(&bval, &bvec)?,
                        bval,
                        bvec,
                        origin: "beside the DWI",
                    },
                    read_dwi,
                ));
            }
            Err(Error::input(
                &opts.dwi,
                format!(
                    "no gradient table: give --bval and --bvec, or put {} and {} beside the DWI \
                     (an MRtrix or NRRD DWI may carry its own)",
                    bval.display(),
                    bvec.display()
                ),
            ))
        }
        _ => Err(Error::Usage(
            "--bval and --bvec go together (or leave both out to use the DWI's own table or \
             the files beside it)"
                .into(),
        )),
    }
}

/// Checks the diffusion-weighted image (`path` names it): 4-D (x, y, z, volume), one volume
/// per table entry.
fn check_dwi(path: &Path, dwi: volume::Image, gradients: &Gradients) -> Result<volume::Image> {
    if dwi.dims.len() != 4 {
        return Err(Error::input(
            path,
            format!(
                "expected a 4-D image (x, y, z, volume), found shape {:?}",
                dwi.dims
            ),
        ));
    }
    gradients
        .table
        .check_volumes(dwi.volumes(), path, &gradients.bval)?;
    Ok(dwi)
}

/// The mask `m` (named `path` in errors) as one keep flag per voxel (the rule of
/// [`crate::scene::field::mask_keeps`]). It must have the image's spatial shape and one volume.
fn mask_flags(m: &volume::Image, spatial: [usize; 3], path: &Path) -> Result<Vec<bool>> {
    if m.spatial_dims() != spatial || m.volumes() != 1 {
        return Err(Error::input(
            path,
            format!(
                "mask shape {:?} does not match the image's spatial shape {:?}",
                m.dims, spatial
            ),
        ));
    }
    Ok(m.data
        .iter()
        .map(|&v| crate::scene::field::mask_keeps(v as f64))
        .collect())
}

/// The floor signals are raised to before the logarithm. DIPY raises signals to 1e-4; go
/// lower only if the data's own positive values (in the mask) are lower, so a measured positive
/// signal is never changed.
fn signal_floor(data: &[f32], nvox: usize, nvol: usize, in_mask: &dyn Fn(usize) -> bool) -> f64 {
    let min_positive = (0..nvox)
        .filter(|&v| in_mask(v))
        .flat_map(|v| (0..nvol).map(move |t| data[v + t * nvox]))
        .filter(|s| s.is_finite() && *s > 0.0)
        .fold(None, |m: Option<f64>, s| {
            Some(m.map_or(s as f64, |m| m.min(s as f64)))
        });
    dti::signal_floor(min_positive)
}

/// The noise σ the cones use, with both of the data's own estimates (pooled over the fitted
/// voxels) for the summary.
struct NoiseEstimate {
    sigma: f64,
    /// "given", "b0" or "residuals".
    source: &'static str,
    /// σ̂ from the fit residuals: √(Σ rss / Σ (n − 7)); `None` without degrees of freedom.
    residuals: Option<f64>,
    /// σ̂ from the spread of the b = 0 volumes; `None` with fewer than two of them.
    b0: Option<f64>,
}

/// Pools the noise estimates over the fitted voxels and picks σ as `--sigma`,
/// `--sigma-from-b0` or (by default) the residuals ask; an estimate that cannot be made is an
/// error naming the image (`dwi`).
fn estimate_noise(
    sigma: Sigma,
    dwi: &Path,
    outcomes: &[std::result::Result<Compact, Skip>],
    nvol: usize,
    b0_volumes: usize,
) -> Result<NoiseEstimate> {
    let fitted: Vec<&Compact> = outcomes.iter().filter_map(|o| o.as_ref().ok()).collect();
    let dof = nvol.saturating_sub(dti::PARAMS) * fitted.len();
    let sigma_residuals =
        (dof > 0).then(|| (fitted.iter().map(|c| c.rss).sum::<f64>() / dof as f64).sqrt());
    let b0_dof = b0_volumes.saturating_sub(1) * fitted.len();
    let sigma_b0 =
        (b0_dof > 0).then(|| (fitted.iter().map(|c| c.b0_ss).sum::<f64>() / b0_dof as f64).sqrt());
    let (sigma, source) =
        match sigma {
            Sigma::Given(s) => (s, "given"),
            Sigma::FromB0 => match sigma_b0 {
                Some(s) if s > 0.0 && s.is_finite() => (s, "b0"),
                _ => return Err(Error::input(
                    dwi,
                    "--sigma-from-b0: the b = 0 volumes do not vary in any fitted voxel (or no \
                     voxel was fitted), so their spread cannot estimate the noise; give --sigma",
                )),
            },
            Sigma::FromResiduals => match sigma_residuals {
                Some(s) if s.is_finite() => (s, "residuals"),
                _ => {
                    return Err(Error::input(
                        dwi,
                        "cannot estimate σ from the fit residuals (no voxel fitted, or only 7 \
                     volumes); give --sigma",
                    ))
                }
            },
        };
    Ok(NoiseEstimate {
        sigma,
        source,
        residuals: sigma_residuals,
        b0: sigma_b0,
    })
}

/// The four output images (file order: voxel fastest, then component) and the counts the
/// summary reports about them.
struct OutputImages {
    evals: Vec<f32>,
    evecs: Vec<f32>,
    fa: Vec<f32>,
    /// Half-angles in degrees, or [`CONE_UNDEFINED`] / [`CONE_NOT_FITTED`].
    cone: Vec<f32>,
    skipped: SkipCounts,
    fitted: usize,
    /// Fitted voxels whose direction (hence cone) is undefined.
    undefined: usize,
    /// Fitted voxels with an eigenvalue raised to the minimum diffusivity.
    clamped: usize,
    /// Σ FA over the fitted voxels.
    fa_sum: f64,
    /// The defined cone half-angles, in voxel order.
    angles: Vec<f64>,
}

/// Lays the per-voxel outcomes out as images and counts skips, undefined directions and
/// clamped eigenvalues; cone angles follow from each voxel's unit-σ radius and `sigma`.
fn assemble_images(
    outcomes: &[std::result::Result<Compact, Skip>],
    nvox: usize,
    sigma: f64,
) -> OutputImages {
    let mut images = OutputImages {
        evals: vec![0f32; nvox * 3],
        evecs: vec![0f32; nvox * 9],
        fa: vec![0f32; nvox],
        cone: vec![CONE_NOT_FITTED; nvox],
        skipped: SkipCounts::default(),
        fitted: 0,
        undefined: 0,
        clamped: 0,
        fa_sum: 0.0,
        angles: Vec::new(),
    };
    for (v, o) in outcomes.iter().enumerate() {
        match o {
            Err(skip) => match skip {
                Skip::Masked => images.skipped.masked += 1,
                Skip::NonFinite => images.skipped.non_finite += 1,
                Skip::AllZero => images.skipped.all_zero += 1,
                Skip::B0NotPositive => images.skipped.b0_not_positive += 1,
                Skip::FitFailed => images.skipped.fit_failed += 1,
            },
            Ok(c) => {
                images.fitted += 1;
                for k in 0..3 {
                    images.evals[v + k * nvox] = c.evals[k];
                }
                for k in 0..9 {
                    images.evecs[v + k * nvox] = c.evecs[k];
                }
                images.fa[v] = c.fa;
                images.fa_sum += c.fa as f64;
                images.clamped += c.clamped as usize;
                match c.radius {
                    Some(r) => {
                        let a = uncertainty::half_angle_deg(r, sigma);
                        images.cone[v] = a as f32;
                        images.angles.push(a);
                    }
                    None => {
                        images.cone[v] = CONE_UNDEFINED;
                        images.undefined += 1;
                    }
                }
            }
        }
    }
    images
}

/// Writes the four images to `paths` (evals, evecs, FA, cone angles) with the DWI's header.
fn write_images(
    paths: &[PathBuf; 4],
    dwi: &volume::Image,
    [x, y, z]: [usize; 3],
    images: &OutputImages,
) -> Result<()> {
    let h = &dwi.header;
    volume::write_f32(
        &paths[0],
        h,
        &[x, y, z, 3],
        &images.evals,
        "glyphmarch fit: eigenvalues",
    )?;
    volume::write_f32(
        &paths[1],
        h,
        &[x, y, z, 3, 3],
        &images.evecs,
        "glyphmarch fit: eigenvectors in columns",
    )?;
    volume::write_f32(&paths[2], h, &[x, y, z], &images.fa, "glyphmarch fit: FA")?;
    volume::write_f32(
        &paths[3],
        h,
        &[x, y, z],
        &images.cone,
        "glyphmarch fit: e1 cone half-angle (deg); -1 undefined, -2 not fitted",
    )
}

/// The median of the defined cone angles (the mean of the middle two for an even count).
fn median(mut angles: Vec<f64>) -> Option<f64> {
    angles.sort_by(f64::total_cmp);
    match angles.len() {
        0 => None,
        n if n % 2 == 1 => Some(angles[n / 2]),
        n => Some(0.5 * (angles[n / 2 - 1] + angles[n / 2])),
    }
}

/// What the run did, as `glyphmarch fit` prints it (`dwi` names the image).
fn summarize(
    dwi_path: &Path,
    confidence: f64,
    gradients: &Gradients,
    dwi: &volume::Image,
    fitted: &Fitted,
    outputs: Option<Outputs>,
) -> FitSummary {
    let Fitted {
        fitter,
        noise,
        images,
    } = fitted;
    let n_fitted = images.fitted;
    let show = |p: &Path| p.display().to_string();
    let table = &gradients.table;
    FitSummary {
        dwi: show(dwi_path),
        bval: show(&gradients.bval),
        bvec: show(&gradients.bvec),
        gradients: gradients.origin,
        shape: dwi.dims.clone(),
        volumes: table.len(),
        b0_volumes: table.b0_volumes().len(),
        b_max: table.b_max(),
        bvec_layout: table.layout,
        bvecs_renormalised: table.renormalised,
        b0_threshold: B0_THRESHOLD,
        unit_tolerance: UNIT_TOLERANCE,
        voxels: dwi.spatial_voxels(),
        voxels_fitted: n_fitted,
        skipped: images.skipped.clone(),
        direction_undefined: images.undefined,
        eigenvalues_clamped: images.clamped,
        mean_fa: (n_fitted > 0).then(|| images.fa_sum / n_fitted as f64),
        median_cone_deg: median(images.angles.clone()),
        confidence,
        sigma: noise.sigma,
        sigma_source: noise.source,
        sigma_residuals: noise.residuals,
        sigma_b0: noise.b0,
        signal_floor: fitter.floor,
        min_diffusivity: fitter.min_diffusivity,
        cone_flags: ConeFlags {
            direction_undefined: CONE_UNDEFINED,
            not_fitted: CONE_NOT_FITTED,
        },
        outputs,
    }
}

/// Fits every voxel, split into contiguous ranges over the available cores (results do not
/// depend on the split: each voxel is independent).
fn fit_all(
    fitter: &VoxelFitter,
    data: &[f32],
    nvox: usize,
    nvol: usize,
    b0: &[usize],
    in_mask: &(dyn Fn(usize) -> bool + Sync),
) -> Vec<std::result::Result<Compact, Skip>> {
    let one = |v: usize| -> std::result::Result<Compact, Skip> {
        if !in_mask(v) {
            return Err(Skip::Masked);
        }
        let signal: Vec<f64> = (0..nvol).map(|t| data[v + t * nvox] as f64).collect();
        let r = fitter.fit(&signal)?;
        let b0_mean = b0.iter().map(|&i| signal[i]).sum::<f64>() / b0.len().max(1) as f64;
        let b0_ss = b0.iter().map(|&i| (signal[i] - b0_mean).powi(2)).sum();
        let cols = r.evecs.to_cols_array(); // column-major: [e1, e2, e3]
        Ok(Compact {
            evals: r.evals.map(|l| l as f32),
            // File layout (…, i, j) = component i of eigenvector j, i fastest: column-major.
            evecs: cols.map(|c| c as f32),
            fa: r.fa as f32,
            radius: r.radius_unit_sigma,
            clamped: r.clamped,
            rss: r.fit.rss,
            b0_ss,
        })
    };
    let threads = std::thread::available_parallelism()
        .map_or(1, |n| n.get())
        .clamp(1, 16)
        .min(nvox.div_ceil(256).max(1));
    let chunk = nvox.div_ceil(threads);
    std::thread::scope(|s| {
        let handles: Vec<_> = (0..threads)
            .map(|k| {
                let range = (k * chunk)..((k + 1) * chunk).min(nvox);
                let one = &one;
                s.spawn(move || range.map(one).collect::<Vec<_>>())
            })
            .collect();
        handles
            .into_iter()
            .flat_map(|h| h.join().unwrap_or_else(|p| std::panic::resume_unwind(p)))
            .collect()
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// One acquisition fitted from files by [`run`] and from arrays by [`fit_arrays`]: the
    /// same images, bit for bit, and the same summary but for the sources' names.
    #[test]
    fn arrays_fit_as_files_do() {
        let dir =
            std::env::temp_dir().join(format!("glyphmarch-fit-arrays-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let s = std::f64::consts::FRAC_1_SQRT_2;
        let g: [[f64; 3]; 9] = [
            [1.0, 0.0, 0.0],
            [0.0, 1.0, 0.0],
            [0.0, 0.0, 1.0],
            [s, s, 0.0],
            [s, 0.0, s],
            [0.0, s, s],
            [s, -s, 0.0],
            [s, 0.0, -s],
            [0.0, s, -s],
        ];
        let bvals: Vec<f64> = [0.0, 0.0].into_iter().chain([1000.0; 9]).collect();
        let bvecs: Vec<[f64; 3]> = [[0.0; 3], [0.0; 3]].into_iter().chain(g).collect();
        let (nvox, nvol) = (6usize, bvals.len());
        let mut dwi = vec![0f32; nvox * nvol];
        for v in 0..nvox {
            let (sn, cs) = (v as f64 * 0.4).sin_cos();
            let e1 = glam::DVec3::new(cs, sn, 0.0);
            for t in 0..nvol {
                let gv = glam::DVec3::from_array(bvecs[t]);
                let adc = 3e-4 + 1.4e-3 * e1.dot(gv).powi(2) + 1e-4 * gv.z * gv.z;
                // Deterministic "noise", so that σ and the cones are not zero.
                let wobble = 1.0 + 0.02 * ((t * 7 + v * 3) as f64).sin();
                dwi[v + nvox * t] = (300.0 * (-bvals[t] * adc).exp() * wobble) as f32;
            }
        }
        // Voxel 5 outside the mask.
        let mask: Vec<f32> = (0..nvox).map(|v| (v != 5) as u8 as f32).collect();
        let header = volume::NiftiHeader {
            pixdim: [1.0; 8],
            ..Default::default()
        };
        let dwi_path = dir.join("dwi.nii");
        let mask_path = dir.join("mask.nii");
        volume::write_f32(&dwi_path, &header, &[3, 2, 1, nvol], &dwi, "t").unwrap();
        volume::write_f32(&mask_path, &header, &[3, 2, 1], &mask, "t").unwrap();
        let text = |rows: Vec<String>| rows.join("\n") + "\n";
        std::fs::write(
            dir.join("dwi.bval"),
            text(bvals.iter().map(|b| format!("{b:?}")).collect()),
        )
        .unwrap();
        std::fs::write(
            dir.join("dwi.bvec"),
            text(
                (0..3)
                    .map(|a| {
                        bvecs
                            .iter()
                            .map(|g| format!("{:?}", g[a]))
                            .collect::<Vec<_>>()
                            .join(" ")
                    })
                    .collect(),
            ),
        )
        .unwrap();
        let prefix = dir.join("out");
        let summary = run(&FitOptions {
            dwi: dwi_path,
            bval: None,
            bvec: None,
            grad: None,
            mask: Some(mask_path),
            sigma: Sigma::FromB0,
            confidence: 0.9,
            out_prefix: prefix.clone(),
        })
        .unwrap();
        let fitted = fit_arrays(FitArrays {
            dwi: volume::Image::from_array("dwi", &[3, 2, 1, nvol], dwi).unwrap(),
            bvals: bvals.clone(),
            bvecs: bvecs.iter().map(|g| g.to_vec()).collect(),
            mask: Some(volume::Image::from_array("mask", &[3, 2, 1], mask).unwrap()),
            sigma: Sigma::FromB0,
            confidence: 0.9,
        })
        .unwrap();
        for (suffix, data) in [
            ("_evals.nii.gz", &fitted.evals),
            ("_evecs.nii.gz", &fitted.evecs),
            ("_fa.nii.gz", &fitted.fa),
            ("_cone_deg.nii.gz", &fitted.cone_deg),
        ] {
            let written = volume::read(&output_path(&prefix, suffix)).unwrap();
            assert_eq!(&written.data, data, "{suffix}");
        }
        let json = |s: &FitSummary| {
            let mut v: serde_json::Value = serde_json::from_str(&s.to_json()).unwrap();
            for key in ["dwi", "bval", "bvec", "outputs", "gradients", "bvec_layout"] {
                v.as_object_mut().unwrap().remove(key);
            }
            v
        };
        assert_eq!(json(&fitted.summary), json(&summary));
        assert_eq!(fitted.summary.skipped.masked, 1);
        assert_eq!(fitted.summary.voxels_fitted, 5);
        assert!(fitted.summary.outputs.is_none() && !fitted.summary.to_json().contains("outputs"));
        // (N, 3) rows, as given here, and FSL's (3, N) read alike.
        assert_eq!(fitted.summary.bvec_layout, BvecLayout::RowPerVolume);
        assert_eq!(summary.bvec_layout, BvecLayout::ThreeRows);
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn output_paths_append_suffixes() {
        assert_eq!(
            output_path(Path::new("out/sub-01"), "_fa.nii.gz"),
            PathBuf::from("out/sub-01_fa.nii.gz")
        );
    }
}
