//! b-value / b-vector tables (FSL text files) and their consistency checks.
//!
//! Both b-vector layouts in the wild are accepted: FSL's 3 rows of N values and one row of 3
//! values per volume (what DIPY writes, and what `small_64D.bvec` uses). b = 0 volumes often
//! carry zero or NaN vectors; their vectors are ignored. Diffusion-weighted volumes must have
//! unit vectors: lengths within [`UNIT_TOLERANCE`] of 1 are renormalised (text files rounded to
//! a few digits, scanners writing 0.9995), anything further off is an error, because a tensor
//! fitted with a wrong b-matrix is silently wrong.

use std::path::{Path, PathBuf};

use glam::DVec3;
use serde::Serialize;

use crate::error::{Error, Result};

/// Volumes with b at or below this (s/mm²) count as b = 0: DIPY's default `b0_threshold`.
/// Their b-vector is ignored and their design-matrix row is that of b = 0 exactly.
pub const B0_THRESHOLD: f64 = 50.0;

/// Accepted relative deviation of a diffusion-weighted b-vector's length from 1 (5 %); such
/// vectors are renormalised, longer or shorter ones are rejected.
pub const UNIT_TOLERANCE: f64 = 0.05;

/// How the b-vector file was laid out.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum BvecLayout {
    /// FSL: three rows (x, y, z), one column per volume.
    ThreeRows,
    /// One row of three values per volume.
    RowPerVolume,
    /// No b-vector file: the gradient table of the DWI's own header (MRtrix `dw_scheme`, NRRD
    /// `DWMRI_gradient_NNNN` keys), turned into the voxel axes.
    ImageHeader,
}

/// Errors unless there is at least one b-value and each is finite, ≥ 0 and at most
/// [`MAX_B_VALUE`]; `bval` names their source.
fn check_bvals(bvals: &[f64], bval: &Path) -> Result<()> {
    let n = bvals.len();
    if n == 0 {
        return Err(Error::input(bval, "no b-values in the file"));
    }
    for (i, &b) in bvals.iter().enumerate() {
        if !b.is_finite() || b < 0.0 {
            return Err(Error::input(
                bval,
                format!("volume {i}: b-value {b} is not a finite number ≥ 0"),
            ));
        }
        if b > MAX_B_VALUE {
            return Err(Error::input(
                bval,
                format!(
                    "volume {i}: b-value {b:e} is out of range (0 ≤ b ≤ {MAX_B_VALUE:e} \
                     s/mm²; clinical scans use up to ~1e4, preclinical ones ~1e5)"
                ),
            ));
        }
    }

    Ok(())
}

/// Largest b-value accepted (s/mm²): ten times the strongest preclinical scanners.
pub const MAX_B_VALUE: f64 = 1e6;

/// One acquisition's gradient table: a b-value and a unit direction per volume, checked.
#[derive(Clone, Debug)]
pub struct GradientTable {
    /// b-values as given (s/mm²), one per volume; those ≤ [`B0_THRESHOLD`] are b = 0 volumes.
    pub bvals: Vec<f64>,
    /// Unit gradient directions for diffusion-weighted volumes, zero for b = 0 volumes.
    pub bvecs: Vec<DVec3>,
    /// How the b-vector file was laid out (reported in the fit summary).
    pub layout: BvecLayout,
    /// How many diffusion-weighted vectors were off unit length by more than 1e-6 (but within
    /// [`UNIT_TOLERANCE`]) and were renormalised.
    pub renormalised: usize,
}

impl GradientTable {
    /// Reads and checks the `.bval` and `.bvec` files (see [`GradientTable::parse`]).
    pub fn load(bval: &Path, bvec: &Path) -> Result<Self> {
        let bval_text = std::fs::read_to_string(bval).map_err(|e| Error::io(bval, e))?;
        let bvec_text = std::fs::read_to_string(bvec).map_err(|e| Error::io(bvec, e))?;
        Self::parse(&bval_text, bval, &bvec_text, bvec)
    }

