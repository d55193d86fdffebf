//! Real tensor data: NIfTI tensor fields (DIPY/FURY evals + evecs, or six-component tensors in
//! DIPY, FSL or MRtrix order) turned into ellipsoid glyphs, with an explicit, counted policy for
//! every kind of voxel that cannot be drawn as it is (README, "Real tensor data").
//!
//! Geometry: voxel (i, j, k) sits at world = A·[i, j, k, 1] (A the image's affine: sform when
//! sform_code > 0, else qform when qform_code > 0, else diag(pixdim)). Eigenvectors are taken in
//! the voxel axes (DIPY/FSL) and turned into world axes by the orthogonal factor of A's linear
//! part, so a rotated or flipped acquisition shows its glyphs rotated or mirrored with it.

use std::fmt;
use std::path::{Path, PathBuf};
use std::str::FromStr;

use glam::{DMat3, DVec3, Vec3};
use nifti::{DataElement, NiftiHeader, NiftiObject, NiftiType, ReaderOptions};
use serde::{Deserialize, Serialize};

use super::cone::Cone;
use super::glyph::Ellipsoid;
use super::tensor::{direction_color, fractional_anisotropy, mean_diffusivity, symmetric_eigen};
use super::MAX_GENERATED_GLYPHS;
use crate::error::{Error, Result};
use crate::volume::{read_volume, Format};

/// Default `background_floor`: a voxel whose largest eigenvalue magnitude is at most this (in
/// the data's units, mm²/s for DIPY/FSL/MRtrix) is background. It covers all-zero voxels and
/// the floor DIPY's fit writes into masked-out voxels (5e-10 at b = 2000).
pub const DEFAULT_BACKGROUND_FLOOR: f64 = 1e-8;
/// Default `isotropic_fa`: below this FA the eigenvectors are noise (the eigenvalues agree to
/// about 1 %), so the glyph is drawn as a sphere; the shape difference would be invisible.
pub const DEFAULT_ISOTROPIC_FA: f64 = 0.01;
/// Default warning colour of `"negative": "highlight"` (magenta: the direction colour
/// |e1|·FA never reaches it, its red and blue are at most 1/√2 together).
pub const DEFAULT_NEGATIVE_COLOR: [f64; 3] = [1.0, 0.0, 1.0];
/// Smallest semi-axis relative to the largest one. Radii must be > 0, and the 32-byte record
/// stores ratios down to 2⁻³² (`glyph::pack_ratio`), so a zero (or clamped) eigenvalue becomes
/// this fraction of the voxel's largest semi-axis: invisible, but a valid glyph.
pub const RADIUS_FLOOR_RATIO: f64 = 2.3283064365386963e-10; // 2⁻³²
/// Eigenvalues in (−tol·max|λ|, 0) are rounding of a zero eigenvalue (a fitted tensor that is
/// exactly singular, then eigen-decomposed), not a negative fit: they are treated as 0.
pub const NEGATIVE_TOLERANCE: f64 = 64.0 * f64::EPSILON;
/// Largest number of values one NIfTI image may hold (16 GiB as f64): a bound that keeps a
/// corrupt header from asking for absurd allocations before the data is even read.
pub const MAX_NIFTI_VALUES: u64 = 1 << 31;
/// Evecs columns may be off unit length / orthogonality by this much (f32 files carry ~1e-7,
/// rounding in other tools more); they are re-orthonormalised. Beyond it a voxel is `invalid`.
pub const EVECS_TOLERANCE: f64 = 1e-2;

// ---------------------------------------------------------------------------------------------
// The scene entry
// ---------------------------------------------------------------------------------------------

/// Six-component tensor layouts.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum TensorOrder {
    /// xx, xy, yy, xz, yz, zz (lower triangle row by row; also the NIfTI symmetric-matrix
    /// intent, 5-D (i, j, k, 1, 6)).
    Dipy,
    /// xx, xy, xz, yy, yz, zz (dtifit --save_tensor).
    Fsl,
    /// xx, yy, zz, xy, xz, yz (dwi2tensor).
    Mrtrix,
}

impl TensorOrder {
    /// The symmetric matrix of six components in this order.
    pub fn matrix(self, c: [f64; 6]) -> DMat3 {
        let [xx, xy, xz, yy, yz, zz] = match self {
            TensorOrder::Dipy => [c[0], c[1], c[3], c[2], c[4], c[5]],
            TensorOrder::Fsl => [c[0], c[1], c[2], c[3], c[4], c[5]],
            TensorOrder::Mrtrix => [c[0], c[3], c[4], c[1], c[5], c[2]],
        };
        DMat3::from_cols(
            DVec3::new(xx, xy, xz),
            DVec3::new(xy, yy, yz),
            DVec3::new(xz, yz, zz),
        )
    }

    /// The six components of a symmetric matrix in this order (inverse of [`Self::matrix`]).
    pub fn components(self, m: DMat3) -> [f64; 6] {
        let (xx, xy, xz, yy, yz, zz) = (
            m.x_axis.x, m.y_axis.x, m.z_axis.x, m.y_axis.y, m.z_axis.y, m.z_axis.z,
        );
        match self {
            TensorOrder::Dipy => [xx, xy, yy, xz, yz, zz],
            TensorOrder::Fsl => [xx, xy, xz, yy, yz, zz],
            TensorOrder::Mrtrix => [xx, yy, zz, xy, xz, yz],
        }
    }
}

/// What to do with a voxel that has a negative eigenvalue.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Deserialize, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum NegativePolicy {
    /// Not drawn (Teem's choice).
    Skip,
    /// Negative eigenvalues set to 0 (FURY/DIPY's clip); a voxel left with no positive
    /// eigenvalue is skipped.
    Clamp,
    /// Eigenvalues replaced by their magnitudes (VTK's mirrored glyph).
    Abs,
    /// Drawn with the magnitudes' shape in the warning colour, so they cannot be mistaken.
    #[default]
    Highlight,
}

/// Which axes the eigenvectors (or tensor components) are expressed in.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Deserialize, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Frame {
    /// The image's voxel axes (DIPY, FSL): turned by the affine's rotation/flip.
    #[default]
    Voxel,
    /// Already world (scanner) axes (MRtrix3 stores directions in scanner space): used as is.
    World,
}

/// A voxel axis: x/y/z are the image's first, second and third index (also i/j/k).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Axis {
    /// The first voxel index, i.
    #[serde(alias = "i")]
    X,
    /// The second voxel index, j.
    #[serde(alias = "j")]
    Y,
    /// The third voxel index, k.
    #[serde(alias = "k")]
    Z,
}

impl Axis {
    /// 0, 1 or 2: the axis's position in (i, j, k).
    pub fn index(self) -> usize {
        self as usize
    }
}

/// One plane of voxels.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct SliceSpec {
    /// The axis the plane is perpendicular to.
    pub axis: Axis,
    /// The voxel index along `axis` (0-based).
    pub index: usize,
}

/// Inclusive voxel index ranges [[x0, x1], [y0, y1], [z0, z1]].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, Serialize)]
#[serde(transparent)]
pub struct Extent(pub [[usize; 2]; 3]);

/// How eigenvalues become semi-axis lengths.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Deserialize, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Normalize {
    /// Each voxel's largest eigenvalue fills the voxel (FURY/DIPY): largest semi-axis =
    /// factor · (smallest voxel spacing) / 2, the others in proportion.
    #[default]
    Max,
    /// Semi-axis = factor · eigenvalue (world units per unit of diffusivity): size shows
    /// diffusivity, comparable across voxels.
    Absolute,
}

/// Glyph size.
#[derive(Debug, Clone, Copy, PartialEq, Default, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct ScaleSpec {
    /// How eigenvalues become semi-axes (default `max`).
    #[serde(default)]
    pub normalize: Normalize,
    /// Default 1 for `max`; required for `absolute`.
    pub factor: Option<f64>,
}

/// The `tensor_field` scene entry (and the same as command-line flags). Missing fields take
/// the defaults of [`TensorFieldSpec::default`].
#[derive(Debug, Clone, PartialEq, Deserialize, Serialize)]
#[serde(default, deny_unknown_fields)]
pub struct TensorFieldSpec {
    /// (X, Y, Z, 3) eigenvalues, with `evecs`.
    pub evals: Option<PathBuf>,
    /// (X, Y, Z, 3, 3) eigenvectors in columns: evecs[i, j, k, :, n] belongs to evals[i, j, k, n].
    pub evecs: Option<PathBuf>,
    /// (X, Y, Z, 6) or (X, Y, Z, 1, 6) tensor components in `order`.
    pub tensor: Option<PathBuf>,
    /// FSL `dtifit` output prefix: `PREFIX_L1..L3` (3-D eigenvalues) and `PREFIX_V1..V3`
    /// ((X, Y, Z, 3) eigenvectors), `.nii.gz` or `.nii`, instead of evals/evecs or tensor.
    pub dtifit: Option<PathBuf>,
    /// Required for a 4-D `tensor`; a 5-D one is the NIfTI symmetric-matrix layout (dipy order).
    pub order: Option<TensorOrder>,
    /// Voxels where the mask is 0 (or not finite) are skipped.
    pub mask: Option<PathBuf>,
    /// Voxels with FA below this are skipped.
    pub fa_threshold: Option<f64>,
    /// Draw only this plane of voxels (not with `extent`).
    pub slice: Option<SliceSpec>,
    /// Draw only this box of voxels (not with `slice`).
    pub extent: Option<Extent>,
    /// Glyph size.
    pub scale: ScaleSpec,
    /// What to do with a voxel that has a negative eigenvalue.
    pub negative: NegativePolicy,
    /// Warning colour of `"negative": "highlight"`, RGB in [0, 1] (default
    /// [`DEFAULT_NEGATIVE_COLOR`]).
    pub negative_color: [f64; 3],
    /// Voxels whose largest |eigenvalue| is at most this are background, not drawn (default
    /// [`DEFAULT_BACKGROUND_FLOOR`]).
    pub background_floor: f64,
    /// Voxels with FA below this are drawn as spheres (0 turns it off).
    pub isotropic_fa: f64,
    /// Colour of those spheres; default: the direction colour (|e1|·FA, near black).
    pub isotropic_color: Option<[f64; 3]>,
    /// Which axes the eigenvectors (or tensor components) are in (default voxel).
    pub frame: Frame,
    /// FURY's clamp of every semi-axis to at least this fraction of the largest (off unless
    /// asked; FURY uses 0.05).
    pub min_ratio: Option<f64>,
    /// Cone half-angles in degrees on the same grid (`glyphmarch fit`'s P_cone_deg.nii.gz): a
    /// cone about e1 for every drawn voxel whose angle is in (0, 90); flag values (−1 undefined
    /// direction, −2 not fitted) and other values draw no cone and are counted.
    pub cones: Option<PathBuf>,
    /// Colour of the cones; default: the glyph's direction colour, brightened.
    pub cone_color: Option<[f64; 3]>,
    /// A scalar 3-D image (FA map, T1, b0) drawn as the slice plane under the glyphs
    /// (needs `slice`); any supported format.
    pub underlay: Option<PathBuf>,
    /// The underlay's window [lo, hi] in its own units; default its 2nd–98th percentile.
    pub underlay_window: Option<[f64; 2]>,
}

impl Default for TensorFieldSpec {
    fn default() -> Self {
        TensorFieldSpec {
            evals: None,
            evecs: None,
            tensor: None,
            dtifit: None,
            order: None,
            mask: None,
            fa_threshold: None,
            slice: None,
            extent: None,
            scale: ScaleSpec::default(),
            negative: NegativePolicy::default(),
            negative_color: DEFAULT_NEGATIVE_COLOR,
            background_floor: DEFAULT_BACKGROUND_FLOOR,
            isotropic_fa: DEFAULT_ISOTROPIC_FA,
            isotropic_color: None,
            frame: Frame::default(),
            min_ratio: None,
            cones: None,
            cone_color: None,
            underlay: None,
            underlay_window: None,
        }
    }
}

// Command-line spellings of the entry's values (`--order fsl`, `--slice z:15`, …).

