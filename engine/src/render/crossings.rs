//! Antialiasing by coverage at the crossings (`aa=coverage`; README, "Antialiasing"): where
//! two glyphs cut each other, the line along which their surfaces meet crosses pixels that
//! each glyph's own coverage leaves hard (both cover those pixels wholly; the depth test
//! keeps the one in front at the centre).
//!
//! The pairs of glyphs whose solids intersect are found once per scene on the CPU
//! ([`crossing_pairs`], exact in f64), with a box bounding the curve along which their
//! surfaces meet (sampled on the smaller glyph's surface); a scene without any gets nothing
//! here. After the glyph pass (and the boxes' edge pass) one quad per pair is drawn over that
//! box's rectangle on screen, within both glyphs' outlines' rectangles
//! (shaders/ellipsoid_crossing.frag): at each pixel both glyphs are intersected
//! exactly along three rays (the centre's and half a pixel along each axis), which give the
//! difference of their view depths as a plane across the pixel; the part of the pixel where
//! the glyph behind at the centre is in front (a half-plane: shaders/common/coverage.glsl's
//! closed form) is that glyph shaded once at its centroid, blended over what the glyph pass
//! drew by that part's area. The quad lies at the view depth of the box's nearest corner and
//! is depth tested early there, so pixels where what is drawn lies in front of the whole
//! crossing (a third glyph in front of both, the front glyph's surface far from the curve)
//! are not shaded; it writes no depth.

use std::sync::Arc;

use ash::vk;
use glam::{DMat3, DVec3};

use super::box_proxy::QUAD_INDICES;
use super::culling::BrickSorter;
use super::effect_maps::EffectFrameConstants;
use super::instances::{upload_device_local, InstanceBuffer};
use super::target::Attachments;
use crate::error::Result;
use crate::scene::camera::Projection;
use crate::scene::effects::Effects;
use crate::scene::{Ellipsoid, Scene};
use crate::vk::command::RenderPass;
use crate::vk::pipeline::{GraphicsPipelineDesc, Pipeline};
use crate::vk::{Buffer, Context};

/// One pair of glyphs that cut each other, as the crossing pass reads it (32 bytes).
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, bytemuck::Pod, bytemuck::Zeroable)]
pub struct CrossingPair {
    /// Record indices (the renderer's brick order): the glyph whose quad is drawn, the
    /// smaller by largest radius, then the other.
    pub glyphs: [u32; 2],
    /// Centre of the box bounding the curve where their surfaces meet, relative to the
    /// scene origin the records are (the renderer's); world axes.
    pub center: [f32; 3],
    /// That box's half size.
    pub half_size: [f32; 3],
}

/// The pairs of the scene's ellipsoids whose solids intersect and whose surfaces meet (not
/// one inside the other), sorted by record indices, each once; positions relative to
/// `origin`.
pub fn crossing_pairs(scene: &Scene, origin: DVec3) -> Vec<CrossingPair> {
    let Some(mut sorter) = BrickSorter::new(|| scene.ellipsoid_centers()) else {
        return Vec::new();
    };
    let mut slots = Vec::with_capacity(scene.ellipsoid_count());
    let mut glyphs = Vec::with_capacity(scene.ellipsoid_count());
    for e in scene.ellipsoids() {
        slots.push(sorter.place(&e) as u32);
        glyphs.push(e);
    }
    let mut pairs: Vec<CrossingPair> = overlapping(&glyphs)
        .into_iter()
        .filter_map(|(i, j)| {
            let (i, j) = match glyphs[i].radii.max_element() <= glyphs[j].radii.max_element() {
                true => (i, j),
                false => (j, i),
            };
            let (lo, hi) = crossing_bounds(&glyphs[i], &glyphs[j])?;
            Some(CrossingPair {
                glyphs: [slots[i], slots[j]],
                center: ((lo + hi) * 0.5 - origin).as_vec3().to_array(),
                half_size: ((hi - lo) * 0.5).as_vec3().to_array(),
            })
        })
        .collect();
    pairs.sort_by_key(|p| p.glyphs);
    pairs
}

