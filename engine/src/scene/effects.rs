//! The shading effects a user can ask for (`--effects ao,shadows`) and the one definition of
//! each that the device, the CPU reference and the README share (README, "Effects").
//!
//! Both effects read the scene through one distance function: glyph j's distance estimate at x
//! is Quilez's ellipsoid estimate k0·(k0 − 1)/k1 (k0 = |Λ⁻¹y|, k1 = |Λ⁻²y|, y = Rᵀ(x − c) in the
//! glyph frame; exact for spheres, unit gradient on the surface), counted only within
//! `cap` of the glyph's bounding sphere, and the scene's distance is the smallest of those,
//! capped at `cap` (beyond it neither effect changes).
//!
//! - Ambient occlusion of a surface point p with unit normal n, by the *other* glyphs (a
//!   convex glyph does not occlude itself): occ(p) = (2/D²) ∫₀ᴰ max(0, h − d(p + h·n)) dh,
//!   clamped to [0, 1] (1: buried, 0: nothing within D); the factor is 1 − occ. D is
//!   `ao_reach` scene units.
//! - Soft shadow from a directional light L (unit, towards the light): S(p) =
//!   clamp(min over t in (0, T] of k·d(p + t·L)/t, 0, 1) over all glyphs including the one p is
//!   on (its own terminator); T is `shadow_reach` scene units, k the penumbra sharpness. The
//!   factor is 1 − SHADOW_STRENGTH·(1 − S).
//!
//! Cones take part as occluders and receivers: cone j's distance estimate is the one its
//! sphere tracing marches, max(f_C, f_B) (scene::cone: f_C = |(x, z)| cos θ − |y| sin θ, f_B the
//! clipping box's outside distance; a lower bound of the distance), counted within `cap` of its
//! bounding sphere. A cone is not convex (two nappes meeting at the apex), so it occludes and
//! shadows itself: its other nappe counts for its ambient occlusion and its shadow (its own
//! nappe is convex and gives only the terminator, k·(n·L) as for an ellipsoid).
//!
//! The scene unit ℓ is the median largest radius of the ellipsoids (in a scene of cones alone,
//! the median half-size of the cones): reaches scale with the glyphs, whatever the data's
//! units.

use std::fmt;

use glam::DVec3;

use crate::error::{Error, Result};

/// How much of a glyph's shaded colour a full shadow takes away (S = 0).
pub const SHADOW_STRENGTH: f64 = 0.6;

/// Which effects are on (none by default: today's images and timings).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
pub struct Effects {
    /// Ambient occlusion by the neighbouring glyphs.
    pub ao: bool,
    /// Soft shadows from the scene's directional light.
    pub shadows: bool,
    /// Resolution of each glyph's precomputed effect map: (n + 1)² samples over its surface.
    /// `None`: [`Effects::DEFAULT_MAP`], or [`Effects::DEFAULT_MAP_WITH_CONES`] in a scene
    /// with cones.
    pub map: Option<u32>,
    /// Antialiasing: silhouette pixels cast again exactly with this many shaded samples each
    /// (render::antialias), or [`Effects::AA_COVERAGE`]: each glyph's own edge fragments
    /// blended by their analytic coverage (render::edge_blend); `None`: off.
    pub aa: Option<u32>,
}

