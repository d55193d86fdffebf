//! NIfTI-1 in and out through the `nifti` crate: any numeric datatype in (scl_slope/scl_inter
//! applied), float32 `.nii.gz` out with the geometry of a reference header.
//!
//! Data are kept in NIfTI's own (Fortran) order — x fastest — so voxel v of volume t is
//! `data[v + t·nvox]` and nothing is transposed.

use std::path::Path;

use nifti::{Endianness, InMemNiftiVolume, IntoNdArray, NiftiType};

use crate::error::{Error, Result};

/// Re-exported so that callers can build and inspect headers without depending on `nifti`.
pub use nifti::NiftiHeader;

/// An image as read: its dimensions (dim[1..=dim[0]]), its samples as f32 in file order, and
/// the header it came with (for the output geometry).
#[derive(Clone, Debug)]
pub struct Image {
    /// Sizes along the image's dimensions (the header's `dim[1..=dim[0]]`).
    pub dims: Vec<usize>,
    /// Samples after scl_slope/scl_inter, in file (Fortran) order: the first index fastest.
    pub data: Vec<f32>,
    /// The header as read; outputs copy its geometry (qform, sform, pixdim).
    pub header: NiftiHeader,
}

impl Image {
    /// An image held in memory (the Python package's arrays): `data` in file order, the first
    /// index fastest, sizes `dims` with trailing 1s beyond the third dropped as the readers
    /// drop them, and a header that has no geometry (`fit` needs none: b-vectors are in the
    /// voxel axes). `name` stands for the file in errors.
    pub fn from_array(name: &str, dims: &[usize], data: Vec<f32>) -> Result<Image> {
        let values = dims
            .iter()
            .try_fold(1usize, |acc, &d| acc.checked_mul(d))
            .filter(|&v| v > 0 && v as u64 <= crate::volume::MAX_NIFTI_VALUES);
        if dims.is_empty() || values != Some(data.len()) {
            return Err(Error::input(
                name,
                format!(
                    "{} values do not fill shape {dims:?} (at most {} values)",
                    data.len(),
                    crate::volume::MAX_NIFTI_VALUES
                ),
            ));
        }
        let mut dims = dims.to_vec();
        while dims.len() > 3 && dims.last() == Some(&1) {
            dims.pop();
        }
        Ok(Image {
            dims,
            data,
            header: NiftiHeader::default(),
        })
    }

    /// Number of voxels in the first three dimensions.
    pub fn spatial_voxels(&self) -> usize {
        self.spatial_dims().iter().product()
    }

    /// The first three dimensions, padded with 1 for 1-D/2-D images.
    pub fn spatial_dims(&self) -> [usize; 3] {
        std::array::from_fn(|i| self.dims.get(i).copied().unwrap_or(1))
    }

    /// Product of the dimensions past the third (1 for a 3-D image).
    pub fn volumes(&self) -> usize {
        self.dims.iter().skip(3).product()
    }
}

/// Reads `.nii` or `.nii.gz` through the scene's strict reader ([`read_nifti`]: gzip verified
/// to its trailer, datatype, bitpix, vox_offset, size overflow and truncation checked), so
/// `fit` and `render` accept and refuse the same files with the same messages. Samples are kept
/// as f32: half the memory of f64 for whole-brain data, and exact for every integer input up to
/// 2²⁴, far more precision than MR signals have.
///
/// [`read_nifti`]: crate::scene::field::read_nifti
fn read_nifti_image(path: &Path) -> Result<Image> {
    let volume = crate::scene::field::read_nifti(path)?;
    let header = NiftiHeader::from_file(path)
        .map_err(|e| Error::input(path, format!("not a readable NIfTI-1 header: {e}")))?;
    let data: Vec<f32> = volume.data.iter().map(|&v| v as f32).collect();
    Ok(Image {
        dims: volume.dims,
        data,
        header,
    })
}

/// Reads an image of any supported format (NIfTI as above; MRtrix and NRRD through
/// [`read_with_gradients`]).
pub fn read(path: &Path) -> Result<Image> {
    read_with_gradients(path).map(|(image, _)| image)
}

/// A gradient table from an image header: per volume a direction in the voxel axes and a
/// b-value (s/mm²).
pub type HeaderGradients = Vec<([f64; 3], f64)>;

