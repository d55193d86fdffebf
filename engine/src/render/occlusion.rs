//! GPU occlusion culling per glyph, in two phases (Haar & Aaltonen 2015; zeux/niagara):
//!
//! 1. **Early**: the glyphs that were visible in the last frame are listed in compute and drawn
//!    (one indirect draw of copied instance records).
//! 2. The early pass's depth is copied out and reduced into a depth pyramid (each level the
//!    farthest depth of 2×2 texels below it).
//! 3. **Late**: every glyph is tested against the pyramid (bounding sphere → screen rectangle
//!    and nearest depth); the visible ones the early pass did not draw are drawn (a second
//!    indirect draw, depth-tested against the early pass), and each glyph's verdict is kept
//!    for the next frame's early pass.
//!
//! The test is conservative, so the image is the unculled image: a glyph is skipped only where
//! something already drawn lies in front of its whole bounding sphere. A first frame (no
//! history) draws everything in the late pass; after a camera jump the late pass draws what
//! became visible.
//!
//! Device memory while culling is on: 36 bytes per glyph (a visibility flag and a slot of the
//! draw list, which holds copies of the 32-byte records) and about 5.3 bytes per pixel (the
//! pyramid: 4-byte texels over 4/3 of the frame, level 0 the frame's depth), plus 456 bytes of
//! parameters and draw commands. With effects (ambient occlusion, shadows, antialiasing) 4 bytes
//! per glyph more: each listed copy's own record index (`origins`, a second vertex stream), which
//! finds its effect map and names it in antialiasing's visibility words.

use std::cell::Cell;
use std::sync::Arc;

use ash::vk;
use gpu_allocator::MemoryLocation;

use super::instances::InstanceBuffer;
use crate::error::Result;
use crate::scene::camera::Projection;
use crate::scene::FrameConstants;
use crate::vk::command::Encoder;
use crate::vk::pipeline::Pipeline;
use crate::vk::{Buffer, Context};

/// How glyphs outside the view or hidden behind others are skipped.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Culling {
    /// Every glyph is drawn.
    None,
    /// Bricks of glyphs outside the view frustum are skipped (on the CPU, per brick).
    #[default]
    Frustum,
    /// Two-phase GPU occlusion culling per glyph, on top of the frustum (for the raster
    /// methods; `polyauto` and `splat` keep frustum culling).
    Occlusion,
}

impl Culling {
    /// The name used by `--cull`.
    pub fn name(self) -> &'static str {
        match self {
            Culling::None => "none",
            Culling::Frustum => "frustum",
            Culling::Occlusion => "occlusion",
        }
    }

    /// From a `--cull` value; `None` for anything else.
    pub fn parse(s: &str) -> Option<Culling> {
        match s {
            "none" => Some(Culling::None),
            "frustum" => Some(Culling::Frustum),
            "occlusion" => Some(Culling::Occlusion),
            _ => None,
        }
    }
}

const MAX_LEVELS: usize = 16;
/// Two `VkDrawIndexedIndirectCommand`s: early, late.
const DRAWS_BYTES: u64 = 40;
/// Byte offset of the late draw's command.
pub const LATE_DRAW: u64 = 20;

/// `CullParams` in `shaders/common/cull.glsl`.
#[repr(C)]
#[derive(Debug, Clone, Copy, bytemuck::Pod, bytemuck::Zeroable)]
struct CullParams {
    view_proj: [[f32; 4]; 4],
    eye_near: [f32; 4],
    forward: [f32; 4],
    size_count: [u32; 4],
    level: [[u32; 4]; MAX_LEVELS],
    src: u64,
    list: u64,
    visible: u64,
    draws: u64,
    pyramid: u64,
    origins: u64,
}

#[repr(C)]
#[derive(Debug, Clone, Copy, bytemuck::Pod, bytemuck::Zeroable)]
struct CullPush {
    params: u64,
    phase: u32,
    box_bounds: u32,
    keep_origins: u32,
    _pad: u32,
}

#[repr(C)]
#[derive(Debug, Clone, Copy, bytemuck::Pod, bytemuck::Zeroable)]
struct PyramidPush {
    src: u64,
    dst: u64,
    src_size: [u32; 2],
    dst_size: [u32; 2],
}