fn parse_enum<T: for<'de> Deserialize<'de>>(
    s: &str,
    what: &str,
    choices: &str,
) -> Result<T, String> {
    serde_json::from_value(serde_json::Value::String(s.trim().to_ascii_lowercase()))
        .map_err(|_| format!("{what} {s:?}: expected one of {choices}"))
}

impl FromStr for TensorOrder {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        parse_enum(s, "order", "dipy, fsl, mrtrix")
    }
}

impl FromStr for NegativePolicy {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        parse_enum(s, "negative", "skip, clamp, abs, highlight")
    }
}

impl FromStr for Frame {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        parse_enum(s, "frame", "voxel, world")
    }
}

impl FromStr for SliceSpec {
    type Err = String;
    /// `z:15` (or `z=15`).
    fn from_str(s: &str) -> Result<Self, String> {
        let bad = || format!("slice {s:?}: expected AXIS:INDEX, e.g. z:15");
        let (axis, index) = s.split_once([':', '=']).ok_or_else(bad)?;
        Ok(SliceSpec {
            axis: parse_enum(axis, "slice axis", "x, y, z (or i, j, k)")?,
            index: index.trim().parse().map_err(|_| bad())?,
        })
    }
}

impl FromStr for Extent {
    type Err = String;
    /// `x0:x1,y0:y1,z0:z1`, inclusive.
    fn from_str(s: &str) -> Result<Self, String> {
        let bad = || format!("extent {s:?}: expected X0:X1,Y0:Y1,Z0:Z1 (inclusive voxel indices)");
        let parts: Vec<&str> = s.split(',').collect();
        if parts.len() != 3 {
            return Err(bad());
        }
        let mut e = [[0usize; 2]; 3];
        for (slot, p) in e.iter_mut().zip(parts) {
            let (a, b) = p.split_once(':').ok_or_else(bad)?;
            *slot = [
                a.trim().parse().map_err(|_| bad())?,
                b.trim().parse().map_err(|_| bad())?,
            ];
        }
        Ok(Extent(e))
    }
}

impl FromStr for ScaleSpec {
    type Err = String;
    /// `max`, `max:0.8`, `absolute:1000`.
    fn from_str(s: &str) -> Result<Self, String> {
        let (mode, factor) = match s.split_once(':') {
            Some((m, f)) => (
                m,
                Some(
                    f.trim()
                        .parse::<f64>()
                        .map_err(|_| format!("scale {s:?}: bad factor"))?,
                ),
            ),
            None => (s, None),
        };
        Ok(ScaleSpec {
            normalize: parse_enum(mode, "scale", "max[:FACTOR], absolute:FACTOR")?,
            factor,
        })
    }
}

impl fmt::Display for TensorOrder {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            TensorOrder::Dipy => "dipy",
            TensorOrder::Fsl => "fsl",
            TensorOrder::Mrtrix => "mrtrix",
        })
    }
}

// ---------------------------------------------------------------------------------------------
// NIfTI images
// ---------------------------------------------------------------------------------------------

/// Where an image's voxel-to-world transform came from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum AffineSource {
    /// sform_code > 0: the srow_x/y/z rows.
    Sform,
    /// qform_code > 0 (and no sform): quaternion, pixdim and offset.
    Qform,
    /// Neither code set: NIfTI's "method 1", diag(pixdim) with no offset.
    Pixdim,
    /// An MRtrix image's `transform` and `vox`.
    Mrtrix,
    /// A NRRD image's `space directions` and `space origin` (turned into RAS).
    Nrrd,
    /// Given with arrays held in memory ([`Volume::from_array`]: the Python package), or the
    /// identity when none was given.
    Array,
}

/// world = linear · [i, j, k] + offset.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Affine {
    /// Columns: the world step of one voxel along i, j and k.
    pub linear: DMat3,
    /// World position of voxel (0, 0, 0).
    pub offset: DVec3,
    /// Which header fields it came from.
    pub source: AffineSource,
}

impl Affine {
    /// The identity: voxel indices are world coordinates (arrays given without an affine).
    pub const IDENTITY: Affine = Affine {
        linear: DMat3::IDENTITY,
        offset: DVec3::ZERO,
        source: AffineSource::Array,
    };

    /// A voxel-to-world transform written as a row-major 4×4 matrix (nibabel's and DIPY's
    /// `affine`), for arrays held in memory: every entry finite, the last row [0, 0, 0, 1], the
    /// 3×3 part invertible. `Err` says which of these fails.
    pub fn from_rows(rows: [[f64; 4]; 4]) -> std::result::Result<Affine, String> {
        for (r, row) in rows.iter().enumerate() {
            if let Some(c) = row.iter().position(|x| !x.is_finite()) {
                return Err(format!(
                    "entry [{r}, {c}] is {}; every entry must be finite",
                    row[c]
                ));
            }
        }
        if rows[3] != [0.0, 0.0, 0.0, 1.0] {
            return Err(format!(
                "the last row is {:?}; a voxel-to-world transform's is [0, 0, 0, 1]",
                rows[3]
            ));
        }
        let col = |c: usize| DVec3::new(rows[0][c], rows[1][c], rows[2][c]);
        let affine = Affine {
            linear: DMat3::from_cols(col(0), col(1), col(2)),
            offset: col(3),
            source: AffineSource::Array,
        };
        let det = affine.linear.determinant();
        if !(det.is_finite() && det != 0.0) {
            return Err(format!(
                "{rows:?} is singular (the determinant of its 3×3 part is {det})"
            ));
        }
        Ok(affine)
    }

    /// World position of voxel index `ijk` (fractional indices allowed).
    pub fn apply(&self, ijk: DVec3) -> DVec3 {
        self.linear * ijk + self.offset
    }

    /// Row-major 4×4 (the NIfTI/nibabel way of writing it).
    pub fn rows(&self) -> [[f64; 4]; 4] {
        let m = self.linear;
        let o = self.offset;
        [
            [m.x_axis.x, m.y_axis.x, m.z_axis.x, o.x],
            [m.x_axis.y, m.y_axis.y, m.z_axis.y, o.y],
            [m.x_axis.z, m.y_axis.z, m.z_axis.z, o.z],
            [0.0, 0.0, 0.0, 1.0],
        ]
    }

    /// Distance between neighbouring voxel centres along each voxel axis.
    pub fn spacing(&self) -> DVec3 {
        DVec3::new(
            self.linear.x_axis.length(),
            self.linear.y_axis.length(),
            self.linear.z_axis.length(),
        )
    }

    /// The orthogonal factor Q of the polar decomposition linear = Q·S (S symmetric positive
    /// definite): the affine's rotation, including a flip when det < 0. It is what turns
    /// voxel-axis directions into world directions; voxel sizes (S) must not stretch a tensor,
    /// whose eigenvalues are physical (mm²/s), not per-voxel. Equals linear·diag(1/spacing)
    /// whenever the voxel axes are orthogonal (no shear), the usual case.
    pub fn rotation(&self) -> Option<DMat3> {
        let a = self.linear;
        let (s2, v) = symmetric_eigen(a.transpose() * a)?;
        if s2[2] <= 0.0 || s2[2] <= s2[0] * 1e-24 {
            return None;
        }
        let inv_sqrt = DMat3::from_diagonal(DVec3::from_array(s2.map(|x| 1.0 / x.sqrt())));
        let q = a * (v * inv_sqrt * v.transpose());
        // One Newton step of the polar iteration Q ← (Q + Q⁻ᵀ)/2 polishes rounding.
        let q = (q + q.inverse().transpose()) * 0.5;
        q.is_finite().then_some(q)
    }
}

/// One NIfTI image, its data as f64 after scl_slope/scl_inter, in the file's (Fortran) order:
/// the first index varies fastest.
#[derive(Debug, Clone)]
pub struct Volume {
    /// The file it was read from (names it in errors).
    pub path: PathBuf,
    /// Sizes along the image's dimensions (trailing 1s removed beyond the third).
    pub dims: Vec<usize>,
    /// Every value, first index fastest, after scl_slope/scl_inter.
    pub data: Vec<f64>,
    /// Voxel-to-world transform from the header.
    pub affine: Affine,
    /// The header's intent_code (1005: symmetric matrix).
    pub intent_code: i16,
}

impl Volume {
    /// An image held in memory instead of read from a file (the Python package's numpy arrays):
    /// `data` in the files' order, the first index fastest, with sizes `dims` — trailing 1s
    /// beyond the third dropped, as the readers drop them, so the same shape checks and messages
    /// apply. `name` stands for the file in messages and reports. `affine`: `None` is the
    /// identity (voxel indices are world coordinates).
    pub fn from_array(
        name: impl Into<PathBuf>,
        dims: &[usize],
        data: Vec<f64>,
        affine: Option<Affine>,
    ) -> Result<Volume> {
        let path = name.into();
        if dims.is_empty() || dims.contains(&0) {
            return Err(Error::input(
                &path,
                format!("shape {} holds no voxels", shape(dims)),
            ));
        }
        let values = dims
            .iter()
            .try_fold(1u64, |acc, &d| acc.checked_mul(d as u64))
            .filter(|&v| v <= MAX_NIFTI_VALUES)
            .ok_or_else(|| {
                Error::input(
                    &path,
                    format!(
                        "shape {} holds more than {MAX_NIFTI_VALUES} values",
                        shape(dims)
                    ),
                )
            })?;
        if values != data.len() as u64 {
            return Err(Error::input(
                &path,
                format!("{} values do not fill shape {}", data.len(), shape(dims)),
            ));
        }
        let mut dims = dims.to_vec();
        while dims.len() > 3 && dims.last() == Some(&1) {
            dims.pop();
        }
        Ok(Volume {
            path,
            dims,
            data,
            affine: affine.unwrap_or(Affine::IDENTITY),
            intent_code: 0,
        })
    }
}

fn nifti_err(path: &Path, e: nifti::NiftiError) -> Error {
    use nifti::NiftiError as N;
    let message = match e {
        N::InvalidFormat => "not a NIfTI-1 file (no \"n+1\"/\"ni1\" magic; NIfTI-2 and other \
                             formats are not supported)"
            .to_string(),
        N::Io(io) if io.kind() == std::io::ErrorKind::UnexpectedEof => {
            "truncated: the file ends before its header and data do".to_string()
        }
        N::IncompatibleLength(got, expected) => {
            format!("truncated: {got} bytes of voxel data where the header promises {expected}")
        }
        N::Io(io) => format!("cannot read: {io}"),
        other => format!("cannot read NIfTI: {other}"),
    };
    Error::input(path, message)
}

/// The voxel-to-world transform NIfTI prescribes: sform if sform_code > 0, else qform if
/// qform_code > 0, else diag(pixdim).
pub fn header_affine(h: &NiftiHeader) -> Affine {
    let f = |x: f32| x as f64;
    if h.sform_code > 0 {
        let r = [h.srow_x, h.srow_y, h.srow_z];
        return Affine {
            linear: DMat3::from_cols(
                DVec3::new(f(r[0][0]), f(r[1][0]), f(r[2][0])),
                DVec3::new(f(r[0][1]), f(r[1][1]), f(r[2][1])),
                DVec3::new(f(r[0][2]), f(r[1][2]), f(r[2][2])),
            ),
            offset: DVec3::new(f(r[0][3]), f(r[1][3]), f(r[2][3])),
            source: AffineSource::Sform,
        };
    }
    let pix = |k: usize| {
        let p = f(h.pixdim[k]);
        if p.is_finite() && p > 0.0 {
            p
        } else {
            1.0
        }
    };
    let zooms = DVec3::new(pix(1), pix(2), pix(3));
    if h.qform_code > 0 {
        // NIfTI-1 quaternion: a = sqrt(1 − b² − c² − d²), qfac = pixdim[0] (−1 flips k). As
        // in niftilib's nifti_quatern_to_mat44, a ≈ 0 (1 − |bcd|² < 1e-7, what f32 storage of a
        // 180° turn gives) means a = 0 with (b, c, d) renormalised, not a = √(rounding).
        let (mut b, mut c, mut d) = (f(h.quatern_b), f(h.quatern_c), f(h.quatern_d));
        let w2 = 1.0 - (b * b + c * c + d * d);
        let a = if w2 < 1e-7 {
            let n = (b * b + c * c + d * d).sqrt();
            if n > 0.0 {
                (b, c, d) = (b / n, c / n, d / n);
            }
            0.0
        } else {
            w2.sqrt()
        };
        let r = DMat3::from_cols(
            DVec3::new(
                a * a + b * b - c * c - d * d,
                2.0 * (b * c + a * d),
                2.0 * (b * d - a * c),
            ),
            DVec3::new(
                2.0 * (b * c - a * d),
                a * a + c * c - b * b - d * d,
                2.0 * (c * d + a * b),
            ),
            DVec3::new(
                2.0 * (b * d + a * c),
                2.0 * (c * d - a * b),
                a * a + d * d - c * c - b * b,
            ),
        );
        let qfac = if h.pixdim[0] < 0.0 { -1.0 } else { 1.0 };
        return Affine {
            linear: r * DMat3::from_diagonal(zooms * DVec3::new(1.0, 1.0, qfac)),
            offset: DVec3::new(f(h.quatern_x), f(h.quatern_y), f(h.quatern_z)),
            source: AffineSource::Qform,
        };
    }
    Affine {
        linear: DMat3::from_diagonal(zooms),
        offset: DVec3::ZERO,
        source: AffineSource::Pixdim,
    }
}