/// A DWI of any supported format with the gradient table its own header carries: MRtrix's
/// `dw_scheme`, or NRRD's `DWMRI_b-value` and `DWMRI_gradient_NNNN` keys (b = nominal·|g|²,
/// the NA-MIC convention). Directions are turned into the voxel axes (the frame `.bvec` files
/// and the fit use): world directions (MRtrix scanner space; NRRD's measurement frame, turned
/// into RAS) times the transpose of the affine's rotation. A NIfTI has no such table (`None`);
/// non-NIfTI images get a header with their affine as sform, for the outputs' geometry.
pub fn read_with_gradients(path: &Path) -> Result<(Image, Option<HeaderGradients>)> {
    use crate::volume::{mrtrix, nrrd, Format, Volume};
    let (volume, world_rows): (Volume, Option<Vec<(glam::DVec3, f64)>>) = match Format::of(path) {
        Format::Nifti => return Ok((read_nifti_image(path)?, None)),
        Format::Mrtrix => {
            let image = mrtrix::read_mrtrix(path)?;
            let rows = image.dw_scheme.map(|s| {
                s.iter()
                    .map(|r| (glam::DVec3::new(r[0], r[1], r[2]), r[3]))
                    .collect()
            });
            (image.volume, rows)
        }
        Format::Nrrd => {
            let image = nrrd::read_nrrd(path)?;
            let rows = nrrd_gradients(&image).map_err(|m| Error::input(path, m))?;
            (image.volume, rows)
        }
    };
    let rows = world_rows
        .map(|rows| in_voxel_axes(&rows, &volume.affine, path))
        .transpose()?;
    let header = header_of(&volume);
    let image = Image {
        dims: volume.dims.clone(),
        data: volume.data.iter().map(|&v| v as f32).collect(),
        header,
    };
    Ok((image, rows))
}

/// Gradient rows with world directions turned into the voxel axes of `affine` (by the
/// transpose of its rotation, the orthogonal factor of its linear part); `path` names the image
/// in the error a singular affine gives.
pub fn in_voxel_axes(
    rows: &[(glam::DVec3, f64)],
    affine: &crate::scene::field::Affine,
    path: &Path,
) -> Result<HeaderGradients> {
    let rotation = affine.rotation().ok_or_else(|| {
        Error::input(
            path,
            "the affine is singular (no rotation can be taken from it)",
        )
    })?;
    Ok(rows
        .iter()
        .map(|&(g, b)| ((rotation.transpose() * g).to_array(), b))
        .collect())
}

/// A NRRD DWI's table in RAS world directions; `None` without `DWMRI_gradient_` keys.
fn nrrd_gradients(
    image: &crate::volume::nrrd::NrrdImage,
) -> std::result::Result<Option<Vec<(glam::DVec3, f64)>>, String> {
    let key = |k: &str| {
        image
            .key_values
            .iter()
            .find(|(name, _)| name == k)
            .map(|(_, v)| v.trim())
    };
    let volumes = image.volume.dims.get(3).copied().unwrap_or(1);
    if key("DWMRI_gradient_0000").is_none() {
        return Ok(None);
    }
    let b: f64 = key("DWMRI_b-value")
        .ok_or("DWMRI_gradient_ keys without DWMRI_b-value")?
        .parse()
        .map_err(|_| "DWMRI_b-value is not a number")?;
    (0..volumes)
        .map(|i| {
            let name = format!("DWMRI_gradient_{i:04}");
            let text =
                key(&name).ok_or_else(|| format!("no {name} for volume {i} of {volumes}"))?;
            let c: Vec<f64> = text
                .split_whitespace()
                .map(str::parse)
                .collect::<std::result::Result<_, _>>()
                .map_err(|_| format!("{name} {text:?} is not three numbers"))?;
            let [x, y, z] = c[..] else {
                return Err(format!("{name} {text:?} is not three numbers"));
            };
            let g = image.measurement_frame * glam::DVec3::new(x, y, z);
            let len2 = g.length_squared();
            let dir = if len2 > 0.0 { g / len2.sqrt() } else { g };
            Ok((dir, b * len2))
        })
        .collect::<std::result::Result<Vec<_>, _>>()
        .map(Some)
}

/// A NIfTI-1 header carrying `volume`'s affine (as sform, code 1: scanner) and voxel sizes,
/// for outputs of an image read from another format.
fn header_of(volume: &crate::volume::Volume) -> NiftiHeader {
    let rows = volume.affine.rows();
    let row = |r: usize| rows[r].map(|x| x as f32);
    let spacing = volume.affine.spacing();
    NiftiHeader {
        sform_code: 1,
        qform_code: 0,
        srow_x: row(0),
        srow_y: row(1),
        srow_z: row(2),
        pixdim: [
            1.0,
            spacing.x as f32,
            spacing.y as f32,
            spacing.z as f32,
            1.0,
            1.0,
            1.0,
            1.0,
        ],
        // Millimetres.
        xyzt_units: 2,
        ..Default::default()
    }
}

