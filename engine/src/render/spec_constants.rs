//! The specialisation constants of each glyph shader, one named struct per shader: fields in
//! the order of its `layout(constant_id = N)` declarations (the same names, lower-case), so no
//! pipeline passes positional literals. Changing a shader's list means changing its struct.

use super::method::{DistanceBound, NormalMethod, SdfSettings};
use crate::vk::pipeline::SpecValue;

/// `ellipsoid_sdf.frag`: MAX_STEPS, HIT_EPS, NORMALS, BOUND, REFINE, EARLY_MISS, LOD_PX,
/// LOD_STEPS, LOD_EPS.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SdfConstants {
    /// MAX_STEPS: most sphere-tracing steps per pixel.
    pub max_steps: u32,
    /// HIT_EPS: hit tolerance in units of the glyph's size.
    pub hit_eps: f32,
    /// 0 analytic gradient, 1 central differences.
    pub normals: u32,
    /// 0 directional, 1 Lipschitz (the paper's), 2 segment.
    pub bound: u32,
    /// 1: one Newton step after the hit.
    pub refine: u32,
    /// 1: stop at the ray's closest approach.
    pub early_miss: u32,
    /// Level of detail: glyphs under this many pixels of radius march with `lod_steps` steps
    /// and `lod_eps` (0: off).
    pub lod_px: f32,
    /// LOD_STEPS: steps of the level-of-detail march.
    pub lod_steps: u32,
    /// LOD_EPS: its hit tolerance.
    pub lod_eps: f32,
}

/// Steps and tolerance of the level-of-detail march (`sdf:lod=PIXELS`).
pub const SDF_LOD_STEPS: u32 = 16;
/// Hit tolerance of the level-of-detail march.
pub const SDF_LOD_EPS: f32 = 1e-2;

impl From<SdfSettings> for SdfConstants {
    fn from(s: SdfSettings) -> Self {
        SdfConstants {
            max_steps: s.max_steps,
            hit_eps: s.hit_eps,
            normals: match s.normals {
                NormalMethod::Analytic => 0,
                NormalMethod::CentralDifferences => 1,
            },
            bound: match s.bound {
                DistanceBound::Directional => 0,
                DistanceBound::Lipschitz => 1,
                DistanceBound::Segment => 2,
            },
            refine: s.refine as u32,
            early_miss: s.early_miss as u32,
            lod_px: s.lod_px,
            lod_steps: SDF_LOD_STEPS,
            lod_eps: SDF_LOD_EPS,
        }
    }
}

impl SdfConstants {
    /// The values in `constant_id` order.
    pub fn values(&self) -> Vec<SpecValue> {
        use SpecValue::{F32, U32};
        vec![
            U32(self.max_steps),
            F32(self.hit_eps),
            U32(self.normals),
            U32(self.bound),
            U32(self.refine),
            U32(self.early_miss),
            F32(self.lod_px),
            U32(self.lod_steps),
            F32(self.lod_eps),
        ]
    }
}

/// `superquadric_sdf.frag`: MAX_STEPS, HIT_EPS, GAMMA.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SuperquadricConstants {
    /// MAX_STEPS: most sphere-tracing steps per pixel.
    pub max_steps: u32,
    /// HIT_EPS: hit tolerance in units of the glyph's size.
    pub hit_eps: f32,
    /// Edge sharpness (Kindlmann's γ).
    pub gamma: f32,
}

impl SuperquadricConstants {
    /// The engine's march settings for superquadrics at edge sharpness `gamma`.
    pub fn with_gamma(gamma: f32) -> Self {
        SuperquadricConstants {
            // 128 ran out on rays that graze the flat sides of sharp-edged glyphs (the bound
            // h − 1 is loose near the edges), which the orthographic camera lines up with every
            // ray of a face: 78 pixels of a disk's rim missing at 128, 2 at 512 (the
            // orthographic superquadric test). Only those rays take the extra steps.
            max_steps: 512,
            hit_eps: 1e-4,
            gamma,
        }
    }

    /// The values in `constant_id` order.
    pub fn values(&self) -> Vec<SpecValue> {
        vec![
            SpecValue::U32(self.max_steps),
            SpecValue::F32(self.hit_eps),
            SpecValue::F32(self.gamma),
        ]
    }
}

/// `cone_sdf.frag`: MAX_STEPS, HIT_EPS.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ConeConstants {
    /// MAX_STEPS: most sphere-tracing steps per pixel.
    pub max_steps: u32,
    /// In units of min(s, s·tan θ).
    pub hit_eps: f32,
}

impl ConeConstants {
    /// The values in `constant_id` order.
    pub fn values(&self) -> Vec<SpecValue> {
        vec![SpecValue::U32(self.max_steps), SpecValue::F32(self.hit_eps)]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Each struct lists exactly the constants its shader declares, in constant_id order.
    #[test]
    fn structs_match_the_shaders_constant_lists() {
        let ids = |src: &str| -> Vec<String> {
            src.lines()
                .filter_map(|l| l.trim().strip_prefix("layout(constant_id = "))
                .map(|l| {
                    let name = l.split("const").nth(1).unwrap().split_whitespace().nth(1);
                    name.unwrap().to_lowercase()
                })
                .collect()
        };
        let sdf = ids(include_str!("../../../shaders/ellipsoid_sdf.frag"));
        assert_eq!(
            sdf,
            [
                "max_steps",
                "hit_eps",
                "normals",
                "bound",
                "refine",
                "early_miss",
                "lod_px",
                "lod_steps",
                "lod_eps"
            ]
        );
        assert_eq!(
            SdfConstants::from(SdfSettings::default()).values().len(),
            sdf.len()
        );
        let sq = ids(include_str!("../../../shaders/superquadric_sdf.frag"));
        assert_eq!(sq, ["max_steps", "hit_eps", "gamma"]);
        assert_eq!(SuperquadricConstants::with_gamma(3.0).values().len(), 3);
        let cone = ids(include_str!("../../../shaders/cone_sdf.frag"));
        assert_eq!(cone, ["max_steps", "hit_eps"]);
    }
}