fn decode<T: DataElement>(
    raw: Vec<u8>,
    e: nifti::Endianness,
    to_f64: impl Fn(T) -> f64,
) -> std::result::Result<Vec<f64>, nifti::NiftiError> {
    Ok(T::from_raw_vec(raw, e)?.into_iter().map(to_f64).collect())
}

/// The one mask rule, for `render` and `fit` alike: a voxel is kept where the mask is finite
/// and not zero (NaN and ±∞ mask it out, as zero does).
pub fn mask_keeps(value: f64) -> bool {
    value.is_finite() && value != 0.0
}

/// The `.img` (or `.img.gz`) holding the voxels of an Analyze-style `.hdr` pair, as the NIfTI
/// reader looks for it; `None` for a single-file `.nii(.gz)`.
fn nifti_image_file(path: &Path) -> Option<PathBuf> {
    let name = path.to_string_lossy();
    let stem = name
        .strip_suffix(".hdr.gz")
        .or_else(|| name.strip_suffix(".hdr"))?;
    let img = PathBuf::from(format!("{stem}.img"));
    let img_gz = PathBuf::from(format!("{stem}.img.gz"));
    Some(if !img.exists() && img_gz.exists() {
        img_gz
    } else {
        img
    })
}

/// Reads a .nii, .nii.gz or .hdr/.img(.gz) image: f32, f64 or integer data, scaled by
/// scl_slope/scl_inter when scl_slope is finite and non-zero (the NIfTI rule).
pub fn read_nifti(path: &Path) -> Result<Volume> {
    let err = |m: String| Error::input(path, m);
    if !path.is_file() {
        return Err(err("file not found".into()));
    }
    // gzip read to its trailer (CRC-32 and length) first: the reader below stops early. The
    // lengths then bound what the header may claim, before the reader allocates for it.
    let len = crate::files::gzip::checked_len(path)?;
    if len < 348 {
        return Err(err(format!(
            "truncated or not a NIfTI-1 image: {len} bytes, less than the 348 of a NIfTI-1 \
             header"
        )));
    }
    let header = NiftiHeader::from_file(path).map_err(|e| nifti_err(path, e))?;
    if header.sizeof_hdr != 348 {
        return Err(err(format!(
            "header size {} is not NIfTI-1's 348",
            header.sizeof_hdr
        )));
    }
    let ndim = header.dim[0] as usize;
    if !(1..=7).contains(&ndim) {
        return Err(err(format!(
            "dim[0] = {} must be 1..7",
            header.dim[0] as i16
        )));
    }
    let raw_dims = &header.dim[1..=ndim];
    if let Some(k) = raw_dims.iter().position(|&d| d == 0 || d > i16::MAX as u16) {
        return Err(err(format!(
            "dim[{}] = {} is not a positive size",
            k + 1,
            raw_dims[k] as i16
        )));
    }
    let datatype = header
        .data_type()
        .map_err(|_| err(format!("unknown datatype code {}", header.datatype)))?;
    let supported = matches!(
        datatype,
        NiftiType::Uint8
            | NiftiType::Int8
            | NiftiType::Int16
            | NiftiType::Uint16
            | NiftiType::Int32
            | NiftiType::Uint32
            | NiftiType::Int64
            | NiftiType::Uint64
            | NiftiType::Float32
            | NiftiType::Float64
    );
    if !supported {
        return Err(err(format!(
            "datatype {datatype:?} is not supported (use float32, float64 or an integer type)"
        )));
    }
    let elem = datatype.size_of();
    if header.bitpix as i64 != 8 * elem as i64 {
        return Err(err(format!(
            "bitpix {} does not match datatype {datatype:?} ({} bits)",
            header.bitpix,
            8 * elem
        )));
    }
    // Sizes multiply in u64 with overflow checks, before anything is allocated.
    let values = raw_dims
        .iter()
        .try_fold(1u64, |acc, &d| acc.checked_mul(d as u64))
        .filter(|&v| v <= MAX_NIFTI_VALUES)
        .ok_or_else(|| {
            err(format!(
                "dimensions {raw_dims:?} hold more than {MAX_NIFTI_VALUES} values (corrupt header?)"
            ))
        })?;
    if header.magic == *nifti::header::MAGIC_CODE_NIP1
        && (!header.vox_offset.is_finite() || header.vox_offset < 352.0)
    {
        return Err(err(format!(
            "vox_offset {} is before the end of the header",
            header.vox_offset
        )));
    }

    // The voxels must be there before the reader reserves memory for them: a header that
    // claims gigabytes in a small file is truncated, not an allocation.
    let nbytes = values * elem as u64;
    let data_at = header.vox_offset.max(0.0) as u64;
    let (data_file, data_len) = match nifti_image_file(path) {
        None => (path.to_path_buf(), len),
        Some(img) => {
            let l = crate::files::gzip::checked_len(&img)?;
            (img, l)
        }
    };
    if data_len < data_at.saturating_add(nbytes) {
        return Err(Error::input(
            &data_file,
            format!(
                "truncated: {} bytes of voxel data where the header promises {nbytes} \
                 (dimensions {raw_dims:?}, {datatype:?})",
                data_len.saturating_sub(data_at)
            ),
        ));
    }
    let obj = ReaderOptions::new()
        .read_file(path)
        .map_err(|e| nifti_err(path, e))?;
    // The reader takes the data right after the extensions; a vox_offset beyond them (padding
    // without extensions) would silently shift every value, so refuse it.
    if header.magic == *nifti::header::MAGIC_CODE_NIP1 {
        let data_at = 352 + obj.extensions().bytes_on_disk();
        if header.vox_offset as usize != data_at {
            return Err(err(format!(
                "vox_offset {} leaves a gap after the header and extensions (data would start at \
                 {data_at}); re-save the image (e.g. with nibabel)",
                header.vox_offset
            )));
        }
    }
    let raw = obj.into_volume().into_raw_data();
    if raw.len() as u64 != values * elem as u64 {
        return Err(err(format!(
            "truncated: {} bytes of voxel data, expected {}",
            raw.len(),
            values * elem as u64
        )));
    }
    let e = header.endianness;
    let ne = |x| nifti_err(path, x);
    let mut data = match datatype {
        NiftiType::Uint8 => decode::<u8>(raw, e, f64::from),
        NiftiType::Int8 => decode::<i8>(raw, e, f64::from),
        NiftiType::Int16 => decode::<i16>(raw, e, f64::from),
        NiftiType::Uint16 => decode::<u16>(raw, e, f64::from),
        NiftiType::Int32 => decode::<i32>(raw, e, f64::from),
        NiftiType::Uint32 => decode::<u32>(raw, e, f64::from),
        NiftiType::Int64 => decode::<i64>(raw, e, |x| x as f64),
        NiftiType::Uint64 => decode::<u64>(raw, e, |x| x as f64),
        NiftiType::Float32 => decode::<f32>(raw, e, f64::from),
        _ => decode::<f64>(raw, e, |x| x),
    }
    .map_err(ne)?;
    let slope = header.scl_slope as f64;
    let inter = if header.scl_inter.is_finite() {
        header.scl_inter as f64
    } else {
        0.0
    };
    if slope.is_finite() && slope != 0.0 && (slope != 1.0 || inter != 0.0) {
        for v in &mut data {
            *v = *v * slope + inter;
        }
    }
    let mut dims: Vec<usize> = raw_dims.iter().map(|&d| d as usize).collect();
    while dims.len() > 3 && dims.last() == Some(&1) {
        dims.pop();
    }
    let affine = header_affine(&header);
    if !affine.linear.is_finite()
        || !affine.offset.is_finite()
        || affine.linear.determinant() == 0.0
    {
        return Err(err(format!(
            "the {:?} affine {:?} is not invertible",
            affine.source,
            affine.rows()
        )));
    }
    Ok(Volume {
        path: path.to_path_buf(),
        dims,
        data,
        affine,
        intent_code: header.intent_code,
    })
}

fn shape(dims: &[usize]) -> String {
    let d: Vec<String> = dims.iter().map(|d| d.to_string()).collect();
    format!("({})", d.join(", "))
}

// ---------------------------------------------------------------------------------------------
// Counts
// ---------------------------------------------------------------------------------------------

/// Voxels not drawn, by reason. Each selected voxel is counted once, in the first reason that
/// applies, in this order: masked, nonfinite, background, invalid, negative, fa_threshold.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize)]
pub struct SkipCounts {
    /// Largest |eigenvalue| at most `background_floor`.
    pub background: usize,
    /// A NaN or ±∞ in the voxel's data.
    pub nonfinite: usize,
    /// A negative eigenvalue under `skip` (or nothing positive left under `clamp`).
    pub negative: usize,
    /// Zero or not finite in the mask.
    pub masked: usize,
    /// FA below `fa_threshold`.
    pub fa_threshold: usize,
    /// evals/evecs input whose eigenvectors are not orthonormal (beyond [`EVECS_TOLERANCE`]).
    pub invalid: usize,
}

/// Drawn voxels a policy changed.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize)]
pub struct AdjustCounts {
    /// Negative eigenvalues clamped, mirrored or highlighted (by `negative`).
    pub negative: usize,
    /// Drawn as spheres (FA < `isotropic_fa`).
    pub isotropic: usize,
    /// A semi-axis raised to the radius floor (a zero eigenvalue) or to `min_ratio`.
    pub radius_floor: usize,
    /// Cones drawn (with a `cones` image).
    pub cones: usize,
    /// Drawn voxels without a cone: angle flagged undefined, not fitted, or outside (0, 90).
    pub cones_undefined: usize,
}

/// Running mean / min / max.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Summary {
    /// Number of values added.
    pub count: usize,
    /// Their sum.
    pub sum: f64,
    /// Smallest value (+∞ when empty).
    pub min: f64,
    /// Largest value (−∞ when empty).
    pub max: f64,
}

impl Default for Summary {
    fn default() -> Self {
        Summary {
            count: 0,
            sum: 0.0,
            min: f64::INFINITY,
            max: f64::NEG_INFINITY,
        }
    }
}

impl Summary {
    /// Adds one value.
    pub fn add(&mut self, x: f64) {
        self.count += 1;
        self.sum += x;
        self.min = self.min.min(x);
        self.max = self.max.max(x);
    }

    /// Adds every value of `o`.
    pub fn merge(&mut self, o: &Summary) {
        self.count += o.count;
        self.sum += o.sum;
        self.min = self.min.min(o.min);
        self.max = self.max.max(o.max);
    }

    /// The mean; `None` when empty.
    pub fn mean(&self) -> Option<f64> {
        (self.count > 0).then(|| self.sum / self.count as f64)
    }
}

