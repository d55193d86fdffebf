//! Ambient occlusion and soft shadows, precomputed once per scene (README, "Effects"): the
//! scene is static and both effects are view-independent (the light is fixed in the world), so
//! each glyph gets a small map of (N + 1)² samples over its surface, 2 bytes each, that its
//! shaders interpolate at the point they shade. A frame then costs two loads per shaded pixel
//! (one word per row of the bilinear cell: effects.glsl) instead of marching through the
//! neighbours' SDFs.
//!
//! Built only when an effect is asked for: the neighbour lists (CPU, from a uniform grid of
//! the glyphs) live only while `effect_maps.comp` runs; the maps stay.

use std::sync::Arc;

use ash::vk;
use glam::DVec3;

use super::instances::{upload_device_local, InstanceBuffer};
use crate::error::{Error, Result};
use crate::scene::effects::{EffectParams, Effects};
use crate::scene::glyph_grid::{segment_distance, GlyphGrid};
use crate::scene::FrameConstants;
use crate::vk::command::submit_once;
use crate::vk::pipeline::Pipeline;
use crate::vk::{Buffer, Context};

/// Most neighbour-list entries (4 bytes each) a scene may need: a denser scene is refused
/// with a clear error rather than exhausting memory.
pub const MAX_NEIGHBOUR_ENTRIES: usize = 64 << 20;

/// What `effect_maps.comp` pushes.
#[repr(C)]
#[derive(Debug, Clone, Copy, bytemuck::Pod, bytemuck::Zeroable)]
struct MapsPush {
    instances: u64,
    cones: u64,
    offsets: u64,
    list: u64,
    maps: u64,
    /// The vec4s that follow are 16-byte aligned.
    _pad: u64,
    light_cap: [f32; 4],
    reach: [f32; 4],
    counts: [u32; 4],
}

/// The push constants of a glyph pipeline built with effects (frame.glsl with EFFECT_MAPS or
/// EFFECT_AA), 128 bytes: the frame's, whose unused background alpha carries the maps'
/// resolution (low 8 bits) and the target's width (above), then the maps' and the
/// antialiasing visibility words' addresses (0 where the effect is off).
#[repr(C)]
#[derive(Debug, Clone, Copy, bytemuck::Pod, bytemuck::Zeroable)]
pub struct EffectFrameConstants {
    /// What every glyph pipeline gets (background[3]: the bits above).
    pub frame: FrameConstants,
    /// Device address of the maps.
    pub maps: u64,
    /// Device address of the visibility words (render::antialias); in a pipeline that reads
    /// none (no `aa`, no edge pass) whose quads pull their records, the records' address
    /// (render::box_proxy, `pulled`).
    pub aa_visibility: u64,
}

impl EffectFrameConstants {
    /// Where a pipeline built for `effects` whose quads pull their records finds the records'
    /// address among its push constants: in the slot of the visibility words with effects
    /// (those pipelines read none), after the plain frame constants without (the push
    /// constants of a pipeline with effects are full: 128 bytes, Vulkan's minimum limit).
    pub fn records_offset(effects: Effects) -> u32 {
        let bytes = match effects.any() {
            true => std::mem::offset_of!(EffectFrameConstants, aa_visibility),
            false => std::mem::size_of::<FrameConstants>(),
        };
        bytes as u32
    }

    /// The push-constant bytes of a glyph pipeline built for `effects`: these with any
    /// effect, the plain frame constants without.
    pub fn push_size(effects: Effects) -> u32 {
        let bytes = match effects.any() {
            true => std::mem::size_of::<EffectFrameConstants>(),
            false => std::mem::size_of::<FrameConstants>(),
        };
        bytes as u32
    }

    /// `frame` for a target `width` pixels wide, with `maps` and the antialiasing words at
    /// `aa_visibility` (each optional).
    pub fn new(
        frame: &FrameConstants,
        maps: Option<&EffectMaps>,
        aa_visibility: Option<u64>,
        width: u32,
    ) -> Self {
        let mut frame = *frame;
        let resolution = maps.map_or(0, |m| m.resolution);
        debug_assert!(resolution <= 0xFF && width < 1 << 24);
        frame.background[3] = f32::from_bits(resolution | width << 8);
        EffectFrameConstants {
            frame,
            maps: maps.map_or(0, |m| m.address()),
            aa_visibility: aa_visibility.unwrap_or(0),
        }
    }
}

/// Words before the first glyph's map: the light, k and the first cone's map index (effects.glsl:
/// EFFECT_MAPS_HEADER).
pub const HEADER_WORDS: u64 = 8;

/// 32-bit words of one glyph's map at resolution `n` (effects.glsl: effect_map_words): each
/// row's N pairs of neighbouring vertices.
pub fn map_words(n: u32) -> u32 {
    n * (n + 1)
}