/// Samples per half turn on a glyph's surface for [`crossing_bounds`].
const CURVE_SAMPLES: usize = 24;

/// A box (lo, hi; world) bounding the curve where the surfaces of `a` and `b` meet: the
/// sign changes of b's implicit function between neighbouring samples of a's surface (a grid
/// of 2N × N directions), then of b's surface in a's if a's found none (a thin b crossing a
/// between samples), grown by the grid's spacing on the surface sampled. None where the
/// surfaces do not meet (one inside the other).
fn crossing_bounds(a: &Ellipsoid, b: &Ellipsoid) -> Option<(DVec3, DVec3)> {
    curve_bounds_on(a, b).or_else(|| curve_bounds_on(b, a))
}

/// A glyph's axes as the columns of its rotation (glyph frame → world).
fn axes_matrix(g: &Ellipsoid) -> DMat3 {
    DMat3::from_cols(g.axes[0], g.axes[1], g.axes[2])
}

fn curve_bounds_on(surface: &Ellipsoid, other: &Ellipsoid) -> Option<(DVec3, DVec3)> {
    let n = CURVE_SAMPLES;
    let (to_world, to_other) = (axes_matrix(surface), axes_matrix(other).transpose());
    let point = |i: usize, j: usize| {
        let theta = std::f64::consts::PI * i as f64 / n as f64;
        let phi = std::f64::consts::PI * j as f64 / n as f64;
        let s = DVec3::new(
            theta.sin() * phi.cos(),
            theta.sin() * phi.sin(),
            theta.cos(),
        );
        surface.center + to_world * (surface.radii * s)
    };
    let level = |p: DVec3| (to_other * (p - other.center) / other.radii).length_squared() - 1.0;
    let grid: Vec<Vec<(DVec3, f64)>> = (0..=n)
        .map(|i| {
            (0..2 * n)
                .map(|j| {
                    let p = point(i, j);
                    (p, level(p))
                })
                .collect()
        })
        .collect();
    let mut bounds: Option<(DVec3, DVec3)> = None;
    let mut spacing: f64 = 0.0;
    for i in 0..=n {
        for j in 0..2 * n {
            let (p, f) = grid[i][j];
            let right = grid[i][(j + 1) % (2 * n)];
            let below = grid.get(i + 1).map(|row| row[j]);
            for (q, g) in std::iter::once(right).chain(below) {
                spacing = spacing.max((q - p).length());
                if (f <= 0.0) != (g <= 0.0) {
                    let t = f / (f - g);
                    let x = p + (q - p) * if t.is_finite() { t } else { 0.5 };
                    bounds = Some(match bounds {
                        None => (x, x),
                        Some((lo, hi)) => (lo.min(x), hi.max(x)),
                    });
                }
            }
        }
    }
    let grow = DVec3::splat(spacing);
    bounds.map(|(lo, hi)| (lo - grow, hi + grow))
}