impl Effects {
    /// Default per-glyph map resolution: 169 samples, 624 bytes per glyph (README, "Effects":
    /// the error against the exact reference at 8, 12 and 16 on the grids and the FURY ROI).
    pub const DEFAULT_MAP: u32 = 12;
    /// The default in a scene with cones: 625 samples, 2,400 bytes per glyph. Glyphs touching
    /// a cone's rim or tip get sharp contact shading that 12 blurs (README, "Effects", cones:
    /// a cone field's AO error at 12, 16 and 24).
    pub const DEFAULT_MAP_WITH_CONES: u32 = 24;
    /// Largest map resolution accepted.
    pub const MAX_MAP: u32 = 64;
    /// Default shaded samples per silhouette pixel with `aa` (README, "Effects": the error
    /// against the 64-sample reference at 4, 8 and 16).
    pub const DEFAULT_AA_SAMPLES: u32 = 8;
    /// Most samples per silhouette pixel accepted (`aa=N`).
    pub const MAX_AA_SAMPLES: u32 = 64;
    /// `aa=coverage`: no recasting; each glyph's edge pixels are blended (in quads by the glyph
    /// pass itself, in boxes by a second pass) with the pixel's coverage by the glyph, in
    /// closed form, and one shading at the covered part's centroid (README, "Antialiasing":
    /// cheaper, less exact). Stored as one sample per glyph
    /// and pixel, which `aa=N` (N ≥ 2) never is.
    pub const AA_COVERAGE: u32 = 1;

    /// No effect.
    pub const NONE: Effects = Effects {
        ao: false,
        shadows: false,
        map: None,
        aa: None,
    };

    /// Whether any effect is on.
    pub fn any(&self) -> bool {
        self.maps() || self.aa.is_some()
    }

    /// Whether antialiasing recasts the silhouette pixels (`aa`, `aa=N`: render::antialias).
    pub fn aa_recast(&self) -> bool {
        self.aa.is_some_and(|n| n != Self::AA_COVERAGE)
    }

    /// Whether antialiasing blends each glyph's edge by its coverage (`aa=coverage`).
    pub fn aa_coverage(&self) -> bool {
        self.aa == Some(Self::AA_COVERAGE)
    }

    /// Whether an effect that reads the per-glyph maps (ambient occlusion, shadows) is on.
    pub fn maps(&self) -> bool {
        self.ao || self.shadows
    }

    /// What a glyph pipeline is specialised for: which effects, not their map resolution or
    /// samples per pixel (push constants), so switching those rebuilds no pipeline.
    pub fn shader_variant(self) -> Effects {
        Effects {
            ao: self.ao,
            shadows: self.shadows,
            map: None,
            aa: self.aa.map(|n| match n {
                Self::AA_COVERAGE => n,
                _ => Self::DEFAULT_AA_SAMPLES,
            }),
        }
    }

    /// The `#define`s of a shader built for these effects (frame.glsl, effects.glsl,
    /// antialias.glsl; engine/build/shader_variants.rs lists the built sets).
    pub fn shader_defines(&self) -> Vec<(&'static str, &'static str)> {
        let mut d = Vec::new();
        if self.maps() {
            d.push(("EFFECT_MAPS", "1"));
        }
        if self.ao {
            d.push(("EFFECT_AO", "1"));
        }
        if self.shadows {
            d.push(("EFFECT_SHADOWS", "1"));
        }
        if self.aa_recast() {
            d.push(("EFFECT_AA", "1"));
        }
        if self.aa_coverage() {
            d.push(("AA_COVERAGE", "1"));
        }
        d
    }

    /// These effects without antialiasing (what the maps and the glyph shaders' shading need).
    pub fn without_aa(self) -> Effects {
        Effects { aa: None, ..self }
    }

    /// The map resolution used in a scene with cones (`cones`) or without.
    pub fn map_resolution(&self, cones: bool) -> u32 {
        self.map.unwrap_or(match cones {
            true => Self::DEFAULT_MAP_WITH_CONES,
            false => Self::DEFAULT_MAP,
        })
    }