/// What one (or several merged) tensor fields drew and skipped.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct FieldStats {
    /// Voxels inside the slice/extent (all voxels without one).
    pub selected: usize,
    /// Voxels drawn as glyphs.
    pub drawn: usize,
    /// Selected voxels not drawn, by reason.
    pub skipped: SkipCounts,
    /// Drawn voxels a policy changed.
    pub adjusted: AdjustCounts,
    /// Over the drawn glyphs, from the eigenvalues as drawn (after the negative policy).
    pub fa: Summary,
    /// Mean diffusivity over the drawn glyphs, in the data's units.
    pub md: Summary,
}

impl FieldStats {
    /// Adds `o`'s counts and summaries (a scene's fields together).
    pub fn merge(&mut self, o: &FieldStats) {
        self.selected += o.selected;
        self.drawn += o.drawn;
        let (s, t) = (&mut self.skipped, &o.skipped);
        s.background += t.background;
        s.nonfinite += t.nonfinite;
        s.negative += t.negative;
        s.masked += t.masked;
        s.fa_threshold += t.fa_threshold;
        s.invalid += t.invalid;
        let (a, b) = (&mut self.adjusted, &o.adjusted);
        a.negative += b.negative;
        a.isotropic += b.isotropic;
        a.radius_floor += b.radius_floor;
        a.cones += b.cones;
        a.cones_undefined += b.cones_undefined;
        self.fa.merge(&o.fa);
        self.md.merge(&o.md);
    }
}

/// One loaded tensor field: where it came from and what was drawn.
#[derive(Debug, Clone)]
pub struct FieldReport {
    /// "glyphs[2]" in a scene, or "command line".
    pub what: String,
    /// The images read: tensor data (evals and evecs, or tensor), then mask and cone angles.
    pub files: Vec<PathBuf>,
    /// Spatial size (X, Y, Z).
    pub dims: [usize; 3],
    /// Voxel-to-world transform of the tensor data.
    pub affine: Affine,
    /// What was drawn, skipped and adjusted.
    pub stats: FieldStats,
    /// Doubts about the data worth telling the user (a tensor order that looks wrong).
    pub warnings: Vec<String>,
    /// The slice's underlay, resampled, when the entry has one.
    pub underlay: Option<super::underlay::UnderlayImage>,
}

// ---------------------------------------------------------------------------------------------
// Voxels to glyphs
// ---------------------------------------------------------------------------------------------

/// The tensor data of an entry, with the frame its directions are in (the entry's `frame`, or
/// world where the file format defines it: MRtrix and NRRD tensors).
enum Source {
    Eigen {
        evals: Volume,
        evecs: Volume,
        frame: Frame,
    },
    Tensor {
        tensor: Volume,
        order: TensorOrder,
        frame: Frame,
    },
}

/// Raw eigen-data of one voxel, in the data's frame.
enum VoxelData {
    NonFinite,
    Eigen([f64; 3], [DVec3; 3]),
}

impl Source {
    fn primary(&self) -> &Volume {
        match self {
            Source::Eigen { evals, .. } => evals,
            Source::Tensor { tensor, .. } => tensor,
        }
    }

    fn frame(&self) -> Frame {
        match self {
            Source::Eigen { frame, .. } | Source::Tensor { frame, .. } => *frame,
        }
    }

    /// Voxel `v` (linear index over X·Y·Z, Fortran order), `n` = X·Y·Z.
    fn voxel(&self, v: usize, n: usize) -> VoxelData {
        match self {
            Source::Eigen { evals, evecs, .. } => {
                let l = [0, 1, 2].map(|c| evals.data[v + n * c]);
                // evecs[i, j, k, a, b]: component a of eigenvector b.
                let e = [0, 1, 2].map(|b| {
                    DVec3::new(
                        evecs.data[v + n * (3 * b)],
                        evecs.data[v + n * (1 + 3 * b)],
                        evecs.data[v + n * (2 + 3 * b)],
                    )
                });
                if l.iter().all(|x| x.is_finite()) && e.iter().all(|x| x.is_finite()) {
                    VoxelData::Eigen(l, e)
                } else {
                    VoxelData::NonFinite
                }
            }
            Source::Tensor { tensor, order, .. } => {
                let c = [0, 1, 2, 3, 4, 5].map(|c| tensor.data[v + n * c]);
                match symmetric_eigen(order.matrix(c)) {
                    Some((l, m)) => VoxelData::Eigen(l, [m.x_axis, m.y_axis, m.z_axis]),
                    None => VoxelData::NonFinite,
                }
            }
        }
    }
}

/// Re-orthonormalises eigenvectors (f32 storage, other tools' rounding), e1 exact first;
/// `None` when they are further than [`EVECS_TOLERANCE`] from orthonormal.
fn orthonormal(e: [DVec3; 3]) -> Option<[DVec3; 3]> {
    for v in &e {
        if (v.length() - 1.0).abs() > EVECS_TOLERANCE {
            return None;
        }
    }
    for (a, b) in [(0, 1), (0, 2), (1, 2)] {
        if e[a].dot(e[b]).abs() > EVECS_TOLERANCE {
            return None;
        }
    }
    let a0 = e[0].normalize();
    let a1 = (e[1] - a0 * a0.dot(e[1])).normalize();
    // e3 by the cross product keeps the set orthonormal; its sign does not matter to a glyph.
    let a2 = a0.cross(a1);
    Some([a0, a1, a2])
}

/// Sorts eigenpairs by value, largest first, carrying the vectors along.
fn sorted(l: [f64; 3], e: [DVec3; 3]) -> ([f64; 3], [DVec3; 3]) {
    let mut o = [0usize, 1, 2];
    o.sort_by(|&a, &b| l[b].total_cmp(&l[a]));
    (o.map(|k| l[k]), o.map(|k| e[k]))
}

fn rgb(c: [f64; 3], what: &str) -> Result<Vec3> {
    if c.iter().all(|x| (0.0..=1.0).contains(x)) {
        Ok(DVec3::from_array(c).as_vec3())
    } else {
        Err(Error::Scene(format!(
            "{what} {c:?} must be three numbers in [0, 1]"
        )))
    }
}

/// Selected index range along each voxel axis, inclusive.
fn selection(spec: &TensorFieldSpec, dims: [usize; 3], what: &str) -> Result<[[usize; 2]; 3]> {
    let mut r = [[0, dims[0] - 1], [0, dims[1] - 1], [0, dims[2] - 1]];
    let names = ["x", "y", "z"];
    match (spec.slice, spec.extent) {
        (Some(_), Some(_)) => {
            return Err(Error::Scene(format!(
                "{what}: give slice or extent, not both"
            )))
        }
        (Some(s), None) => {
            let a = s.axis.index();
            if s.index >= dims[a] {
                return Err(Error::Scene(format!(
                    "{what}: slice index {} is outside axis {} (0..={})",
                    s.index,
                    names[a],
                    dims[a] - 1
                )));
            }
            r[a] = [s.index, s.index];
        }
        (None, Some(Extent(e))) => {
            for a in 0..3 {
                let [lo, hi] = e[a];
                if lo > hi || hi >= dims[a] {
                    return Err(Error::Scene(format!(
                        "{what}: extent {:?} along {} must satisfy lo <= hi <= {}",
                        e[a],
                        names[a],
                        dims[a] - 1
                    )));
                }
            }
            r = e;
        }
        (None, None) => {}
    }
    Ok(r)
}

/// Why the per-voxel policy does not draw a voxel (counted in [`Skipped`]; masked and
/// non-finite voxels are decided before it).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Skip {
    Background,
    Invalid,
    Negative,
    FaThreshold,
}

/// What the per-voxel policy makes of a voxel it draws: eigenvalues (sorted, after the
/// negative-eigenvalue policy), their eigenvectors (voxel frame), FA, and whether negative
/// eigenvalues were adjusted.
#[derive(Debug, Clone, Copy, PartialEq)]
struct VoxelShape {
    l: [f64; 3],
    e: [DVec3; 3],
    fa: f64,
    negative: bool,
}

/// The per-voxel policy (README, "Hard voxels: policies and counts"), as a pure function of one
/// voxel's eigen-decomposition: background floor, orthonormal eigenvectors, sorting, rounding
/// of zero eigenvalues, the negative-eigenvalue policy, the FA threshold — in that order.
fn voxel_shape(
    l: [f64; 3],
    e: [DVec3; 3],
    spec: &TensorFieldSpec,
) -> std::result::Result<VoxelShape, Skip> {
    let biggest = l.iter().fold(0.0f64, |m, x| m.max(x.abs()));
    if biggest <= spec.background_floor {
        return Err(Skip::Background);
    }
    let e = orthonormal(e).ok_or(Skip::Invalid)?;
    let (mut l, mut e) = sorted(l, e);
    // Rounding of an exactly zero eigenvalue is zero, not a negative fit.
    for x in &mut l {
        if *x < 0.0 && *x > -NEGATIVE_TOLERANCE * biggest {
            *x = 0.0;
        }
    }
    let negative = l[2] < 0.0;
    if negative {
        match spec.negative {
            NegativePolicy::Skip => return Err(Skip::Negative),
            NegativePolicy::Clamp => {
                l = l.map(|x| x.max(0.0));
                if l[0] <= 0.0 {
                    return Err(Skip::Negative);
                }
            }
            NegativePolicy::Abs | NegativePolicy::Highlight => {
                (l, e) = sorted(l.map(f64::abs), e);
            }
        }
    }
    let fa = fractional_anisotropy(l);
    if spec.fa_threshold.is_some_and(|t| fa < t) {
        return Err(Skip::FaThreshold);
    }
    Ok(VoxelShape { l, e, fa, negative })
}

/// Loads a tensor field and turns its selected voxels into glyphs (x fastest, then y, z).
/// Relative paths resolve against `base_dir`. `what` names the entry in errors.
///
/// The steps, in the order their errors can occur: the entry's numbers and colours
/// (`validate_options`), the images (`read_volumes`), then [`field_glyphs`]: the cone colour,
/// the selection and the voxel-to-world geometry (`placement`), the per-voxel loop
/// (`voxel_glyphs`), the underlay, the report (`field_report`).
pub fn load(
    spec: &TensorFieldSpec,
    base_dir: &Path,
    what: &str,
) -> Result<(Vec<Ellipsoid>, Vec<Cone>, FieldReport)> {
    let options = validate_options(spec, what)?;
    let volumes = read_volumes(spec, base_dir, what)?;
    field_glyphs(spec, &options, volumes, what, |placement| {
        read_underlay(spec, base_dir, placement, what)
    })
}

/// The tensor data of a field held in memory: what the entry's `evals`/`evecs` or `tensor`
/// files would hold, as [`Volume`]s ([`Volume::from_array`]).
#[derive(Debug, Clone)]
pub enum TensorArrays {
    /// (X, Y, Z, 3) eigenvalues and (X, Y, Z, 3, 3) eigenvectors in columns
    /// (`evecs[i, j, k, :, n]` belongs to `evals[i, j, k, n]`, DIPY's layout).
    Eigen {
        /// The eigenvalues.
        evals: Volume,
        /// The eigenvectors.
        evecs: Volume,
    },
    /// (X, Y, Z, 6) components in the entry's `order`, or (X, Y, Z, 1, 6) in DIPY's order
    /// unless told otherwise: a NIfTI tensor image's rules.
    Tensor {
        /// The components.
        tensor: Volume,
    },
}

/// A tensor field held in memory (the Python package): the images a `tensor_field` entry's
/// files would give, for [`load_arrays`].
#[derive(Debug, Clone)]
pub struct FieldArrays {
    /// The tensor data.
    pub data: TensorArrays,
    /// A 3-D mask on the same grid (0 or not finite: skipped).
    pub mask: Option<Volume>,
    /// Cone half-angles in degrees on the same grid (`fit`'s `cone_deg`).
    pub cones: Option<Volume>,
    /// A scalar 3-D image drawn under the slice (needs the entry's `slice`).
    pub underlay: Option<Volume>,
}