/// Offset (in floats), width and height of each pyramid level; level 0 is the frame.
fn pyramid_levels(size: (u32, u32)) -> Vec<(u32, u32, u32)> {
    let mut levels = vec![(0, size.0, size.1)];
    let mut offset = size.0 * size.1;
    let (mut w, mut h) = size;
    while (w > 1 || h > 1) && levels.len() < MAX_LEVELS {
        w = w.div_ceil(2);
        h = h.div_ceil(2);
        levels.push((offset, w, h));
        offset += w * h;
    }
    levels
}

/// Two-phase GPU occlusion culling: the cull and pyramid pipelines, the depth pyramid, the
/// visibility and draw-list buffers (see the module docs).
pub struct OcclusionCuller {
    cull: Pipeline,
    reduce: Pipeline,
    params: Buffer,
    visible: Buffer,
    /// Copies of the records to draw: the early pass's from the front, the late pass's from
    /// the back (disjoint: a glyph is in at most one).
    pub list: Buffer,
    /// The two indirect draw commands.
    pub draws: Buffer,
    /// With effects: each slot's record index (4 bytes per glyph, beside `list`), made the
    /// first time effects are drawn with culling.
    origins: Option<Buffer>,
    pyramid: Buffer,
    levels: Vec<(u32, u32, u32)>,
    count: u32,
    /// The visibility flags hold no history yet (new, or the target was resized).
    fresh: Cell<bool>,
}

fn storage_usage() -> vk::BufferUsageFlags {
    vk::BufferUsageFlags::STORAGE_BUFFER
        | vk::BufferUsageFlags::SHADER_DEVICE_ADDRESS
        | vk::BufferUsageFlags::TRANSFER_DST
}

fn pyramid_buffer(ctx: &Arc<Context>, levels: &[(u32, u32, u32)]) -> Result<Buffer> {
    let floats = levels.last().map_or(1, |&(o, w, h)| o + w * h);
    Buffer::new(
        ctx,
        "occlusion depth pyramid",
        floats as u64 * 4,
        storage_usage(),
        MemoryLocation::GpuOnly,
    )
}

impl OcclusionCuller {
    /// `ctx.info.occlusion_culling` must hold (the renderer checks it). The test is built for
    /// `projection`.
    pub fn new(
        ctx: &Arc<Context>,
        glyphs: u32,
        size: (u32, u32),
        projection: Projection,
    ) -> Result<Self> {
        let cull = Pipeline::compute(
            ctx,
            "occlusion cull",
            "occlusion_cull.comp",
            &[],
            std::mem::size_of::<CullPush>() as u32,
            &[],
            projection == Projection::Orthographic,
        )?;
        let reduce = Pipeline::compute(
            ctx,
            "depth pyramid level",
            "depth_pyramid.comp",
            &[],
            std::mem::size_of::<PyramidPush>() as u32,
            &[],
            false,
        )?;
        let n = glyphs.max(1) as u64;
        let levels = pyramid_levels(size);
        Ok(OcclusionCuller {
            cull,
            reduce,
            params: Buffer::new(
                ctx,
                "occlusion cull parameters",
                std::mem::size_of::<CullParams>() as u64,
                storage_usage(),
                MemoryLocation::GpuOnly,
            )?,
            visible: Buffer::new(
                ctx,
                "occlusion visibility flags",
                n * 4,
                storage_usage(),
                MemoryLocation::GpuOnly,
            )?,
            list: Buffer::new(
                ctx,
                "occlusion draw list",
                n * crate::scene::ELLIPSOID_INSTANCE_BYTES as u64,
                storage_usage() | vk::BufferUsageFlags::VERTEX_BUFFER,
                MemoryLocation::GpuOnly,
            )?,
            // Host-visible (40 bytes): `drawn` reads the last frame's counts.
            draws: Buffer::new(
                ctx,
                "occlusion draw commands",
                DRAWS_BYTES,
                storage_usage() | vk::BufferUsageFlags::INDIRECT_BUFFER,
                MemoryLocation::GpuToCpu,
            )?,
            pyramid: pyramid_buffer(ctx, &levels)?,
            origins: None,
            levels,
            count: glyphs,
            fresh: Cell::new(true),
        })
    }