    /// Parses the two files' contents; the paths only name the files in error messages.
    pub fn parse(bval_text: &str, bval: &Path, bvec_text: &str, bvec: &Path) -> Result<Self> {
        let bval_rows = numbers(bval_text, bval)?;
        // b-values may be one row or one column (or any wrapping): take them in order.
        let bvals: Vec<f64> = bval_rows.into_iter().flatten().collect();
        // Before the b-vector file is parsed, so a bad b-value is reported first (from_rows
        // checks again, for tables that come from elsewhere).
        check_bvals(&bvals, bval)?;
        let rows = numbers(bvec_text, bvec)?;
        Self::from_rows(bvals, &rows, bval, bvec)
    }

    /// A table from b-values and the rows of numbers a `.bvec` file holds — 3 rows of N values
    /// (FSL) or N rows of 3 — with the checks [`GradientTable::parse`] makes (it reads the files
    /// into these); for tables already in memory (the Python package's arrays). `bval` and
    /// `bvec` name the sources in errors.
    pub fn from_rows(bvals: Vec<f64>, rows: &[Vec<f64>], bval: &Path, bvec: &Path) -> Result<Self> {
        check_bvals(&bvals, bval)?;
        let n = bvals.len();
        let lens: Vec<usize> = rows.iter().map(Vec::len).collect();
        let per_volume = rows.len() == n && lens.iter().all(|&l| l == 3);
        let three_rows = rows.len() == 3 && lens.iter().all(|&l| l == n);
        // With exactly 3 volumes both layouts fit; like DIPY, read rows as volumes then (such a
        // table cannot determine a tensor anyway).
        let (layout, raw): (BvecLayout, Vec<[f64; 3]>) = if per_volume {
            (
                BvecLayout::RowPerVolume,
                rows.iter().map(|r| [r[0], r[1], r[2]]).collect(),
            )
        } else if three_rows {
            (
                BvecLayout::ThreeRows,
                (0..n)
                    .map(|i| [rows[0][i], rows[1][i], rows[2][i]])
                    .collect(),
            )
        } else {
            return Err(Error::input(
                bvec,
                format!(
                    "expected 3 rows of {n} values (FSL) or {n} rows of 3 values to match the {n} \
                     b-values in {}, found {} row(s) of length {}",
                    bval.display(),
                    rows.len(),
                    describe_lengths(&lens)
                ),
            ));
        };
        Self::checked(bvals, &raw, layout, bvec)
    }

    /// A table from an image header's rows: per volume a direction already in the voxel axes
    /// and a b-value. The same checks as the files get; `image` names the source in errors.
    pub fn from_header_rows(rows: &[([f64; 3], f64)], image: &Path) -> Result<Self> {
        let bvals: Vec<f64> = rows.iter().map(|r| r.1).collect();
        check_bvals(&bvals, image)?;
        let raw: Vec<[f64; 3]> = rows.iter().map(|r| r.0).collect();
        Self::checked(bvals, &raw, BvecLayout::ImageHeader, image)
    }