    /// Parses a comma-separated list: `aa`, `aa=N`, `aa=coverage`, `ao`, `shadows`, `map=N`,
    /// or `none`.
    pub fn parse(list: &str) -> Result<Effects> {
        let mut e = Effects::NONE;
        for item in list.split(',').map(str::trim).filter(|s| !s.is_empty()) {
            match item {
                "none" => {}
                "ao" => e.ao = true,
                "shadows" => e.shadows = true,
                "aa" => e.aa = Some(Self::DEFAULT_AA_SAMPLES),
                "aa=coverage" => e.aa = Some(Self::AA_COVERAGE),
                _ if item.starts_with("aa=") => match item[3..].parse::<u32>() {
                    Ok(n) if (2..=Self::MAX_AA_SAMPLES).contains(&n) => e.aa = Some(n),
                    _ => {
                        return Err(Error::Usage(format!(
                            "--effects {item}: the samples per silhouette pixel must be an \
                             integer in 2..={} (or aa=coverage)",
                            Self::MAX_AA_SAMPLES
                        )))
                    }
                },
                _ => match item.strip_prefix("map=") {
                    Some(v) => match v.parse::<u32>() {
                        Ok(n) if (2..=Self::MAX_MAP).contains(&n) => e.map = Some(n),
                        _ => {
                            return Err(Error::Usage(format!(
                                "--effects {item}: the map resolution must be an integer in \
                                 2..={}",
                                Self::MAX_MAP
                            )))
                        }
                    },
                    None => {
                        return Err(Error::Usage(format!(
                            "--effects: unknown effect {item:?} (available: aa, aa=N, \
                             aa=coverage, ao, shadows, map=N, none)"
                        )))
                    }
                },
            }
        }
        if e.map.is_some() && !e.maps() {
            return Err(Error::Usage(
                "--effects map=N needs an effect (ao or shadows)".into(),
            ));
        }
        Ok(e)
    }
}

impl fmt::Display for Effects {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let mut parts = Vec::new();
        match self.aa {
            Some(Self::DEFAULT_AA_SAMPLES) => parts.push("aa".to_string()),
            Some(Self::AA_COVERAGE) => parts.push("aa=coverage".to_string()),
            Some(n) => parts.push(format!("aa={n}")),
            None => {}
        }
        if self.ao {
            parts.push("ao".to_string());
        }
        if self.shadows {
            parts.push("shadows".to_string());
        }
        if let Some(n) = self.map {
            parts.push(format!("map={n}"));
        }
        if parts.is_empty() {
            parts.push("none".into());
        }
        write!(f, "{}", parts.join(","))
    }
}

/// The effects' parameters in world units, for one scene.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EffectParams {
    /// Unit direction towards the light (world).
    pub light: DVec3,
    /// AO reach D.
    pub ao_reach: f64,
    /// Shadow reach T.
    pub shadow_reach: f64,
    /// Penumbra sharpness k.
    pub penumbra: f64,
}

/// AO reach in scene units ℓ.
pub const AO_REACH_UNITS: f64 = 1.0;
/// Shadow reach in scene units ℓ.
pub const SHADOW_REACH_UNITS: f64 = 4.0;
/// Penumbra sharpness k.
pub const PENUMBRA: f64 = 8.0;

/// How far the effects look and how soft the shadows are, a scene's choice (scene JSON
/// `"ao_reach"`, `"shadow_reach"`, `"penumbra"`; `--ao-reach`, `--shadow-reach`,
/// `--penumbra`): the reaches D and T in scene units ℓ, the penumbra sharpness k.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct EffectReaches {
    /// AO reach D in units ℓ.
    pub ao: f64,
    /// Shadow reach T in units ℓ.
    pub shadow: f64,
    /// Penumbra sharpness k (larger: sharper shadow edges).
    pub penumbra: f64,
}

impl Default for EffectReaches {
    fn default() -> Self {
        EffectReaches {
            ao: AO_REACH_UNITS,
            shadow: SHADOW_REACH_UNITS,
            penumbra: PENUMBRA,
        }
    }
}

/// The longest reach accepted, in units ℓ: the maps' neighbour search (and their build time)
/// grows with the reach cubed.
pub const MAX_REACH_UNITS: f64 = 16.0;
/// The shortest reach accepted, in units ℓ.
pub const MIN_REACH_UNITS: f64 = 0.01;
/// The penumbra sharpness accepted: from very soft to all but hard.
pub const PENUMBRA_RANGE: (f64, f64) = (0.5, 1000.0);