/// Writes `data` (file order, x fastest) of shape `dims` as float32 to `path` (gzip when it
/// ends in `.gz`), copying the affine (qform and sform), voxel sizes and spatial units of
/// `reference`. Dimensions past the third are not time here, so their pixdims become 1 and
/// the time unit is cleared.
pub fn write_f32(
    path: &Path,
    reference: &NiftiHeader,
    dims: &[usize],
    data: &[f32],
    description: &str,
) -> Result<()> {
    let bad = |m: String| Error::input(path, m);
    if dims.is_empty() || dims.len() > 7 || dims.iter().any(|&d| d == 0 || d > u16::MAX as usize) {
        return Err(bad(format!("cannot write an image of shape {dims:?}")));
    }
    if dims.iter().product::<usize>() != data.len() {
        return Err(bad(format!(
            "{} values do not fill shape {dims:?}",
            data.len()
        )));
    }
    let mut raw_dim = [1u16; 8];
    raw_dim[0] = dims.len() as u16;
    for (i, &d) in dims.iter().enumerate() {
        raw_dim[i + 1] = d as u16;
    }
    let bytes: Vec<u8> = data.iter().flat_map(|v| v.to_le_bytes()).collect();
    let volume = InMemNiftiVolume::from_raw_fields(
        raw_dim,
        NiftiType::Float32,
        1.0,
        0.0,
        bytes,
        Endianness::Little,
    )
    .map_err(|e| bad(format!("{e}")))?;
    // The writer takes an ndarray; the volume converts to one without this crate naming
    // ndarray itself (it is the nifti crate's dependency, not ours).
    let array = volume
        .into_ndarray::<f32>()
        .map_err(|e| bad(format!("{e}")))?;

    let mut header = reference.clone();
    for p in header.pixdim.iter_mut().skip(4) {
        *p = 1.0;
    }
    header.xyzt_units &= 0x07;
    header.intent_code = 0;
    header.intent_p1 = 0.0;
    header.intent_p2 = 0.0;
    header.intent_p3 = 0.0;
    header.cal_min = 0.0;
    header.cal_max = 0.0;
    header.toffset = 0.0;
    header.slice_code = 0;
    header.slice_duration = 0.0;
    header.slice_start = 0;
    header.slice_end = 0;
    header.descrip = description.as_bytes().iter().copied().take(79).collect();
    // Written beside `path` under a temporary name that keeps the `.nii(.gz)` suffix (the
    // writer picks gzip from it), then renamed: a full disk leaves no truncated image.
    let out = crate::files::AtomicFile::new(path)?;
    nifti::writer::WriterOptions::new(out.temp_path())
        .reference_header(&header)
        .write_nifti(&array)
        .map_err(|e| match e {
            nifti::NiftiError::Io(source) => Error::io(path, source),
            e => bad(format!("cannot write: {e}")),
        })?;
    out.commit()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn round_trip_keeps_values_shape_and_affine() {
        let dir = std::env::temp_dir().join(format!("glyphmarch-fit-vol-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("a.nii.gz");
        let header = NiftiHeader {
            sform_code: 1,
            srow_x: [0.0, -2.0, 0.0, 20.0],
            srow_y: [-1.9, 0.0, -0.5, 25.0],
            srow_z: [-0.5, 0.0, 1.9, 12.0],
            pixdim: [1.0, 2.0, 2.0, 2.0, 3.5, 1.0, 1.0, 1.0],
            ..Default::default()
        };
        let dims = [2, 3, 4, 3];
        let data: Vec<f32> = (0..72).map(|i| i as f32 * 0.5 - 3.0).collect();
        write_f32(&path, &header, &dims, &data, "test").unwrap();
        let back = read(&path).unwrap();
        assert_eq!(back.dims, dims);
        assert_eq!(back.data, data);
        assert_eq!(back.header.srow_y, header.srow_y);
        assert_eq!(back.header.sform_code, 1);
        assert_eq!(back.header.pixdim[1..4], [2.0, 2.0, 2.0]);
        assert_eq!(back.header.pixdim[4], 1.0);
        assert_eq!(back.volumes(), 3);
        assert_eq!(back.spatial_voxels(), 24);
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn missing_and_garbage_files() {
        let e = read(Path::new("/nonexistent/x.nii"))
            .unwrap_err()
            .to_string();
        assert!(e.contains("file not found"), "{e}");
        let dir = std::env::temp_dir().join(format!("glyphmarch-fit-bad-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let p = dir.join("bad.nii");
        std::fs::write(&p, b"not a nifti file").unwrap();
        let e = read(&p).unwrap_err().to_string();
        assert!(e.contains("not a NIfTI-1 image"), "{e}");
        let _ = std::fs::remove_dir_all(&dir);
    }
}