/// For every glyph (bounding spheres in `spheres`, in instance order), the other glyphs whose
/// distance can matter to an effect anywhere on it: every glyph whose sphere, grown
/// by the distance cap, reaches the AO segments (within r + D of its centre) or the shadow
/// segments (the capsule from its centre along the light for T). CSR: offsets, then list.
pub fn neighbour_lists(
    spheres: &[(DVec3, f64)],
    params: &EffectParams,
    effects: Effects,
) -> Result<(Vec<u32>, Vec<u32>)> {
    let cap = params.cap();
    let grid = GlyphGrid::with_median_cells(spheres.to_vec(), cap);
    let (d, t, l) = (params.ao_reach, params.shadow_reach, params.light);
    let mut offsets = Vec::with_capacity(spheres.len() + 1);
    let mut list = Vec::new();
    offsets.push(0u32);
    for (i, &(c, r)) in spheres.iter().enumerate() {
        let mut lo = c - DVec3::splat(r + d);
        let mut hi = c + DVec3::splat(r + d);
        if effects.shadows {
            let end = c + t * l;
            lo = lo.min(c.min(end) - DVec3::splat(r));
            hi = hi.max(c.max(end) + DVec3::splat(r));
        }
        for j in grid.candidates_in_box(lo, hi) {
            let (cj, rj) = grid.sphere(j);
            let near = |extra: f64| rj + cap + r + extra;
            let ao = effects.ao && (cj - c).length() <= near(d);
            let shadow = effects.shadows && segment_distance(cj, c, c + t * l) <= near(0.0);
            if j as usize != i && (ao || shadow) {
                list.push(j);
            }
        }
        if list.len() > MAX_NEIGHBOUR_ENTRIES {
            return Err(Error::Scene(format!(
                "--effects: the glyphs are too dense for the effect maps (over \
                 {MAX_NEIGHBOUR_ENTRIES} neighbour entries after {} of {} glyphs)",
                i + 1,
                spheres.len()
            )));
        }
        offsets.push(list.len() as u32);
    }
    Ok((offsets, list))
}

/// A neighbour-list entry (and a map's place in `effect_maps.comp`'s numbering) naming a cone:
/// its index among the cones with this bit set.
pub const CONE_ENTRY: u32 = 1 << 31;

/// The effect maps of one scene's ellipsoids and cones on the device: both effects, at one
/// resolution; the ellipsoids' maps first (instance order), then the cones'.
pub struct EffectMaps {
    /// Their resolution N.
    pub resolution: u32,
    /// The parameters they were computed with.
    pub params: EffectParams,
    maps: Buffer,
    /// Entries in the neighbour lists the maps were built from.
    pub neighbour_entries: usize,
    /// Wall time the build took (neighbour lists, upload, compute pass), ms.
    pub build_ms: f64,
}