impl EffectReaches {
    /// Checks an AO or shadow reach (`what` names it: the JSON key or the option).
    pub fn check_reach(what: &str, v: f64) -> Result<f64> {
        if v.is_finite() && (MIN_REACH_UNITS..=MAX_REACH_UNITS).contains(&v) {
            return Ok(v);
        }
        Err(Error::Scene(format!(
            "{what} {v} must be a number of scene units (the median largest radius) in \
             {MIN_REACH_UNITS}..={MAX_REACH_UNITS}"
        )))
    }

    /// `self` with the AO reach, shadow reach and penumbra that are given in their place.
    pub fn overridden(self, [ao, shadow, penumbra]: [Option<f64>; 3]) -> Self {
        EffectReaches {
            ao: ao.unwrap_or(self.ao),
            shadow: shadow.unwrap_or(self.shadow),
            penumbra: penumbra.unwrap_or(self.penumbra),
        }
    }

    /// [`EffectReaches::overridden`], each given value checked first ([`Self::check_reach`],
    /// [`Self::check_penumbra`]; `names`: what the caller calls them, for the errors).
    pub fn checked_over(self, given: [Option<f64>; 3], names: [&str; 3]) -> Result<Self> {
        let [ao, shadow, penumbra] = given;
        ao.map(|v| Self::check_reach(names[0], v)).transpose()?;
        shadow.map(|v| Self::check_reach(names[1], v)).transpose()?;
        penumbra
            .map(|v| Self::check_penumbra(names[2], v))
            .transpose()?;
        Ok(self.overridden(given))
    }

    /// Checks a penumbra sharpness (`what` names it).
    pub fn check_penumbra(what: &str, v: f64) -> Result<f64> {
        let (lo, hi) = PENUMBRA_RANGE;
        if v.is_finite() && (lo..=hi).contains(&v) {
            return Ok(v);
        }
        Err(Error::Scene(format!(
            "{what} {v} must be a number in {lo}..={hi}"
        )))
    }
}

impl EffectParams {
    /// The parameters for a scene whose unit is `unit` (median largest radius), lit from
    /// `light` (any length > 0), with the default reaches.
    pub fn new(unit: f64, light: DVec3) -> Self {
        Self::with_reaches(unit, light, EffectReaches::default())
    }

    /// The same with `reaches`.
    pub fn with_reaches(unit: f64, light: DVec3, reaches: EffectReaches) -> Self {
        EffectParams {
            light: light.normalize(),
            ao_reach: reaches.ao * unit,
            shadow_reach: reaches.shadow * unit,
            penumbra: reaches.penumbra,
        }
    }

    /// Beyond this the scene distance is capped: AO needs d up to D, shadows up to T/k.
    pub fn cap(&self) -> f64 {
        self.ao_reach.max(self.shadow_reach / self.penumbra)
    }
}

/// The median of `values` (the scene unit ℓ of the glyphs' largest radii), `None` for none.
pub fn median(mut values: Vec<f64>) -> Option<f64> {
    if values.is_empty() {
        return None;
    }
    let mid = values.len() / 2;
    Some(*values.select_nth_unstable_by(mid, |a, b| a.total_cmp(b)).1)
}

/// The default light for a camera basis (forward f, right r, up u): over the viewer's left
/// shoulder, so shadows fall down and to the right, in front of the glyphs.
pub fn default_light(f: DVec3, r: DVec3, u: DVec3) -> DVec3 {
    (-0.6 * f + 0.7 * u - 0.4 * r).normalize()
}

/// Checks a light direction from a file or the command line.
pub fn check_light(what: &str, v: [f64; 3]) -> Result<DVec3> {
    let l = DVec3::from_array(v);
    if !l.is_finite() || l.length() < 1e-12 || l.length() > 1e12 {
        return Err(Error::Scene(format!(
            "{what} {v:?} must be a finite, non-zero direction"
        )));
    }
    Ok(l.normalize())
}