    /// Follows a resized target; the history is dropped (the next frame draws all late).
    pub fn resize(&mut self, ctx: &Arc<Context>, size: (u32, u32)) -> Result<()> {
        let levels = pyramid_levels(size);
        if levels[0] != self.levels[0] {
            self.pyramid = pyramid_buffer(ctx, &levels)?;
            self.levels = levels;
            self.fresh.set(true);
        }
        Ok(())
    }

    /// Keeps each listed copy's record index from now on (for effects), in a buffer made once.
    pub fn keep_origins(&mut self, ctx: &Arc<Context>) -> Result<()> {
        if self.origins.is_none() {
            self.origins = Some(Buffer::new(
                ctx,
                "occlusion draw list's record indices",
                self.count.max(1) as u64 * 4,
                storage_usage() | vk::BufferUsageFlags::VERTEX_BUFFER,
                MemoryLocation::GpuOnly,
            )?);
        }
        Ok(())
    }

    /// Each listed copy's record index (after `keep_origins`): the second vertex stream of the
    /// listed draws with effects.
    pub fn origins(&self) -> Option<&Buffer> {
        self.origins.as_ref()
    }

    /// Glyphs drawn by the early and the late pass of the last finished frame.
    pub fn drawn(&self) -> Result<(u32, u32)> {
        let bytes = self.draws.read()?;
        let word =
            |k: usize| u32::from_ne_bytes([bytes[k], bytes[k + 1], bytes[k + 2], bytes[k + 3]]);
        Ok((word(4), word(24)))
    }

    /// The pyramid's level 0: where the early pass's depth is copied.
    pub fn depth_buffer(&self) -> &Buffer {
        &self.pyramid
    }

    fn params(&self, frame: &FrameConstants, glyphs: &InstanceBuffer) -> CullParams {
        let mut level = [[0u32; 4]; MAX_LEVELS];
        for (l, &(o, w, h)) in level.iter_mut().zip(&self.levels) {
            *l = [o, w, h, 0];
        }
        let (w, h) = (self.levels[0].1, self.levels[0].2);
        CullParams {
            view_proj: frame.view_proj,
            eye_near: frame.eye_near,
            forward: [frame.forward[0], frame.forward[1], frame.forward[2], 0.0],
            size_count: [w, h, self.count, self.levels.len() as u32],
            level,
            src: glyphs.buffer.device_address(),
            list: self.list.device_address(),
            visible: self.visible.device_address(),
            draws: self.draws.device_address(),
            pyramid: self.pyramid.device_address(),
            origins: self.origins.as_ref().map_or(0, |b| b.device_address()),
        }
    }

    /// Before rendering: lists the glyphs visible last frame for the early draw, whose
    /// proxy or mesh has `index_count` indices.
    pub fn record_early(
        &self,
        enc: &mut Encoder<'_>,
        frame: &FrameConstants,
        glyphs: &InstanceBuffer,
        index_count: u32,
    ) {
        use vk::{AccessFlags2 as A, PipelineStageFlags2 as S};
        let mut enc = enc.label("occlusion cull: early");
        // The last frame's draws and culls are done with these buffers.
        enc.memory_barrier(
            (
                S::COMPUTE_SHADER | S::VERTEX_ATTRIBUTE_INPUT | S::DRAW_INDIRECT,
                A::SHADER_STORAGE_READ
                    | A::SHADER_STORAGE_WRITE
                    | A::VERTEX_ATTRIBUTE_READ
                    | A::INDIRECT_COMMAND_READ,
            ),
            (S::ALL_TRANSFER, A::TRANSFER_WRITE),
        );
        if self.fresh.replace(false) {
            enc.fill_buffer(&self.visible, 0);
        }
        let params = self.params(frame, glyphs);
        enc.update_buffer(&self.params, bytemuck::bytes_of(&params));
        let draws: [u32; 10] = [index_count, 0, 0, 0, 0, index_count, 0, 0, 0, self.count];
        enc.update_buffer(&self.draws, bytemuck::cast_slice(&draws));
        enc.memory_barrier(
            (S::ALL_TRANSFER, A::TRANSFER_WRITE),
            (
                S::COMPUTE_SHADER,
                A::SHADER_STORAGE_READ | A::SHADER_STORAGE_WRITE,
            ),
        );
        self.dispatch_cull(&mut enc, 0, false);
    }