    /// An MRtrix gradient file (`-grad`, `.b`): one row `x y z b` per volume, directions in
    /// scanner (world) coordinates, `#` comments. Returned in world coordinates; the caller turns
    /// them into the voxel axes.
    pub fn read_mrtrix_grad(path: &Path) -> Result<Vec<(DVec3, f64)>> {
        let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, e))?;
        let rows = numbers(&text, path)?;
        if rows.is_empty() {
            return Err(Error::input(path, "no gradient rows in the file"));
        }
        rows.iter()
            .enumerate()
            .map(|(i, r)| match r[..] {
                [x, y, z, b] => Ok((DVec3::new(x, y, z), b)),
                _ => Err(Error::input(
                    path,
                    format!(
                        "row {}: {} values; an MRtrix gradient row is x y z b",
                        i + 1,
                        r.len()
                    ),
                )),
            })
            .collect()
    }

    /// Unit vectors for the diffusion-weighted volumes (renormalised within
    /// [`UNIT_TOLERANCE`]), zero for b = 0 ones; `bvec` names the vectors' source in errors.
    fn checked(bvals: Vec<f64>, raw: &[[f64; 3]], layout: BvecLayout, bvec: &Path) -> Result<Self> {
        let n = bvals.len();
        let mut bvecs = Vec::with_capacity(n);
        let mut renormalised = 0;
        for (i, (&b, g)) in bvals.iter().zip(raw).enumerate() {
            if b <= B0_THRESHOLD {
                bvecs.push(DVec3::ZERO);
                continue;
            }
            let v = DVec3::from_array(*g);
            let describe = || format!("({}, {}, {})", g[0], g[1], g[2]);
            if !v.is_finite() {
                return Err(Error::input(
                    bvec,
                    format!(
                        "volume {i} (b = {b}): b-vector {} is not finite; diffusion-weighted \
                         volumes need unit vectors",
                        describe()
                    ),
                ));
            }
            let len = v.length();
            if len == 0.0 {
                return Err(Error::input(
                    bvec,
                    format!(
                        "volume {i} (b = {b}): b-vector is zero; diffusion-weighted volumes need \
                         unit vectors"
                    ),
                ));
            }
            if (len - 1.0).abs() > UNIT_TOLERANCE {
                return Err(Error::input(
                    bvec,
                    format!(
                        "volume {i} (b = {b}): b-vector {} has length {len:.4}; diffusion-weighted \
                         volumes need unit vectors (lengths within {:.0} % of 1 are renormalised)",
                        describe(),
                        UNIT_TOLERANCE * 100.0
                    ),
                ));
            }
            if (len - 1.0).abs() > 1e-6 {
                renormalised += 1;
            }
            bvecs.push(v / len);
        }
        Ok(GradientTable {
            bvals,
            bvecs,
            layout,
            renormalised,
        })
    }

    /// Number of volumes.
    pub fn len(&self) -> usize {
        self.bvals.len()
    }

    /// Whether the table has no volumes.
    pub fn is_empty(&self) -> bool {
        self.bvals.is_empty()
    }

    /// Whether `volume` counts as b = 0 (b ≤ [`B0_THRESHOLD`]).
    pub fn is_b0(&self, volume: usize) -> bool {
        self.bvals[volume] <= B0_THRESHOLD
    }

    /// Indices of the b = 0 volumes, ascending.
    pub fn b0_volumes(&self) -> Vec<usize> {
        (0..self.len()).filter(|&i| self.is_b0(i)).collect()
    }

    /// The b-value used in the design matrix: 0 for b = 0 volumes.
    pub fn effective_b(&self, volume: usize) -> f64 {
        if self.is_b0(volume) {
            0.0
        } else {
            self.bvals[volume]
        }
    }

    /// The largest effective b-value (s/mm²); 0 when every volume is b = 0.
    pub fn b_max(&self) -> f64 {
        (0..self.len())
            .map(|i| self.effective_b(i))
            .fold(0.0, f64::max)
    }

    /// Errors unless the table has one entry per volume of the image at `dwi`.
    pub fn check_volumes(&self, volumes: usize, dwi: &Path, bval: &Path) -> Result<()> {
        if volumes != self.len() {
            return Err(Error::input(
                dwi,
                format!(
                    "{volumes} volume(s) in the image but {} b-value(s) in {}",
                    self.len(),
                    bval.display()
                ),
            ));
        }
        Ok(())
    }
}

/// Rows of numbers: blank lines and `#` comments skipped, values split on whitespace or
/// commas. "nan" / "NaN" parse (b = 0 volumes carry them).
fn numbers(text: &str, path: &Path) -> Result<Vec<Vec<f64>>> {
    // A UTF-8 byte-order mark (Windows editors write one) is not part of the first number.
    let text = text.strip_prefix('\u{feff}').unwrap_or(text);
    let mut rows = Vec::new();
    for (line_no, line) in text.lines().enumerate() {
        let line = line.split('#').next().unwrap_or("");
        let mut row = Vec::new();
        for token in line
            .split(|c: char| c.is_whitespace() || c == ',')
            .filter(|t| !t.is_empty())
        {
            let value: f64 = token.parse().map_err(|_| {
                Error::input(
                    PathBuf::from(path),
                    format!("line {}: {token:?} is not a number", line_no + 1),
                )
            })?;
            row.push(value);
        }
        if !row.is_empty() {
            rows.push(row);
        }
    }
    Ok(rows)
}