/// [`load`] for a field held in memory: the same checks of the entry and of each image's shape,
/// the same placement, per-voxel policy and report, with `arrays` in place of the files (so
/// `spec` must name none). `what` names the field in errors.
pub fn load_arrays(
    spec: &TensorFieldSpec,
    arrays: FieldArrays,
    what: &str,
) -> Result<(Vec<Ellipsoid>, Vec<Cone>, FieldReport)> {
    let options = validate_options(spec, what)?;
    let files = [
        &spec.evals,
        &spec.evecs,
        &spec.tensor,
        &spec.dtifit,
        &spec.mask,
        &spec.cones,
        &spec.underlay,
    ];
    if let Some(file) = files.into_iter().flatten().next() {
        return Err(Error::Scene(format!(
            "{what}: the field is given as arrays; the entry must not name files too ({})",
            file.display()
        )));
    }
    let FieldArrays {
        data,
        mask,
        cones,
        underlay,
    } = arrays;
    let source = match data {
        TensorArrays::Eigen { evals, evecs } => eigen_source(spec, evals, evecs, what)?,
        TensorArrays::Tensor { tensor } => nifti_like_tensor(spec, tensor)?,
    };
    let mask = mask.map(|m| check_mask(m, source.primary())).transpose()?;
    let cone_angles = cones
        .map(|c| check_cone_angles(c, source.primary()))
        .transpose()?;
    let volumes = FieldVolumes {
        source,
        extra_files: Vec::new(),
        mask,
        cone_angles,
    };
    field_glyphs(spec, &options, volumes, what, |placement| {
        let Some(slice) = underlay_slice(spec, underlay.is_some(), what)? else {
            return Ok(None);
        };
        let Some(volume) = underlay else {
            return Ok(None);
        };
        let image = resample_underlay(spec, placement, slice, &volume)?;
        Ok(Some((volume.path, image)))
    })
}

/// What [`load`] and [`load_arrays`] share once the images are in memory: the cone colour,
/// the selection and geometry (`placement`), the per-voxel loop (`voxel_glyphs`), the
/// underlay (`underlay`, resampled onto the placement's slice) and the report.
fn field_glyphs(
    spec: &TensorFieldSpec,
    options: &FieldOptions,
    volumes: FieldVolumes,
    what: &str,
    underlay: impl FnOnce(&Placement) -> Result<Option<(PathBuf, super::underlay::UnderlayImage)>>,
) -> Result<(Vec<Ellipsoid>, Vec<Cone>, FieldReport)> {
    let cone_color = spec
        .cone_color
        .map(|c| rgb(c, &format!("{what}: cone_color")))
        .transpose()?;
    let placement = placement(spec, &volumes.source, what)?;
    let (glyphs, cones, stats) =
        voxel_glyphs(spec, options, &volumes, &placement, cone_color, what)?;
    let underlay = underlay(&placement)?;
    let mut report = field_report(what, volumes, &placement, stats);
    if let Some((path, image)) = underlay {
        report.files.push(path);
        report.underlay = Some(image);
    }
    Ok((glyphs, cones, report))
}

/// The slice an underlay is drawn on, once the entry is known to have one (`given`); an
/// underlay window without an underlay, or an underlay without a slice, is an error.
fn underlay_slice(spec: &TensorFieldSpec, given: bool, what: &str) -> Result<Option<SliceSpec>> {
    if !given {
        if spec.underlay_window.is_some() {
            return Err(Error::Scene(format!(
                "{what}: underlay_window without an underlay"
            )));
        }
        return Ok(None);
    }
    match spec.slice {
        Some(slice) => Ok(Some(slice)),
        None => Err(Error::Scene(format!(
            "{what}: an underlay is drawn on the slice's plane: give slice too"
        ))),
    }
}

/// The entry's underlay file, resampled onto its slice ([`super::underlay::resample`]).
fn read_underlay(
    spec: &TensorFieldSpec,
    base_dir: &Path,
    placement: &Placement,
    what: &str,
) -> Result<Option<(PathBuf, super::underlay::UnderlayImage)>> {
    let Some(slice) = underlay_slice(spec, spec.underlay.is_some(), what)? else {
        return Ok(None);
    };
    let Some(path) = &spec.underlay else {
        return Ok(None);
    };
    let path = if path.is_absolute() {
        path.clone()
    } else {
        base_dir.join(path)
    };
    let volume = read_volume(&path)?;
    let image = resample_underlay(spec, placement, slice, &volume)?;
    Ok(Some((path, image)))
}

/// `volume` resampled onto the plane of `slice` with the entry's window.
fn resample_underlay(
    spec: &TensorFieldSpec,
    placement: &Placement,
    slice: SliceSpec,
    volume: &Volume,
) -> Result<super::underlay::UnderlayImage> {
    super::underlay::resample(
        &placement.affine,
        placement.dims,
        slice.axis.index(),
        slice.index,
        volume,
        spec.underlay_window,
    )
}

/// An entry's numbers and colours as the per-voxel loop uses them, checked.
struct FieldOptions {
    /// `negative_color`, for `"negative": "highlight"`.
    negative_color: Vec3,
    /// `isotropic_color`; `None`: the direction colour.
    isotropic_color: Option<Vec3>,
    /// The scale factor: 1 for `max` without one; required for `absolute`.
    factor: f64,
}

/// Checks the entry's numbers and colours (all but `cone_color`, which is checked after the
/// images are read). Numbers first, so a typo fails before megabytes are read.
fn validate_options(spec: &TensorFieldSpec, what: &str) -> Result<FieldOptions> {
    let scene_err = |m: String| Error::Scene(format!("{what}: {m}"));
    if !(spec.background_floor.is_finite() && spec.background_floor >= 0.0) {
        return Err(scene_err(format!(
            "background_floor {} must be finite and >= 0",
            spec.background_floor
        )));
    }
    if !(spec.isotropic_fa.is_finite() && (0.0..=1.0).contains(&spec.isotropic_fa)) {
        return Err(scene_err(format!(
            "isotropic_fa {} must be in [0, 1]",
            spec.isotropic_fa
        )));
    }
    if let Some(t) = spec.fa_threshold {
        if !(t.is_finite() && (0.0..=1.0).contains(&t)) {
            return Err(scene_err(format!("fa_threshold {t} must be in [0, 1]")));
        }
    }
    if let Some(r) = spec.min_ratio {
        if !(r.is_finite() && r > 0.0 && r <= 1.0) {
            return Err(scene_err(format!("min_ratio {r} must be in (0, 1]")));
        }
    }
    let negative_color = rgb(spec.negative_color, &format!("{what}: negative_color"))?;
    let isotropic_color = spec
        .isotropic_color
        .map(|c| rgb(c, &format!("{what}: isotropic_color")))
        .transpose()?;
    let factor = match (spec.scale.normalize, spec.scale.factor) {
        (Normalize::Max, f) => f.unwrap_or(1.0),
        (Normalize::Absolute, Some(f)) => f,
        (Normalize::Absolute, None) => return Err(scene_err(
            "scale \"absolute\" needs a factor (world units per unit of diffusivity, e.g. 1000 \
                 for mm²/s data on a mm grid)"
                .into(),
        )),
    };
    if !(factor.is_finite() && factor > 0.0) {
        return Err(scene_err(format!(
            "scale factor {factor} must be finite and > 0"
        )));
    }
    Ok(FieldOptions {
        negative_color,
        isotropic_color,
        factor,
    })
}

/// The images of one entry: the tensor data, and the mask and cone angles on its grid.
struct FieldVolumes {
    source: Source,
    /// Further tensor-data files the report names (dtifit's L2, L3, V2, V3).
    extra_files: Vec<PathBuf>,
    mask: Option<Volume>,
    cone_angles: Option<Volume>,
}

/// Reads the tensor data, then the mask, then the cone angles, each image checked for its
/// shape as soon as it is read. Relative paths resolve against `base_dir`.
fn read_volumes(spec: &TensorFieldSpec, base_dir: &Path, what: &str) -> Result<FieldVolumes> {
    let resolve = |p: &PathBuf| {
        if p.is_absolute() {
            p.clone()
        } else {
            base_dir.join(p)
        }
    };
    let mut extra_files = Vec::new();
    let (source, confidence) = match (&spec.evals, &spec.evecs, &spec.tensor, &spec.dtifit) {
        (Some(l), Some(e), None, None) => (
            read_eigen_source(spec, &resolve(l), &resolve(e), what)?,
            None,
        ),
        (None, None, Some(t), None) => read_tensor_source(spec, &resolve(t))?,
        (None, None, None, Some(prefix)) => {
            let (source, files) = read_dtifit_source(spec, &resolve(prefix), what)?;
            extra_files = files;
            (source, None)
        }
        _ => {
            return Err(Error::Scene(format!(
                "{what}: give either evals and evecs, or tensor (with order), or dtifit (a prefix)"
            )))
        }
    };
    let mask = spec
        .mask
        .as_ref()
        .map(|m| check_mask(read_volume(&resolve(m))?, source.primary()))
        .transpose()?;
    let mask = match (mask, confidence) {
        (m, None) => m,
        (None, c) => c,
        // Both: a voxel is kept where both keep it.
        (Some(mut m), Some(c)) => {
            for (v, keep) in m.data.iter_mut().zip(&c.data) {
                *v = (mask_keeps(*v) && mask_keeps(*keep)) as u8 as f64;
            }
            Some(m)
        }
    };
    let cone_angles = spec
        .cones
        .as_ref()
        .map(|c| check_cone_angles(read_volume(&resolve(c))?, source.primary()))
        .transpose()?;
    Ok(FieldVolumes {
        source,
        extra_files,
        mask,
        cone_angles,
    })
}

/// A mask must be 3-D on the grid of the tensor data (`primary`).
fn check_mask(mask: Volume, primary: &Volume) -> Result<Volume> {
    if mask.dims.len() != 3 || mask.dims[..] != primary.dims[..3] {
        return Err(Error::input(
            &mask.path,
            format!(
                "mask must be 3-D {} like the tensor data ({}); this image is {}",
                shape(&primary.dims[..3]),
                primary.path.display(),
                shape(&mask.dims)
            ),
        ));
    }
    Ok(mask)
}

/// Cone angles must be 3-D on the grid of the tensor data (`primary`).
fn check_cone_angles(cones: Volume, primary: &Volume) -> Result<Volume> {
    if cones.dims.len() != 3 || cones.dims[..] != primary.dims[..3] {
        return Err(Error::input(
            &cones.path,
            format!(
                "cone angles must be 3-D {} like the tensor data; this image is {}",
                shape(&primary.dims[..3]),
                shape(&cones.dims)
            ),
        ));
    }
    Ok(cones)
}

/// Reads an evals/evecs pair: (X, Y, Z, 3) eigenvalues and (X, Y, Z, 3, 3) eigenvectors on
/// the same grid (`order` belongs to a tensor image and is refused here).
fn read_eigen_source(
    spec: &TensorFieldSpec,
    evals: &Path,
    evecs: &Path,
    what: &str,
) -> Result<Source> {
    refuse_order(spec, what)?;
    eigen_source(spec, read_volume(evals)?, read_volume(evecs)?, what)
}

/// `order` belongs to a tensor image: an error beside evals/evecs.
fn refuse_order(spec: &TensorFieldSpec, what: &str) -> Result<()> {
    match spec.order {
        Some(_) => Err(Error::Scene(format!(
            "{what}: order applies to tensor, not to evals/evecs"
        ))),
        None => Ok(()),
    }
}