    /// After the early draw and `RenderTarget::copy_depth` into `depth_buffer`: builds the
    /// pyramid and lists the newly visible glyphs for the late draw. `box_bounds`: the method
    /// draws beyond the ellipsoid, up to the glyph's box (bare boxes, superquadrics).
    pub fn record_late(&self, enc: &mut Encoder<'_>, box_bounds: bool) {
        use vk::{AccessFlags2 as A, PipelineStageFlags2 as S};
        let mut enc = enc.label("occlusion cull: pyramid and late");
        enc.memory_barrier(
            (S::COPY, A::TRANSFER_WRITE),
            (S::COMPUTE_SHADER, A::SHADER_STORAGE_READ),
        );
        let base = self.pyramid.device_address();
        for pair in self.levels.windows(2) {
            let ((so, sw, sh), (d_o, dw, dh)) = (pair[0], pair[1]);
            let push = PyramidPush {
                src: base + so as u64 * 4,
                dst: base + d_o as u64 * 4,
                src_size: [sw, sh],
                dst_size: [dw, dh],
            };
            enc.dispatch(&self.reduce, &push, (dw * dh).div_ceil(64).min(65535));
            enc.memory_barrier(
                (S::COMPUTE_SHADER, A::SHADER_STORAGE_WRITE),
                (S::COMPUTE_SHADER, A::SHADER_STORAGE_READ),
            );
        }
        // The early draw has read its commands and records before the late list is written.
        enc.memory_barrier(
            (
                S::VERTEX_ATTRIBUTE_INPUT | S::DRAW_INDIRECT,
                A::VERTEX_ATTRIBUTE_READ | A::INDIRECT_COMMAND_READ,
            ),
            (
                S::COMPUTE_SHADER,
                A::SHADER_STORAGE_READ | A::SHADER_STORAGE_WRITE,
            ),
        );
        self.dispatch_cull(&mut enc, 1, box_bounds);
    }

    fn dispatch_cull(&self, enc: &mut Encoder<'_>, phase: u32, box_bounds: bool) {
        use vk::{AccessFlags2 as A, PipelineStageFlags2 as S};
        let push = CullPush {
            params: self.params.device_address(),
            phase,
            box_bounds: box_bounds as u32,
            keep_origins: self.origins.is_some() as u32,
            _pad: 0,
        };
        enc.dispatch(&self.cull, &push, self.count.div_ceil(64));
        enc.memory_barrier(
            (S::COMPUTE_SHADER, A::SHADER_STORAGE_WRITE),
            (
                S::VERTEX_ATTRIBUTE_INPUT | S::DRAW_INDIRECT | S::COMPUTE_SHADER | S::HOST,
                A::VERTEX_ATTRIBUTE_READ
                    | A::INDIRECT_COMMAND_READ
                    | A::SHADER_STORAGE_READ
                    | A::HOST_READ,
            ),
        );
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pyramid_levels_halve_up_to_one_texel() {
        let l = pyramid_levels((500, 300));
        assert_eq!(l[0], (0, 500, 300));
        assert_eq!(l[1], (150_000, 250, 150));
        assert_eq!(l[2].1, 125);
        assert_eq!(
            *l.last().map(|(_, w, h)| (w, h)).as_ref().unwrap(),
            (&1, &1)
        );
        // Each level texel covers 2^k pixels: enough levels that one texel covers the frame.
        assert!(1u32 << (l.len() - 1) >= 500);
        for c in ["none", "frustum", "occlusion"] {
            assert_eq!(Culling::parse(c).unwrap().name(), c);
        }
        assert!(Culling::parse("hiz").is_none());
    }
}
