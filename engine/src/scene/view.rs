//! Anatomical views: the camera along a slice's normal in world (RAS) space, framed to what the
//! scene draws, as neuroimaging viewers show it.
//!
//! - axial: looking down from superior (+z), anterior up; neurological: the subject's right
//!   (+x) on the image's right; radiological (`radiological`): seen from inferior, right on the
//!   left.
//! - coronal: superior up; neurological: seen from posterior (looking along +y), right on the
//!   right; radiological: seen from anterior, right on the left.
//! - sagittal: superior up, seen from the subject's left (looking along +x), anterior on the
//!   image's left (FSLeyes's layout; there is no radiological variant).

use std::fmt;
use std::str::FromStr;

use glam::DVec3;
use serde::{Deserialize, Serialize};

use super::{Camera, Projection};

/// Vertical field of view of a view's camera unless told otherwise (`--view`, a scene's
/// `"view"` without `fov_y_deg`): narrow, so a slice is seen nearly straight on everywhere.
pub const VIEW_FOV_DEG: f64 = 30.0;

/// A slice orientation.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum AnatomicalView {
    /// Transverse: the x–y plane, seen along z.
    Axial,
    /// Frontal: the x–z plane, seen along y.
    Coronal,
    /// The y–z plane, seen along x.
    Sagittal,
}

impl AnatomicalView {
    /// The name `--view` and the scene's `"view"` take.
    pub fn name(self) -> &'static str {
        match self {
            AnatomicalView::Axial => "axial",
            AnatomicalView::Coronal => "coronal",
            AnatomicalView::Sagittal => "sagittal",
        }
    }

    /// (view direction, up) in world RAS coordinates.
    pub fn directions(self, radiological: bool) -> (DVec3, DVec3) {
        let flip = if radiological { -1.0 } else { 1.0 };
        match self {
            AnatomicalView::Axial => (-DVec3::Z * flip, DVec3::Y),
            AnatomicalView::Coronal => (DVec3::Y * flip, DVec3::Z),
            AnatomicalView::Sagittal => (DVec3::X, DVec3::Z),
        }
    }

    /// A camera looking along this view at the box `bounds` (world min, max), far enough that
    /// the whole box fits a square image, vertical field of view `fov_y_deg`.
    pub fn camera(self, radiological: bool, bounds: (DVec3, DVec3), fov_y_deg: f64) -> Camera {
        let (forward, up) = self.directions(radiological);
        let right = forward.cross(up);
        let center = 0.5 * (bounds.0 + bounds.1);
        let half = 0.5 * (bounds.1 - bounds.0);
        let extent = |axis: DVec3| (axis.abs() * half).element_sum();
        let across = extent(right).max(extent(up)).max(1e-9);
        let depth = extent(forward);
        let distance = across / (fov_y_deg.to_radians() * 0.5).tan() * 1.05 + depth;
        Camera {
            eye: center - forward * distance,
            target: center,
            up,
            fov_y_deg,
            projection: Projection::Perspective,
        }
    }
}

impl fmt::Display for AnatomicalView {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

impl FromStr for AnatomicalView {
    type Err = String;

    fn from_str(s: &str) -> Result<Self, String> {
        match s.to_ascii_lowercase().as_str() {
            "axial" => Ok(AnatomicalView::Axial),
            "coronal" => Ok(AnatomicalView::Coronal),
            "sagittal" => Ok(AnatomicalView::Sagittal),
            _ => Err(format!("view {s:?}: axial, coronal or sagittal")),
        }
    }
}

/// The anatomical letter of the world direction closest to `d`: R/L (±x), A/P (±y), S/I (±z).
pub fn orientation_letter(d: DVec3) -> char {
    let a = d.abs();
    let (axis, positive) = if a.x >= a.y && a.x >= a.z {
        (0, d.x >= 0.0)
    } else if a.y >= a.z {
        (1, d.y >= 0.0)
    } else {
        (2, d.z >= 0.0)
    };
    match (axis, positive) {
        (0, true) => 'R',
        (0, false) => 'L',
        (1, true) => 'A',
        (1, false) => 'P',
        (2, true) => 'S',
        _ => 'I',
    }
}

/// The letters at the image's (left, right, top, bottom) edges for `camera`: the anatomical
/// directions its −right, right, up and −up point closest to.
pub fn edge_letters(camera: &Camera) -> [char; 4] {
    let (_, r, u) = camera.basis();
    [
        orientation_letter(-r),
        orientation_letter(r),
        orientation_letter(u),
        orientation_letter(-u),
    ]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn views_put_the_subjects_right_where_each_convention_does() {
        let b = (DVec3::splat(-1.0), DVec3::splat(1.0));
        let letters = |v: AnatomicalView, radio| edge_letters(&v.camera(radio, b, 30.0));
        // [left, right, top, bottom]
        assert_eq!(letters(AnatomicalView::Axial, false), ['L', 'R', 'A', 'P']);
        assert_eq!(letters(AnatomicalView::Axial, true), ['R', 'L', 'A', 'P']);
        assert_eq!(
            letters(AnatomicalView::Coronal, false),
            ['L', 'R', 'S', 'I']
        );
        assert_eq!(letters(AnatomicalView::Coronal, true), ['R', 'L', 'S', 'I']);
        assert_eq!(
            letters(AnatomicalView::Sagittal, false),
            ['A', 'P', 'S', 'I']
        );
        for v in ["axial", "Coronal", "SAGITTAL"] {
            let parsed: AnatomicalView = v.parse().unwrap();
            assert_eq!(parsed.name(), v.to_ascii_lowercase());
        }
        assert!("oblique".parse::<AnatomicalView>().is_err());
    }

    #[test]
    fn the_framed_box_fits_the_view() {
        let b = (DVec3::new(-30.0, -10.0, 0.0), DVec3::new(50.0, 10.0, 4.0));
        let c = AnatomicalView::Axial.camera(false, b, 30.0);
        c.validate().unwrap();
        let (f, r, u) = c.basis();
        let t = (15f64.to_radians()).tan();
        for corner in 0..8 {
            let p = DVec3::new(
                if corner & 1 == 0 { b.0.x } else { b.1.x },
                if corner & 2 == 0 { b.0.y } else { b.1.y },
                if corner & 4 == 0 { b.0.z } else { b.1.z },
            );
            let d = p - c.eye;
            let z = d.dot(f);
            assert!(z > 0.0);
            assert!(
                d.dot(r).abs() / z <= t && d.dot(u).abs() / z <= t,
                "corner {p}"
            );
        }
    }
}