/// An evals/evecs pair checked: (X, Y, Z, 3) eigenvalues and (X, Y, Z, 3, 3) eigenvectors on
/// the same grid, the eigenvectors' frame decided by their format.
fn eigen_source(
    spec: &TensorFieldSpec,
    evals: Volume,
    evecs: Volume,
    what: &str,
) -> Result<Source> {
    refuse_order(spec, what)?;
    if evals.dims.len() != 4 || evals.dims[3] != 3 {
        return Err(Error::input(
            &evals.path,
            format!(
                "evals must be 4-D (X, Y, Z, 3); this image is {}{}",
                shape(&evals.dims),
                hint_2d(&evals)
            ),
        ));
    }
    if evecs.dims.len() != 5 || evecs.dims[3] != 3 || evecs.dims[4] != 3 {
        return Err(Error::input(
            &evecs.path,
            format!(
                "evecs must be 5-D (X, Y, Z, 3, 3), eigenvectors in columns; this image \
                 is {}{}",
                shape(&evecs.dims),
                hint_2d(&evecs)
            ),
        ));
    }
    if evals.dims[..3] != evecs.dims[..3] {
        return Err(Error::input(
            &evecs.path,
            format!(
                "evecs grid {} does not match evals {} ({})",
                shape(&evecs.dims[..3]),
                shape(&evals.dims[..3]),
                evals.path.display()
            ),
        ));
    }
    // MRtrix stores directions in scanner (world) coordinates, whatever the entry says.
    let frame = match Format::of(&evecs.path) {
        Format::Mrtrix => Frame::World,
        _ => spec.frame,
    };
    Ok(Source::Eigen {
        evals,
        evecs,
        frame,
    })
}

/// `PREFIX_NAME.nii.gz`, else `PREFIX_NAME.nii`: what `dtifit` writes (FSLOUTPUTTYPE).
fn dtifit_file(prefix: &Path, name: &str) -> Result<PathBuf> {
    let base = prefix.to_string_lossy();
    let candidates = [
        format!("{base}_{name}.nii.gz"),
        format!("{base}_{name}.nii"),
    ];
    candidates
        .iter()
        .map(PathBuf::from)
        .find(|p| p.is_file())
        .ok_or_else(|| {
            Error::input(
                prefix,
                format!(
                    "dtifit prefix: neither {} nor {} exists",
                    candidates[0], candidates[1]
                ),
            )
        })
}

/// FSL `dtifit` outputs: eigenvalues `PREFIX_L1..L3` (3-D each) and eigenvectors
/// `PREFIX_V1..V3` ((X, Y, Z, 3) each), assembled as an evals/evecs pair. FSL keeps vectors in
/// its radiological voxel convention — the first voxel axis flipped when the image's affine
/// has a positive determinant — so that flip is undone here (FSLeyes shows them the same way).
/// Returns the pair and the four files it does not name itself (L2, L3, V2, V3) for the report.
fn read_dtifit_source(
    spec: &TensorFieldSpec,
    prefix: &Path,
    what: &str,
) -> Result<(Source, Vec<PathBuf>)> {
    if spec.order.is_some() {
        return Err(Error::Scene(format!(
            "{what}: order applies to tensor, not to dtifit"
        )));
    }
    let read = |name: &str| read_nifti(&dtifit_file(prefix, name)?);
    let l = [read("L1")?, read("L2")?, read("L3")?];
    let v = [read("V1")?, read("V2")?, read("V3")?];
    let dims = l[0].dims.clone();
    if dims.len() != 3 {
        return Err(Error::input(
            &l[0].path,
            format!(
                "a dtifit eigenvalue image is 3-D; this one is {}",
                shape(&dims)
            ),
        ));
    }
    for image in l.iter().skip(1) {
        if image.dims != dims {
            return Err(Error::input(
                &image.path,
                format!(
                    "grid {} does not match L1's {}",
                    shape(&image.dims),
                    shape(&dims)
                ),
            ));
        }
    }
    for image in &v {
        if image.dims.len() != 4 || image.dims[..3] != dims[..] || image.dims[3] != 3 {
            return Err(Error::input(
                &image.path,
                format!(
                    "a dtifit eigenvector image is (X, Y, Z, 3) on L1's grid {}; this one is {}",
                    shape(&dims),
                    shape(&image.dims)
                ),
            ));
        }
    }
    let n = dims.iter().product::<usize>();
    let mut evals = l[0].clone();
    evals.dims = vec![dims[0], dims[1], dims[2], 3];
    evals.data = l
        .iter()
        .flat_map(|image| image.data.iter().copied())
        .collect();
    // evecs[i, j, k, a, b] (component a of eigenvector b) is V(b+1)[i, j, k, a]: the three
    // images one after the other.
    let mut evecs = v[0].clone();
    evecs.dims = vec![dims[0], dims[1], dims[2], 3, 3];
    evecs.data = v
        .iter()
        .flat_map(|image| image.data.iter().copied())
        .collect();
    if evecs.affine.linear.determinant() > 0.0 {
        for b in 0..3 {
            for x in &mut evecs.data[3 * n * b..3 * n * b + n] {
                *x = -*x;
            }
        }
    }
    let others = [&l[1], &l[2], &v[1], &v[2]].map(|image| image.path.clone());
    let source = Source::Eigen {
        evals,
        evecs,
        frame: Frame::Voxel,
    };
    Ok((source, others.to_vec()))
}

/// Reads a six-component tensor image, with the confidence mask of a Teem NRRD tensor. By
/// format: NIfTI 4-D (X, Y, Z, 6) in the entry's `order`, or the 5-D symmetric-matrix layout
/// (X, Y, Z, 1, 6), DIPY's order unless told otherwise; MRtrix (X, Y, Z, 6) in MRtrix order
/// and scanner coordinates; NRRD tensors (kind `3D-symmetric-matrix` or Teem's masked one) in
/// their measurement frame, turned into world coordinates by the reader. An `order` that
/// contradicts the format is refused.
fn read_tensor_source(spec: &TensorFieldSpec, path: &Path) -> Result<(Source, Option<Volume>)> {
    let fixed = |tensor: Volume, order: TensorOrder, confidence| {
        if let Some(asked) = spec.order.filter(|&o| o != order) {
            return Err(Error::input(
                &tensor.path,
                format!(
                    "the file format fixes the component order ({order}); the entry's \"order\": \
                     {asked} contradicts it (leave \"order\" out)"
                ),
            ));
        }
        check_components(&tensor, order)?;
        let source = Source::Tensor {
            tensor,
            order,
            frame: Frame::World,
        };
        Ok((source, confidence))
    };
    match Format::of(path) {
        Format::Mrtrix => {
            let tensor = crate::volume::mrtrix::read_mrtrix(path)?.volume;
            fixed(tensor, TensorOrder::Mrtrix, None)
        }
        Format::Nrrd => {
            let image = crate::volume::nrrd::read_nrrd(path)?;
            match image.world_tensors() {
                Some((tensor, confidence)) => fixed(tensor, TensorOrder::Fsl, confidence),
                // Another kind (a plain list of 6): like a NIfTI 4-D tensor, `order` needed.
                None => Ok((nifti_like_tensor(spec, image.volume)?, None)),
            }
        }
        Format::Nifti => Ok((nifti_like_tensor(spec, read_nifti(path)?)?, None)),
    }
}

/// A tensor image laid out as NIfTI ones are: 4-D (X, Y, Z, 6) in the entry's `order`, or 5-D
/// (X, Y, Z, 1, 6), DIPY's order unless told otherwise, kept as (X, Y, Z, 6).
fn nifti_like_tensor(spec: &TensorFieldSpec, tensor: Volume) -> Result<Source> {
    let d = &tensor.dims;
    let five_d = d.len() == 5 && d[3] == 1;
    if !(d.len() == 4 || five_d) {
        return Err(Error::input(
            &tensor.path,
            format!(
                "tensor must be 4-D (X, Y, Z, 6) or 5-D (X, Y, Z, 1, 6); this image is {}{}",
                shape(d),
                hint_2d(&tensor)
            ),
        ));
    }
    let order = match (spec.order, five_d) {
        (Some(o), _) => o,
        // NIfTI's symmetric-matrix layout is the lower triangle row by row: DIPY's.
        (None, true) => TensorOrder::Dipy,
        (None, false) => {
            return Err(Error::input(
                &tensor.path,
                "a 4-D tensor image needs \"order\": dipy (xx, xy, yy, xz, yz, zz), fsl \
                 (xx, xy, xz, yy, yz, zz) or mrtrix (xx, yy, zz, xy, xz, yz)",
            ))
        }
    };
    let mut tensor = tensor;
    if five_d {
        // (X, Y, Z, 1, 6) → (X, Y, Z, 6): the same values in the same order.
        let d = &tensor.dims;
        tensor.dims = vec![d[0], d[1], d[2], d[4]];
    }
    check_components(&tensor, order)?;
    Ok(Source::Tensor {
        tensor,
        order,
        frame: spec.frame,
    })
}

/// Six components per voxel along the fourth (last) axis, as `order` needs.
fn check_components(tensor: &Volume, order: TensorOrder) -> Result<()> {
    let d = &tensor.dims;
    if d.len() == 4 && d[3] == 6 {
        return Ok(());
    }
    Err(Error::input(
        &tensor.path,
        format!(
            "{} components per voxel ({}); order {order} needs 6",
            d.get(3).copied().unwrap_or(1),
            shape(d)
        ),
    ))
}

/// Which voxels are drawn and where: the selection and the voxel-to-world geometry.
struct Placement {
    /// Spatial size (X, Y, Z) of the data.
    dims: [usize; 3],
    /// Selected index range along each voxel axis, inclusive.
    range: [[usize; 2]; 3],
    /// Number of voxels in `range`.
    selected: usize,
    affine: Affine,
    /// Turns voxel-frame directions into world directions (identity for `frame: world`).
    rotation: DMat3,
    /// Half the smallest voxel spacing: normalised glyphs fill the voxel along its shortest
    /// side, so neighbours never overlap.
    half_voxel: f64,
}

/// The selection (slice or extent, at most [`MAX_GENERATED_GLYPHS`] voxels) and the geometry
/// of the primary image (evals or tensor).
fn placement(spec: &TensorFieldSpec, source: &Source, what: &str) -> Result<Placement> {
    let primary = source.primary();
    let dims = [primary.dims[0], primary.dims[1], primary.dims[2]];
    let range = selection(spec, dims, what)?;
    let selected = (0..3)
        .map(|a| range[a][1] - range[a][0] + 1)
        .product::<usize>();
    if selected > MAX_GENERATED_GLYPHS {
        return Err(Error::Scene(format!(
            "{what}: {selected} voxels selected, more than {MAX_GENERATED_GLYPHS}; choose a \
             slice or extent"
        )));
    }
    let affine = primary.affine;
    let rotation = match source.frame() {
        Frame::Voxel => affine.rotation().ok_or_else(|| {
            Error::input(
                &primary.path,
                "the affine is singular (no rotation can be taken from it)",
            )
        })?,
        Frame::World => DMat3::IDENTITY,
    };
    Ok(Placement {
        dims,
        range,
        selected,
        affine,
        rotation,
        half_voxel: 0.5 * affine.spacing().min_element(),
    })
}

/// The per-voxel loop: every selected voxel (x fastest, then y, z) either counted under the
/// first reason it is not drawn, or drawn as a glyph (and, with cone angles, a cone).
fn voxel_glyphs(
    spec: &TensorFieldSpec,
    options: &FieldOptions,
    volumes: &FieldVolumes,
    placement: &Placement,
    cone_color: Option<Vec3>,
    what: &str,
) -> Result<(Vec<Ellipsoid>, Vec<Cone>, FieldStats)> {
    let dims = placement.dims;
    let n = dims[0] * dims[1] * dims[2];
    let mut stats = FieldStats {
        selected: placement.selected,
        ..Default::default()
    };
    let mut glyphs = Vec::with_capacity(placement.selected);
    let mut cones = Vec::new();
    let [x, y, z] = placement.range;
    for k in z[0]..=z[1] {
        for j in y[0]..=y[1] {
            for i in x[0]..=x[1] {
                let v = i + dims[0] * (j + dims[1] * k);
                let Some(shape) = drawable_shape(spec, volumes, v, n, &mut stats.skipped) else {
                    continue;
                };
                let glyph = voxel_glyph(
                    spec,
                    options,
                    placement,
                    [i, j, k],
                    &shape,
                    &mut stats.adjusted,
                )?;
                // Valid by construction; checked anyway so a bug surfaces as an error naming the
                // voxel (the message is only formatted on failure).
                glyph.validate(what).map_err(|e| match e {
                    Error::Scene(m) => Error::Scene(format!("{m} (voxel ({i}, {j}, {k}))")),
                    other => other,
                })?;
                if let Some(angles) = &volumes.cone_angles {
                    match voxel_cone(&glyph, angles.data[v], cone_color) {
                        Some(cone) => {
                            cones.push(cone);
                            stats.adjusted.cones += 1;
                        }
                        None => stats.adjusted.cones_undefined += 1,
                    }
                }
                glyphs.push(glyph);
                stats.drawn += 1;
                stats.fa.add(shape.fa);
                stats.md.add(mean_diffusivity(shape.l));
            }
        }
    }
    Ok((glyphs, cones, stats))
}