fn describe_lengths(lens: &[usize]) -> String {
    let mut distinct: Vec<usize> = lens.to_vec();
    distinct.sort_unstable();
    distinct.dedup();
    match distinct.as_slice() {
        [] => "0".into(),
        [one] => one.to_string(),
        many => format!(
            "{} (varies)",
            many.iter()
                .map(|l| l.to_string())
                .collect::<Vec<_>>()
                .join("/")
        ),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn parse(bval: &str, bvec: &str) -> Result<GradientTable> {
        GradientTable::parse(bval, Path::new("t.bval"), bvec, Path::new("t.bvec"))
    }

    #[test]
    fn both_layouts_and_nan_b0() {
        let bval = "0 1000 1000 5\n";
        let rows = "nan 1 0 nan\nnan 0 1 nan\nnan 0 0 nan\n";
        let cols = "nan nan nan\n1 0 0\n0 1 0\n0 0 0\n";
        let a = parse(bval, rows).unwrap();
        let b = parse(bval, cols).unwrap();
        assert_eq!(a.layout, BvecLayout::ThreeRows);
        assert_eq!(b.layout, BvecLayout::RowPerVolume);
        assert_eq!(a.bvecs, b.bvecs);
        assert_eq!(a.bvecs[0], DVec3::ZERO);
        assert_eq!(a.bvecs[1], DVec3::X);
        assert_eq!(a.b0_volumes(), vec![0, 3]);
        assert_eq!(a.effective_b(3), 0.0);
        assert_eq!(a.b_max(), 1000.0);
    }

    #[test]
    fn bval_as_a_column_and_commas() {
        let t = parse("0\n1000\n", "0,0,0\n0,0,1\n").unwrap();
        assert_eq!(t.len(), 2);
        assert_eq!(t.bvecs[1], DVec3::Z);
    }

    #[test]
    fn renormalises_within_tolerance_only() {
        let t = parse("1000 1000", "1.03 0\n0 0.98\n0 0\n").unwrap();
        assert_eq!(t.renormalised, 2);
        assert!((t.bvecs[0].length() - 1.0).abs() < 1e-15);
        let e = parse("1000 1000", "1.2 0\n0 1\n0 0\n")
            .unwrap_err()
            .to_string();
        assert!(e.contains("volume 0") && e.contains("length 1.2000"), "{e}");
        let e = parse("1000 1000", "0 0\n0 1\n0 0\n")
            .unwrap_err()
            .to_string();
        assert!(e.contains("volume 0") && e.contains("zero"), "{e}");
        let e = parse("0 1000", "nan nan\nnan nan\nnan nan\n")
            .unwrap_err()
            .to_string();
        assert!(e.contains("volume 1") && e.contains("not finite"), "{e}");
    }

    #[test]
    fn inconsistent_counts() {
        let e = parse("0 1000 1000", "1 0\n0 1\n0 0\n")
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("3 rows of 3 values") && e.contains("found 3 row(s)"),
            "{e}"
        );
        let e = parse("0 1000", "1 0 0\n").unwrap_err().to_string();
        assert!(e.contains("found 1 row(s) of length 3"), "{e}");
        let e = parse("0 -5", "0 0\n0 0\n0 0\n").unwrap_err().to_string();
        assert!(e.contains("volume 1: b-value -5"), "{e}");
        let e = parse("0 x", "0 0\n0 0\n0 0\n").unwrap_err().to_string();
        assert!(e.contains("\"x\" is not a number"), "{e}");
        assert!(parse("", "").is_err());
    }
}