/// Glyph distance estimate at `y` (glyph frame) for radii `r` (Quilez): negative inside,
/// exact for spheres; finite at the centre.
pub fn ellipsoid_distance(y: DVec3, r: DVec3) -> f64 {
    let k0 = (y / r).length();
    let k1 = (y / (r * r)).length();
    if k1 <= 0.0 {
        return -r.min_element();
    }
    k0 * (k0 - 1.0) / k1
}

/// Cone distance estimate at `y` (cone frame: y the axis) for box half-size `s` and half-angle
/// (cos θ, sin θ): max(f_C, f_B), 0 inside (scene::cone; what cone_sdf.frag marches).
pub fn cone_distance(y: DVec3, s: f64, (cos, sin): (f64, f64)) -> f64 {
    let fc = (y.x * y.x + y.z * y.z).sqrt() * cos - y.y.abs() * sin;
    let fb = (y.abs() - DVec3::splat(s)).max(DVec3::ZERO).length();
    fc.max(fb)
}

/// Outward unit normal of the cone (frame, half-size, angle as [`cone_distance`]) at a point
/// `y` on (or next to) its surface: of the lateral surface or of the box face it lies nearest.
pub fn cone_normal(y: DVec3, s: f64, (cos, sin): (f64, f64)) -> DVec3 {
    let rho = (y.x * y.x + y.z * y.z).sqrt();
    let lateral = (rho * cos - y.y.abs() * sin).abs();
    let (mut best, mut n) = (lateral, {
        let r = rho.max(1e-300);
        DVec3::new(y.x / r * cos, -y.y.signum() * sin, y.z / r * cos)
    });
    for k in 0..3 {
        let d = (y[k].abs() - s).abs();
        if d < best {
            best = d;
            n = DVec3::ZERO;
            n[k] = y[k].signum();
        }
    }
    n
}