/// Voxel `v`'s shape when it is drawn; otherwise `None`, with the first reason that applies
/// counted in `skipped`: masked, non-finite, then the per-voxel policy's ([`voxel_shape`]).
fn drawable_shape(
    spec: &TensorFieldSpec,
    volumes: &FieldVolumes,
    v: usize,
    n: usize,
    skipped: &mut SkipCounts,
) -> Option<VoxelShape> {
    if let Some(m) = &volumes.mask {
        if !mask_keeps(m.data[v]) {
            skipped.masked += 1;
            return None;
        }
    }
    let (l, e) = match volumes.source.voxel(v, n) {
        VoxelData::NonFinite => {
            skipped.nonfinite += 1;
            return None;
        }
        VoxelData::Eigen(l, e) => (l, e),
    };
    match voxel_shape(l, e, spec) {
        Ok(shape) => Some(shape),
        Err(skip) => {
            match skip {
                Skip::Background => skipped.background += 1,
                Skip::Invalid => skipped.invalid += 1,
                Skip::Negative => skipped.negative += 1,
                Skip::FaThreshold => skipped.fa_threshold += 1,
            }
            None
        }
    }
}

/// The glyph of a drawn voxel (i, j, k): centre from the affine, axes turned into world axes,
/// radii from the scale (spheres below `isotropic_fa`, semi-axes raised to the radius floor),
/// colour from the negative/isotropic policies or the direction; what it adjusted is counted
/// in `adjusted`.
fn voxel_glyph(
    spec: &TensorFieldSpec,
    options: &FieldOptions,
    placement: &Placement,
    [i, j, k]: [usize; 3],
    shape: &VoxelShape,
    adjusted: &mut AdjustCounts,
) -> Result<Ellipsoid> {
    let &VoxelShape { l, e, fa, negative } = shape;
    let mut color = None;
    if negative {
        adjusted.negative += 1;
        if spec.negative == NegativePolicy::Highlight {
            color = Some(options.negative_color);
        }
    }
    let world_axes = e.map(|a| (placement.rotation * a).normalize());
    let center = placement
        .affine
        .apply(DVec3::new(i as f64, j as f64, k as f64));
    let r1 = match spec.scale.normalize {
        Normalize::Max => options.factor * placement.half_voxel,
        Normalize::Absolute => options.factor * l[0],
    };
    let isotropic = fa < spec.isotropic_fa;
    let (axes, radii) = if isotropic {
        adjusted.isotropic += 1;
        if color.is_none() {
            color = options.isotropic_color;
        }
        ([DVec3::X, DVec3::Y, DVec3::Z], DVec3::splat(r1))
    } else {
        let floor = r1 * spec.min_ratio.unwrap_or(0.0).max(RADIUS_FLOOR_RATIO);
        let raw = [r1, r1 * l[1] / l[0], r1 * l[2] / l[0]];
        if raw.iter().any(|&r| r < floor) {
            adjusted.radius_floor += 1;
        }
        (world_axes, DVec3::from_array(raw.map(|r| r.max(floor))))
    };
    Ok(Ellipsoid {
        center,
        axes,
        radii,
        color: color.unwrap_or_else(|| direction_color(world_axes[0], fa)),
    })
}

/// The uncertainty cone about a glyph's e1 for a half-angle of `deg` degrees; `None` for flag
/// values (−1 undefined, −2 not fitted) and anything else outside (0, 90). Default colour:
/// the glyph's direction colour at full saturation, brightened.
fn voxel_cone(glyph: &Ellipsoid, deg: f64, cone_color: Option<Vec3>) -> Option<Cone> {
    if !(deg.is_finite() && deg > 0.0 && deg < 90.0) {
        return None;
    }
    let e1 = glyph.axes[0];
    let color = cone_color
        .unwrap_or_else(|| (direction_color(e1, 1.0) * 0.6 + Vec3::splat(0.4)).min(Vec3::ONE));
    Some(Cone {
        center: glyph.center,
        axes: [e1, glyph.axes[1], glyph.axes[2]],
        half_angle_deg: deg,
        half_size: glyph.radii.max_element(),
        color,
    })
}

/// What was loaded: the files read (tensor data, mask, cone angles), the grid and the counts.
fn field_report(
    what: &str,
    volumes: FieldVolumes,
    placement: &Placement,
    stats: FieldStats,
) -> FieldReport {
    let mut files = match &volumes.source {
        Source::Eigen { evals, evecs, .. } => vec![evals.path.clone(), evecs.path.clone()],
        Source::Tensor { tensor, .. } => vec![tensor.path.clone()],
    };
    files.extend(volumes.extra_files);
    if let Some(m) = volumes.mask {
        files.push(m.path);
    }
    if let Some(c) = volumes.cone_angles {
        files.push(c.path);
    }
    let warnings = match &volumes.source {
        Source::Tensor { tensor, order, .. } => order_warning(tensor, *order)
            .map(|w| format!("{what}: {}: {w}", tensor.path.display()))
            .into_iter()
            .collect(),
        Source::Eigen { .. } => Vec::new(),
    };
    FieldReport {
        what: what.to_string(),
        files,
        dims: placement.dims,
        affine: placement.affine,
        stats,
        warnings,
        underlay: None,
    }
}

/// Share of a tensor image's data voxels whose diagonal has a negative entry, above which the
/// component order (or the data) is doubted: a diffusion tensor's diagonal holds diffusivities,
/// positive in practically every voxel of real data, while off-diagonal terms are negative
/// about half the time.
pub const NEGATIVE_DIAGONAL_WARNING: f64 = 0.2;

/// A warning when many voxels of `tensor` (X, Y, Z, 6) have a negative diagonal entry in
/// `order`: it names the share, and the orders under which the diagonal would be positive. Data
/// voxels: finite, not all zero; fewer than 10 give no verdict.
fn order_warning(tensor: &Volume, order: TensorOrder) -> Option<String> {
    let n = tensor.dims[..3].iter().product::<usize>();
    let orders = [TensorOrder::Dipy, TensorOrder::Fsl, TensorOrder::Mrtrix];
    let mut negative = [0usize; 3];
    let mut voxels = 0usize;
    for v in 0..n {
        let c = [0, 1, 2, 3, 4, 5].map(|k| tensor.data[v + n * k]);
        if !c.iter().all(|x| x.is_finite()) || c.iter().all(|&x| x == 0.0) {
            continue;
        }
        voxels += 1;
        for (count, o) in negative.iter_mut().zip(orders) {
            let m = o.matrix(c);
            if m.x_axis.x < 0.0 || m.y_axis.y < 0.0 || m.z_axis.z < 0.0 {
                *count += 1;
            }
        }
    }
    if voxels < 10 {
        return None;
    }
    let share = |o: TensorOrder| {
        let i = orders.iter().position(|&x| x == o).unwrap_or(0);
        negative[i] as f64 / voxels as f64
    };
    let here = share(order);
    if here <= NEGATIVE_DIAGONAL_WARNING {
        return None;
    }
    let better: Vec<String> = orders
        .iter()
        .filter(|&&o| o != order && share(o) <= NEGATIVE_DIAGONAL_WARNING)
        .map(|&o| format!("{o} ({:.0} %)", 100.0 * share(o)))
        .collect();
    let hint = match better.is_empty() {
        true => "no other order fixes it: check the data (a fit with the wrong gradient table?)"
            .to_string(),
        false => format!(
            "the order may be wrong; read as {} instead",
            better.join(" or ")
        ),
    };
    Some(format!(
        "{:.0} % of {voxels} voxels have a negative diagonal entry in order {order}; {hint}",
        100.0 * here
    ))
}

/// What a wrongly shaped image probably is: one eigenvalue or eigenvector of FSL's `dtifit`
/// (3-D `_L1`, (X, Y, Z, 3) `_V1`), or a 2-D slice; for an array held in memory, the same
/// said in terms of arrays.
fn hint_2d(volume: &Volume) -> &'static str {
    let dims = &volume.dims[..];
    if volume.affine.source == AffineSource::Array {
        return match dims.len() {
            3 if dims[2] > 1 => {
                " — one value per voxel? stack the three eigenvalues on a last axis of 3"
            }
            0..=3 => " — a 2-D slice? give it as (X, Y, 1, …)",
            4 if dims[3] == 3 => {
                " — one vector per voxel? stack the three eigenvectors as columns, \
                 evecs[..., :, j] the j-th"
            }
            _ => "",
        };
    }
    match dims.len() {
        3 if dims[2] > 1 => {
            " — one eigenvalue per voxel, like FSL dtifit's PREFIX_L1? give \"dtifit\": PREFIX \
             (--dtifit PREFIX)"
        }
        0..=3 => " — a 2-D image? store one slice as (X, Y, 1, …)",
        4 if dims[3] == 3 => {
            " — one vector per voxel, like FSL dtifit's PREFIX_V1? give \"dtifit\": PREFIX \
             (--dtifit PREFIX)"
        }
        _ => "",
    }
}

#[cfg(test)]
mod tests {
    /// The per-voxel policy on its own, one rule at a time.
    #[test]
    fn voxel_policy_rules_in_order() {
        use super::{voxel_shape, NegativePolicy, Skip, TensorFieldSpec};
        use glam::DVec3;
        let e = [DVec3::X, DVec3::Y, DVec3::Z];
        let spec = TensorFieldSpec::default();
        // Below the background floor, whatever else is wrong.
        assert_eq!(
            voxel_shape([1e-9, 0.0, -1e-9], e, &spec),
            Err(Skip::Background)
        );
        // Eigenvectors that are not orthonormal.
        let bad = [DVec3::X, DVec3::X, DVec3::Z];
        assert_eq!(
            voxel_shape([1e-3, 5e-4, 2e-4], bad, &spec),
            Err(Skip::Invalid)
        );
        // Sorted, largest first, eigenvectors following their eigenvalues.
        let v = voxel_shape([2e-4, 1e-3, 5e-4], e, &spec).unwrap();
        assert_eq!(v.l, [1e-3, 5e-4, 2e-4]);
        assert_eq!(v.e, [DVec3::Y, DVec3::Z, DVec3::X]);
        assert!(!v.negative);
        // A rounding-sized negative eigenvalue is zero, not a negative fit.
        let v = voxel_shape([1e-3, 5e-4, -1e-20], e, &spec).unwrap();
        assert!(!v.negative && v.l[2] == 0.0);
        // Truly negative: each policy.
        let neg = [1e-3, 5e-4, -3e-4];
        let with = |p| TensorFieldSpec {
            negative: p,
            ..TensorFieldSpec::default()
        };
        assert_eq!(
            voxel_shape(neg, e, &with(NegativePolicy::Skip)),
            Err(Skip::Negative)
        );
        let c = voxel_shape(neg, e, &with(NegativePolicy::Clamp)).unwrap();
        assert_eq!((c.l, c.negative), ([1e-3, 5e-4, 0.0], true));
        let a = voxel_shape(neg, e, &with(NegativePolicy::Abs)).unwrap();
        assert_eq!(a.l, [1e-3, 5e-4, 3e-4]);
        assert_eq!(
            voxel_shape([-1e-3, -5e-4, -3e-4], e, &with(NegativePolicy::Clamp)),
            Err(Skip::Negative)
        );
        // The FA threshold comes last.
        let iso = TensorFieldSpec {
            fa_threshold: Some(0.2),
            ..TensorFieldSpec::default()
        };
        assert_eq!(
            voxel_shape([1e-3, 1e-3, 1e-3], e, &iso),
            Err(Skip::FaThreshold)
        );
    }