/// Index pairs (i < j) of `glyphs` whose solids intersect: candidates from a uniform grid of
/// their bounding spheres (cells twice the 90th percentile of the largest radii; glyphs
/// larger than that are tested against every other), then the exact test.
fn overlapping(glyphs: &[Ellipsoid]) -> Vec<(usize, usize)> {
    let n = glyphs.len();
    if n < 2 {
        return Vec::new();
    }
    let radius = |g: &Ellipsoid| g.radii.max_element();
    let mut radii: Vec<f64> = glyphs.iter().map(radius).collect();
    radii.sort_by(f64::total_cmp);
    let cell = (2.0 * radii[(n - 1) * 9 / 10]).max(1e-300);
    let key = |p: DVec3| (p / cell).floor().as_i64vec3();
    let mut grid: std::collections::HashMap<glam::I64Vec3, Vec<usize>> = Default::default();
    let mut big = Vec::new();
    for (i, g) in glyphs.iter().enumerate() {
        let r = radius(g);
        if r > 0.5 * cell {
            big.push(i);
            continue;
        }
        let (lo, hi) = (
            key(g.center - DVec3::splat(r)),
            key(g.center + DVec3::splat(r)),
        );
        for x in lo.x..=hi.x {
            for y in lo.y..=hi.y {
                for z in lo.z..=hi.z {
                    grid.entry(glam::I64Vec3::new(x, y, z)).or_default().push(i);
                }
            }
        }
    }
    let mut candidates = Vec::new();
    for members in grid.values() {
        for (k, &i) in members.iter().enumerate() {
            for &j in &members[k + 1..] {
                candidates.push((i.min(j), i.max(j)));
            }
        }
    }
    for &i in &big {
        for j in 0..n {
            if j != i {
                candidates.push((i.min(j), i.max(j)));
            }
        }
    }
    candidates.sort_unstable();
    candidates.dedup();
    candidates
        .into_iter()
        .filter(|&(i, j)| {
            let (a, b) = (&glyphs[i], &glyphs[j]);
            (a.center - b.center).length() <= radius(a) + radius(b) && solids_intersect(a, b)
        })
        .collect()
}

/// Whether two solid ellipsoids share a point: in `b`'s unit-sphere frame `a` is an
/// ellipsoid, and they intersect where its distance from the origin is at most 1.
pub fn solids_intersect(a: &Ellipsoid, b: &Ellipsoid) -> bool {
    let to_b = DMat3::from_diagonal(b.radii.recip()) * axes_matrix(b).transpose();
    // a = {c + M s : |s| ≤ 1} in b's unit frame.
    let c = to_b * (a.center - b.center);
    let m = to_b * axes_matrix(a) * DMat3::from_diagonal(a.radii);
    let Some((values, vectors)) = crate::scene::tensor::symmetric_eigen(m * m.transpose()) else {
        return false;
    };
    let axes = DVec3::from_array(values.map(|v| v.max(0.0).sqrt()));
    // The origin in a's principal frame, relative to its centre.
    let y = vectors.transpose() * -c;
    distance_to_ellipsoid(axes, y) <= 1.0
}