impl EffectMaps {
    /// Computes the maps of the ellipsoids `glyphs` and the `cones` (their bounding spheres in
    /// `spheres`: the ellipsoids' in instance order, then the cones') at resolution `n`,
    /// ambient occlusion and shadows both.
    pub fn build(
        ctx: &Arc<Context>,
        glyphs: Option<&InstanceBuffer>,
        cones: Option<&InstanceBuffer>,
        spheres: &[(DVec3, f64)],
        params: EffectParams,
        n: u32,
    ) -> Result<Self> {
        let start = std::time::Instant::now();
        let effects = Effects {
            ao: true,
            shadows: true,
            map: Some(n),
            aa: None,
        };
        let words = map_words(n) as u64;
        let ellipsoids = glyphs.map_or(0, |g| g.count);
        let count = ellipsoids as u64 + cones.map_or(0, |c| c.count) as u64;
        if spheres.len() as u64 != count || count >= CONE_ENTRY as u64 {
            return Err(Error::Internal(format!(
                "effect maps: {} bounding spheres for {count} glyphs",
                spheres.len()
            )));
        }
        // One invocation per map vertex, numbered in 32 bits by the shader (linear_group · 64 +
        // lane), including the last row of groups that dispatch_grid pads past the end.
        let invocations = count * ((n as u64 + 1) * (n as u64 + 1));
        let row = crate::vk::command::MAX_GROUPS_PER_DIMENSION as u64 * 64;
        if invocations + row > u32::MAX as u64 {
            return Err(Error::Scene(format!(
                "--effects: maps of {count} glyphs at resolution {n} have {invocations} vertices, \
                 more than one dispatch numbers (use a smaller map=N)"
            )));
        }
        let (offsets, mut list) = neighbour_lists(spheres, &params, effects)?;
        for j in &mut list {
            if *j >= ellipsoids {
                *j = (*j - ellipsoids) | CONE_ENTRY;
            }
        }
        let storage =
            vk::BufferUsageFlags::STORAGE_BUFFER | vk::BufferUsageFlags::SHADER_DEVICE_ADDRESS;
        let offsets_buf = upload_device_local(
            ctx,
            "effect neighbour offsets",
            bytemuck::cast_slice(&offsets),
            storage,
        )?;
        // A zero-sized buffer is invalid: an empty list (no glyph near another) gets one word.
        let list_bytes: &[u8] = if list.is_empty() {
            &[0; 4]
        } else {
            bytemuck::cast_slice(&list)
        };
        let list_buf = upload_device_local(ctx, "effect neighbour lists", list_bytes, storage)?;
        let bytes = count
            .checked_mul(words * 4)
            .and_then(|b| b.checked_add(HEADER_WORDS * 4))
            // The shaders index the maps with 32-bit word numbers.
            .filter(|&b| b / 4 <= u32::MAX as u64)
            .ok_or_else(|| {
                Error::Scene(format!(
                    "--effects: maps of {count} glyphs at resolution {n} need {} bytes, more \
                     than 32-bit word indices reach (use a smaller map=N)",
                    count.saturating_mul(words * 4),
                ))
            })?;
        let maps = Buffer::new(
            ctx,
            "effect maps",
            bytes,
            storage | vk::BufferUsageFlags::TRANSFER_DST,
            gpu_allocator::MemoryLocation::GpuOnly,
        )?;
        let pipeline = Pipeline::compute(
            ctx,
            "effect maps",
            "effect_maps.comp",
            &[],
            std::mem::size_of::<MapsPush>() as u32,
            &[],
            false,
        )?;
        let push = MapsPush {
            instances: glyphs.map_or(0, |g| g.buffer.device_address()),
            cones: cones.map_or(0, |c| c.buffer.device_address()),
            offsets: offsets_buf.device_address(),
            list: list_buf.device_address(),
            maps: maps.device_address(),
            _pad: 0,
            light_cap: [
                params.light.x as f32,
                params.light.y as f32,
                params.light.z as f32,
                params.cap() as f32,
            ],
            reach: [
                params.ao_reach as f32,
                params.shadow_reach as f32,
                params.penumbra as f32,
                0.0,
            ],
            counts: [
                count as u32,
                n,
                effects.ao as u32 | (effects.shadows as u32) << 1,
                ellipsoids,
            ],
        };
        let groups = invocations.div_ceil(64) as u32;
        submit_once(ctx, "compute effect maps", |enc| {
            // Each vertex is ORed into its words.
            enc.fill_buffer(&maps, 0);
            enc.memory_barrier(
                (
                    vk::PipelineStageFlags2::ALL_TRANSFER,
                    vk::AccessFlags2::TRANSFER_WRITE,
                ),
                (
                    vk::PipelineStageFlags2::COMPUTE_SHADER,
                    vk::AccessFlags2::SHADER_STORAGE_READ | vk::AccessFlags2::SHADER_STORAGE_WRITE,
                ),
            );
            enc.dispatch(&pipeline, &push, groups);
            // The maps are read by fragment shaders of later submissions.
            enc.memory_barrier(
                (
                    vk::PipelineStageFlags2::COMPUTE_SHADER,
                    vk::AccessFlags2::SHADER_STORAGE_WRITE,
                ),
                (
                    vk::PipelineStageFlags2::FRAGMENT_SHADER
                        | vk::PipelineStageFlags2::COMPUTE_SHADER,
                    vk::AccessFlags2::SHADER_STORAGE_READ,
                ),
            );
        })?;
        Ok(EffectMaps {
            resolution: n,
            params,
            maps,
            neighbour_entries: list.len(),
            build_ms: start.elapsed().as_secs_f64() * 1e3,
        })
    }

    /// The maps' device address (shaders: EffectMaps).
    pub fn address(&self) -> u64 {
        self.maps.device_address()
    }

    /// Bytes the maps take on the device.
    pub fn bytes(&self) -> u64 {
        self.maps.size
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lists_hold_exactly_the_other_glyphs_in_reach() {
        let spheres: Vec<_> = (0..64)
            .map(|i| {
                let p = DVec3::new((i % 4) as f64, ((i / 4) % 4) as f64, (i / 16) as f64) * 2.0;
                (p, 0.8)
            })
            .collect();
        let params = EffectParams::new(0.8, DVec3::new(0.0, 1.0, 0.0));
        let effects = Effects::parse("ao,shadows").unwrap();
        let (offsets, list) = neighbour_lists(&spheres, &params, effects).unwrap();
        assert_eq!(offsets.len(), 65);
        let cap = params.cap();
        for (i, &(c, r)) in spheres.iter().enumerate() {
            let got = &list[offsets[i] as usize..offsets[i + 1] as usize];
            assert!(!got.contains(&(i as u32)));
            for (j, &(cj, rj)) in spheres.iter().enumerate() {
                let ao = (cj - c).length() <= r + params.ao_reach + rj + cap;
                let sh =
                    segment_distance(cj, c, c + params.shadow_reach * params.light) <= r + rj + cap;
                assert_eq!(got.contains(&(j as u32)), (ao || sh) && i != j, "{i} {j}");
            }
        }
    }
}