/// Radius of the sphere about the apex that holds the clipped cone: its rim (s / cos θ), or
/// the box's corners (s·√3) for cones wider than 45°.
pub fn cone_bounding_radius(s: f64, cos: f64) -> f64 {
    (s / cos).min(s * 3f64.sqrt())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reaches_are_checked_and_scale_with_the_unit() {
        let r = EffectReaches {
            ao: 2.0,
            shadow: 0.5,
            penumbra: 3.0,
        };
        let p = EffectParams::with_reaches(0.25, DVec3::new(0.0, 2.0, 0.0), r);
        assert_eq!((p.ao_reach, p.shadow_reach, p.penumbra), (0.5, 0.125, 3.0));
        assert_eq!(p.light, DVec3::Y);
        assert_eq!(
            EffectParams::new(0.25, DVec3::Y),
            EffectParams::with_reaches(0.25, DVec3::Y, EffectReaches::default())
        );
        for bad in [0.0, -1.0, f64::NAN, f64::INFINITY, 16.5, 1e300] {
            let e = EffectReaches::check_reach("ao_reach", bad).unwrap_err();
            assert!(e.to_string().contains("ao_reach"), "{e}");
        }
        for bad in [0.0, 0.4, f64::NAN, -8.0, 1e4] {
            let e = EffectReaches::check_penumbra("--penumbra", bad).unwrap_err();
            assert!(e.to_string().contains("--penumbra"), "{e}");
        }
        assert_eq!(EffectReaches::check_reach("x", 16.0).unwrap(), 16.0);
        assert_eq!(EffectReaches::check_penumbra("x", 0.5).unwrap(), 0.5);
    }

    #[test]
    fn parses_lists_and_rejects_the_rest() {
        let e = Effects::parse("ao,shadows").unwrap();
        assert!(e.ao && e.shadows && e.map.is_none());
        assert_eq!(e.to_string(), "ao,shadows");
        assert_eq!(Effects::parse("none").unwrap(), Effects::NONE);
        let explicit = Effects::parse("shadows,map=4").unwrap();
        assert_eq!(explicit.map_resolution(false), 4);
        assert_eq!(explicit.map_resolution(true), 4);
        let default = Effects::parse("shadows").unwrap();
        assert_eq!(default.map_resolution(false), Effects::DEFAULT_MAP);
        assert_eq!(
            default.map_resolution(true),
            Effects::DEFAULT_MAP_WITH_CONES
        );
        let aa = Effects::parse("aa").unwrap();
        assert_eq!(aa.aa, Some(Effects::DEFAULT_AA_SAMPLES));
        assert!(aa.any() && !aa.maps());
        assert_eq!(aa.to_string(), "aa");
        let e = Effects::parse("ao,aa=16").unwrap();
        assert_eq!(
            (e.aa, e.ao, e.to_string().as_str()),
            (Some(16), true, "aa=16,ao")
        );
        assert_eq!(Effects::parse(&e.to_string()).unwrap(), e);
        assert_eq!(e.without_aa(), Effects::parse("ao").unwrap());
        let c = Effects::parse("aa=coverage,shadows").unwrap();
        assert!(c.aa_coverage() && !c.aa_recast() && c.shadows);
        assert_eq!(c.to_string(), "aa=coverage,shadows");
        assert_eq!(Effects::parse(&c.to_string()).unwrap(), c);
        assert_eq!(c.shader_variant(), c);
        assert!(c.shader_defines().contains(&("AA_COVERAGE", "1")));
        assert!(!c.shader_defines().contains(&("EFFECT_AA", "1")));
        assert!(e.aa_recast() && !e.aa_coverage());
        for bad in [
            "aa=1", "aa=65", "aa=x", "aa=cover", "ao,fog", "ao,map=1", "ao,map=x", "map=8",
            "aa,map=8",
        ] {
            let m = Effects::parse(bad).unwrap_err().to_string();
            assert!(m.contains("--effects"), "{bad}: {m}");
        }
    }

    #[test]
    fn cone_distance_is_zero_on_its_surface_and_the_normal_its_gradient() {
        let th = 20f64.to_radians();
        let cs = (th.cos(), th.sin());
        // On the lateral surface (y = 0.8 of s = 1) and on the cap (y = s).
        let lateral = DVec3::new(0.8 * th.tan() * 0.6, 0.8, 0.8 * th.tan() * 0.8);
        let cap = DVec3::new(0.1, -1.0, 0.05);
        for p in [lateral, cap] {
            assert!(cone_distance(p, 1.0, cs).abs() < 1e-12, "{p}");
            let n = cone_normal(p, 1.0, cs);
            let h = 1e-7;
            assert!(
                (cone_distance(p + h * n, 1.0, cs) / h - 1.0).abs() < 1e-6,
                "{p} {n}"
            );
        }
        assert_eq!(cone_normal(cap, 1.0, cs), DVec3::NEG_Y);
        // Inside: zero; the other nappe's mirror point too.
        assert_eq!(cone_distance(DVec3::new(0.0, -0.5, 0.0), 1.0, cs), 0.0);
        assert!(cone_bounding_radius(1.0, 0.1) <= 3f64.sqrt());
    }

    #[test]
    fn distance_is_exact_for_spheres_and_a_unit_gradient_on_surfaces() {
        let r = DVec3::splat(2.0);
        assert!((ellipsoid_distance(DVec3::new(0.0, 5.0, 0.0), r) - 3.0).abs() < 1e-12);
        let r = DVec3::new(3.0, 1.0, 0.5);
        let p = DVec3::new(0.3, 0.8, 0.2);
        let p = p / (p / r).length(); // on the surface
        assert!(ellipsoid_distance(p, r).abs() < 1e-12);
        let n = (p / (r * r)).normalize();
        let h = 1e-6;
        let slope =
            (ellipsoid_distance(p + h * n, r) - ellipsoid_distance(p - h * n, r)) / (2.0 * h);
        assert!((slope - 1.0).abs() < 1e-6, "{slope}");
        assert!(ellipsoid_distance(DVec3::ZERO, r) < 0.0);
    }
}