    use super::*;

    #[test]
    fn orders_round_trip() {
        let m = DMat3::from_cols(
            DVec3::new(1.0, 2.0, 4.0),
            DVec3::new(2.0, 3.0, 5.0),
            DVec3::new(4.0, 5.0, 6.0),
        );
        for o in [TensorOrder::Dipy, TensorOrder::Fsl, TensorOrder::Mrtrix] {
            assert_eq!(o.matrix(o.components(m)), m);
        }
        assert_eq!(
            TensorOrder::Dipy.components(m),
            [1.0, 2.0, 3.0, 4.0, 5.0, 6.0]
        );
        assert_eq!(
            TensorOrder::Fsl.components(m),
            [1.0, 2.0, 4.0, 3.0, 5.0, 6.0]
        );
        assert_eq!(
            TensorOrder::Mrtrix.components(m),
            [1.0, 3.0, 6.0, 2.0, 4.0, 5.0]
        );
    }

    #[test]
    fn polar_rotation_of_a_scaled_rotation_with_flip() {
        // 90° about z, then x mirrored, voxels 2 × 3 × 4.
        let r = DMat3::from_cols(
            DVec3::new(0.0, -1.0, 0.0),
            DVec3::new(-1.0, 0.0, 0.0),
            DVec3::Z,
        );
        let a = Affine {
            linear: r * DMat3::from_diagonal(DVec3::new(2.0, 3.0, 4.0)),
            offset: DVec3::ZERO,
            source: AffineSource::Sform,
        };
        let q = a.rotation().unwrap();
        assert!(
            (q - r).to_cols_array().iter().all(|d| d.abs() < 1e-14),
            "{q:?}"
        );
        assert_eq!(a.spacing(), DVec3::new(2.0, 3.0, 4.0));
    }

    #[test]
    fn qform_quaternion() {
        let mut h = NiftiHeader {
            qform_code: 1,
            sform_code: 0,
            ..Default::default()
        };
        // 90° about z: (a, b, c, d) = (cos 45°, 0, 0, sin 45°).
        h.quatern_d = std::f32::consts::FRAC_1_SQRT_2;
        h.pixdim = [-1.0, 2.0, 2.0, 3.0, 0.0, 0.0, 0.0, 0.0];
        h.quatern_x = 1.0;
        let a = header_affine(&h);
        assert_eq!(a.source, AffineSource::Qform);
        let want = DMat3::from_cols(
            DVec3::new(0.0, 2.0, 0.0),
            DVec3::new(-2.0, 0.0, 0.0),
            DVec3::new(0.0, 0.0, -3.0),
        );
        assert!((a.linear - want)
            .to_cols_array()
            .iter()
            .all(|d| d.abs() < 1e-6));
        assert_eq!(a.offset, DVec3::new(1.0, 0.0, 0.0));
    }

    #[test]
    fn cli_spellings() {
        assert_eq!(
            "z:15".parse::<SliceSpec>().unwrap(),
            SliceSpec {
                axis: Axis::Z,
                index: 15
            }
        );
        assert_eq!("k=3".parse::<SliceSpec>().unwrap().axis, Axis::Z);
        assert_eq!(
            "0:29,1:2,15:15".parse::<Extent>().unwrap(),
            Extent([[0, 29], [1, 2], [15, 15]])
        );
        assert_eq!(
            "absolute:1000".parse::<ScaleSpec>().unwrap(),
            ScaleSpec {
                normalize: Normalize::Absolute,
                factor: Some(1000.0)
            }
        );
        assert_eq!("FSL".parse::<TensorOrder>().unwrap(), TensorOrder::Fsl);
        assert!("fsl2"
            .parse::<TensorOrder>()
            .unwrap_err()
            .contains("dipy, fsl, mrtrix"));
        assert!("q:1".parse::<SliceSpec>().is_err());
    }

    /// A small field written as NIfTI files and given as arrays loads into the same glyphs,
    /// cones, counts, geometry and underlay (the arrays' entry point is the files' code).
    #[test]
    fn arrays_load_as_files_do() {
        use crate::fit::volume::{write_f32, NiftiHeader};
        let dir = std::env::temp_dir().join(format!("glyphmarch-arrays-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        // A turn and a flip, 2 × 2 × 2.5 voxels: every entry exact in f32 (the sform's type).
        let header = NiftiHeader {
            sform_code: 1,
            srow_x: [0.0, -2.0, 0.0, 10.0],
            srow_y: [-2.0, 0.0, 0.0, -4.0],
            srow_z: [0.0, 0.0, 2.5, 3.0],
            pixdim: [1.0, 2.0, 2.0, 2.5, 1.0, 1.0, 1.0, 1.0],
            ..Default::default()
        };
        let dims = [3usize, 2, 2];
        let n = 12;
        // Voxel v: a rotation about z by v·20°, eigenvalues varying with v; voxel 0 background,
        // voxel 1 with a negative eigenvalue, voxel 2 with a NaN.
        let mut evals = vec![0f32; n * 3];
        let mut evecs = vec![0f32; n * 9];
        for v in 0..n {
            let l = [1.5e-3 + v as f32 * 1e-4, 4e-4, 2e-4];
            for c in 0..3 {
                evals[v + n * c] = l[c];
            }
            let (s, c) = (v as f32 * 0.35).sin_cos();
            let e = [[c, s, 0.0], [-s, c, 0.0], [0.0, 0.0, 1.0]];
            for (b, vector) in e.iter().enumerate() {
                for (a, x) in vector.iter().enumerate() {
                    evecs[v + n * (a + 3 * b)] = *x;
                }
            }
        }
        for c in 0..3 {
            evals[n * c] = 0.0;
        }
        evals[1 + n * 2] = -1e-4;
        evals[2] = f32::NAN;
        let cones: Vec<f32> = (0..n).map(|v| v as f32 * 7.0 - 2.0).collect();
        let underlay: Vec<f32> = (0..n).map(|v| v as f32).collect();
        let path = |name: &str| dir.join(format!("{name}.nii"));
        write_f32(&path("evals"), &header, &[3, 2, 2, 3], &evals, "t").unwrap();
        write_f32(&path("evecs"), &header, &[3, 2, 2, 3, 3], &evecs, "t").unwrap();
        write_f32(&path("cones"), &header, &dims, &cones, "t").unwrap();
        write_f32(&path("underlay"), &header, &dims, &underlay, "t").unwrap();
        let options = TensorFieldSpec {
            slice: Some(SliceSpec {
                axis: Axis::Z,
                index: 1,
            }),
            negative: NegativePolicy::Abs,
            ..TensorFieldSpec::default()
        };
        let files = TensorFieldSpec {
            evals: Some(path("evals")),
            evecs: Some(path("evecs")),
            cones: Some(path("cones")),
            underlay: Some(path("underlay")),
            ..options.clone()
        };
        let from_files = load(&files, Path::new(""), "files").unwrap();
        let affine = Affine::from_rows(header_affine(&header).rows()).unwrap();
        let volume = |name: &str, shape: &[usize], data: &[f32]| {
            let data = data.iter().map(|&x| f64::from(x)).collect();
            Volume::from_array(name, shape, data, Some(affine)).unwrap()
        };
        let arrays = FieldArrays {
            data: TensorArrays::Eigen {
                evals: volume("evals", &[3, 2, 2, 3], &evals),
                evecs: volume("evecs", &[3, 2, 2, 3, 3], &evecs),
            },
            mask: None,
            cones: Some(volume("cones", &dims, &cones)),
            underlay: Some(volume("underlay", &dims, &underlay)),
        };
        let from_arrays = load_arrays(&options, arrays.clone(), "files").unwrap();
        assert_eq!(from_arrays.0, from_files.0);
        assert_eq!(from_arrays.1, from_files.1);
        let (a, f) = (&from_arrays.2, &from_files.2);
        assert_eq!(
            (a.stats, a.dims, a.affine.rows()),
            (f.stats, f.dims, f.affine.rows())
        );
        assert_eq!(a.underlay, f.underlay);
        assert!(a.underlay.is_some() && !from_arrays.1.is_empty());
        assert_eq!(
            a.files,
            ["evals", "evecs", "cones", "underlay"].map(PathBuf::from)
        );
        // The selected plane z = 1 holds voxels 6..12: all drawn.
        assert_eq!((a.stats.selected, a.stats.drawn), (6, 6));
        let whole = TensorFieldSpec {
            slice: None,
            underlay: None,
            ..files
        };
        let whole_files = load(&whole, Path::new(""), "files").unwrap();
        let whole_arrays = load_arrays(
            &TensorFieldSpec {
                slice: None,
                ..options
            },
            FieldArrays {
                underlay: None,
                ..arrays.clone()
            },
            "files",
        )
        .unwrap();
        assert_eq!(whole_arrays.0, whole_files.0);
        assert_eq!(whole_arrays.2.stats, whole_files.2.stats);
        let s = whole_arrays.2.stats;
        assert_eq!((s.skipped.background, s.skipped.nonfinite), (1, 1));
        assert_eq!(s.adjusted.negative, 1);
        // A spec naming files beside arrays is refused.
        let both = load_arrays(&whole, arrays, "x").unwrap_err().to_string();
        assert!(both.contains("must not name files too"), "{both}");
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn arrays_and_affines_are_checked() {
        let e = Affine::from_rows([[f64::NAN; 4]; 4]).unwrap_err();
        assert!(e.contains("entry [0, 0] is NaN"), "{e}");
        let mut rows = Affine::IDENTITY.rows();
        rows[1][1] = 0.0;
        assert!(Affine::from_rows(rows).unwrap_err().contains("singular"));
        rows[1][1] = 1.0;
        rows[3][3] = 2.0;
        assert!(Affine::from_rows(rows).unwrap_err().contains("last row"));
        let e = Volume::from_array("evals", &[2, 0, 1], Vec::new(), None).unwrap_err();
        assert_eq!(e.to_string(), "evals: shape (2, 0, 1) holds no voxels");
        let e = Volume::from_array("evals", &[2, 2], vec![0.0; 3], None).unwrap_err();
        assert!(
            e.to_string().contains("3 values do not fill shape (2, 2)"),
            "{e}"
        );
        let v = Volume::from_array("t", &[2, 2, 2, 1, 1], vec![0.0; 8], None).unwrap();
        assert_eq!(
            (v.dims, v.affine.source),
            (vec![2, 2, 2], AffineSource::Array)
        );
    }

    #[test]
    fn reads_the_fury_roi() {
        // The real data lives outside the repository, found through GLYPHMARCH_DATA (default
        // ../shared/data beside it) like the integration tests: missing, this fails under CI
        // and elsewhere says plainly that it did not run.
        let data = std::env::var_os("GLYPHMARCH_DATA")
            .map(std::path::PathBuf::from)
            .unwrap_or_else(|| {
                Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/../../shared/data")).into()
            });
        let dir = data.join("fury-dmri");
        if !dir.is_dir() {
            assert!(
                std::env::var("CI").map_or(true, |v| v != "true"),
                "test data not found at {} (set GLYPHMARCH_DATA); under CI it must exist",
                dir.display()
            );
            eprintln!(
                "SKIPPED: {} not found; this test did not run",
                dir.display()
            );
            return;
        }
        let evecs = read_nifti(&dir.join("roi_evecs.nii.gz")).unwrap();
        assert_eq!(evecs.dims, vec![30, 30, 30, 3, 3]);
        assert_eq!(evecs.affine.source, AffineSource::Sform);
        assert_eq!(evecs.affine.offset, DVec3::new(-80.0, -120.0, -60.0));
        assert_eq!(evecs.affine.spacing(), DVec3::splat(2.0));
        let evals = read_nifti(&dir.join("roi_evals.nii.gz")).unwrap();
        assert_eq!(evals.dims, vec![30, 30, 30, 3]);
    }
}