/// Distance from point `y` to the solid axis-aligned ellipsoid with semi-axes `e` about the
/// origin (0 inside): the closest point is e_i² y_i / (t + e_i²) for the root t > 0 of
/// Σ (e_i y_i / (t + e_i²))² = 1, found by bisection (Eberly, "Distance from a point to an
/// ellipse, an ellipsoid, or a hyperellipsoid").
fn distance_to_ellipsoid(e: DVec3, y: DVec3) -> f64 {
    let inside = (y / e.max(DVec3::splat(1e-300))).length_squared();
    if inside <= 1.0 || inside.is_nan() {
        return 0.0;
    }
    let e2 = e * e;
    let f = |t: f64| ((e * y) / (DVec3::splat(t) + e2)).length_squared() - 1.0;
    let (mut lo, mut hi) = (0.0, e.max_element() * y.length() + 1e-300);
    for _ in 0..200 {
        let mid = 0.5 * (lo + hi);
        if f(mid) > 0.0 {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    let t = 0.5 * (lo + hi);
    let closest = e2 * y / (DVec3::splat(t) + e2);
    (closest - y).length()
}

/// The crossing pass: its pipeline and the scene's pairs.
pub struct CrossingPass {
    pipeline: Pipeline,
    indices: Buffer,
    pairs: Buffer,
    count: u32,
    /// The effects it was built for (its shading's maps and `aa=coverage`).
    pub effects: Effects,
}

impl CrossingPass {
    /// The pass for `pairs` (none: no pass), shading with `effects`' maps.
    pub fn new(
        ctx: &Arc<Context>,
        pairs: &[CrossingPair],
        attachments: Attachments,
        projection: Projection,
        effects: Effects,
    ) -> Result<Option<Self>> {
        if pairs.is_empty() {
            return Ok(None);
        }
        let mut defines = attachments.defines().to_vec();
        defines.extend(effects.shader_defines());
        defines.extend([
            ("QUAD_PROXY", "1"),
            ("AA_ONE_PASS", "1"),
            ("PULLED_RECORDS", "1"),
            ("AA_CROSSINGS", "1"),
        ]);
        let bindings = [vk::VertexInputBindingDescription {
            binding: 0,
            stride: std::mem::size_of::<CrossingPair>() as u32,
            input_rate: vk::VertexInputRate::INSTANCE,
        }];
        let attribute = |location, format, offset| vk::VertexInputAttributeDescription {
            location,
            binding: 0,
            format,
            offset,
        };
        let attributes = [
            attribute(5, vk::Format::R32G32_UINT, 0),
            attribute(6, vk::Format::R32G32B32_SFLOAT, 8),
            attribute(7, vk::Format::R32G32B32_SFLOAT, 20),
        ];
        let name = format!("quad proxies: crossings with {effects}");
        let pipeline = Pipeline::graphics(
            ctx,
            &GraphicsPipelineDesc {
                name: &name,
                vertex_shader: "ellipsoid_quad.vert",
                fragment_shader: "ellipsoid_crossing.frag",
                defines: &defines,
                bindings: &bindings,
                attributes: &attributes,
                cull: vk::CullModeFlags::NONE,
                front_face: super::FRONT_FACE,
                // Tested early at the quad's depth, the crossing box's nearest
                // (ellipsoid_quad.vert); no depth written.
                depth_compare: vk::CompareOp::GREATER_OR_EQUAL,
                color_formats: attachments.formats(),
                depth_format: super::target::DEPTH_FORMAT,
                push_constant_size: EffectFrameConstants::push_size(effects),
                specialization: &[],
                orthographic: projection == Projection::Orthographic,
                overlay: true,
                blended: false,
            },
        )?;
        let indices = upload_device_local(
            ctx,
            "crossing quad indices",
            bytemuck::cast_slice(&QUAD_INDICES),
            vk::BufferUsageFlags::INDEX_BUFFER,
        )?;
        let pairs_buffer = upload_device_local(
            ctx,
            "crossing pairs",
            bytemuck::cast_slice(pairs),
            vk::BufferUsageFlags::VERTEX_BUFFER,
        )?;
        Ok(Some(CrossingPass {
            pipeline,
            indices,
            pairs: pairs_buffer,
            count: pairs.len() as u32,
            effects,
        }))
    }

    /// Draws every pair over what the glyph pass drew; `frame` the glyph pass's constants
    /// (the records' address goes in its visibility slot, as for pulled records).
    pub fn draw(
        &self,
        pass: &mut RenderPass<'_, '_>,
        frame: &EffectFrameConstants,
        glyphs: &InstanceBuffer,
    ) {
        let offset = EffectFrameConstants::records_offset(self.effects);
        let address = glyphs.buffer.device_address();
        pass.bind_pipeline_with_address(&self.pipeline, frame, address, offset)
            .indexed_instanced(
                &[&self.pairs],
                (&self.indices, vk::IndexType::UINT16),
                QUAD_INDICES.len() as u32,
                &[(0, self.count)],
            );
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::Vec3;

    fn glyph(center: DVec3, axes: [DVec3; 3], radii: DVec3) -> Ellipsoid {
        Ellipsoid {
            center,
            axes,
            radii,
            color: Vec3::ONE,
        }
    }

    fn aligned(center: DVec3, radii: DVec3) -> Ellipsoid {
        glyph(center, [DVec3::X, DVec3::Y, DVec3::Z], radii)
    }

    #[test]
    fn spheres_intersect_exactly_when_closer_than_their_radii() {
        let a = aligned(DVec3::ZERO, DVec3::splat(1.0));
        for (d, expect) in [(1.9, true), (1.999, true), (2.001, false), (3.0, false)] {
            let b = aligned(DVec3::new(d, 0.0, 0.0), DVec3::splat(1.0));
            assert_eq!(solids_intersect(&a, &b), expect, "distance {d}");
            assert_eq!(solids_intersect(&b, &a), expect, "distance {d}, swapped");
        }
    }

    #[test]
    fn elongated_glyphs_whose_spheres_overlap_need_not_intersect() {
        // Two needles side by side, 0.3 apart, 0.1 thick: bounding spheres overlap widely.
        let r = DVec3::new(1.0, 0.1, 0.1);
        let a = aligned(DVec3::ZERO, r);
        let b = aligned(DVec3::new(0.0, 0.3, 0.0), r);
        assert!(!solids_intersect(&a, &b));
        // Crossed at right angles, they do.
        let c = glyph(
            DVec3::new(0.0, 0.0, 0.15),
            [DVec3::Y, DVec3::X, DVec3::Z],
            r,
        );
        assert!(solids_intersect(&a, &c));
        // And tilted 45° in the plane, 0.25 above the first along z: no.
        let s = std::f64::consts::FRAC_1_SQRT_2;
        let axes = [DVec3::new(s, s, 0.0), DVec3::new(-s, s, 0.0), DVec3::Z];
        assert!(!solids_intersect(
            &a,
            &glyph(DVec3::new(0.0, 0.0, 0.25), axes, r)
        ));
        assert!(solids_intersect(
            &a,
            &glyph(DVec3::new(0.0, 0.0, 0.19), axes, r)
        ));
    }

    #[test]
    fn a_glyph_inside_another_intersects_it() {
        let a = aligned(DVec3::ZERO, DVec3::new(3.0, 2.0, 1.0));
        let b = aligned(DVec3::new(0.5, 0.0, 0.0), DVec3::splat(0.1));
        assert!(solids_intersect(&a, &b) && solids_intersect(&b, &a));
    }

    #[test]
    fn distance_matches_a_sphere_and_an_axis() {
        let e = DVec3::new(3.0, 2.0, 1.0);
        assert!((distance_to_ellipsoid(e, DVec3::new(5.0, 0.0, 0.0)) - 2.0).abs() < 1e-9);
        assert!((distance_to_ellipsoid(e, DVec3::new(0.0, 0.0, -4.0)) - 3.0).abs() < 1e-9);
        assert_eq!(distance_to_ellipsoid(e, DVec3::new(1.0, 1.0, 0.2)), 0.0);
        let s = DVec3::splat(2.0);
        let p = DVec3::new(3.0, 4.0, 12.0);
        assert!((distance_to_ellipsoid(s, p) - 11.0).abs() < 1e-9);
    }

    #[test]
    fn the_grid_finds_the_same_pairs_as_every_pair_tested() {
        // A jittered row of spheres of mixed sizes, one large one across them.
        let mut glyphs = Vec::new();
        let mut seed = 12345u64;
        let mut rand = || {
            seed = seed
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (seed >> 11) as f64 / (1u64 << 53) as f64
        };
        for i in 0..300 {
            let c = DVec3::new(i as f64 * 0.3, rand() * 2.0, rand() * 2.0);
            glyphs.push(aligned(
                c,
                DVec3::new(0.2 + rand() * 0.3, 0.1, 0.05 + rand() * 0.1),
            ));
        }
        glyphs.push(aligned(
            DVec3::new(40.0, 1.0, 1.0),
            DVec3::new(10.0, 0.2, 0.2),
        ));
        let mut every = Vec::new();
        for i in 0..glyphs.len() {
            for j in i + 1..glyphs.len() {
                if solids_intersect(&glyphs[i], &glyphs[j]) {
                    every.push((i, j));
                }
            }
        }
        assert!(every.len() > 10, "{} pairs", every.len());
        assert_eq!(overlapping(&glyphs), every);
    }
}
