//! The compute visibility path, method `splat`: each pixel shaded once.
//!
//! 1. A compute pass, one invocation per glyph, bounds the glyph's projected silhouette (the
//!    exact bounding rectangle of the projected quadric), tests the pixel centres inside it
//!    exactly (ray ∩ ellipsoid; `splat:march=sdf` sphere-traces the paper's SDF instead) and
//!    keeps the nearest hit per pixel with a 64-bit `atomicMax` of (reversed-Z depth ‖ glyph
//!    + 1) in a visibility buffer.
//! 2. A full-screen pass shades each covered pixel once and writes its colour and exact depth.
//! 3. Glyphs whose rectangle is larger than `max_area` pixels, or that the near plane cuts (the
//!    eye inside or beside them), were listed by the compute pass instead: they are drawn in
//!    the same frame as tight quad proxies (one indirect draw), depth-tested against the
//!    resolved depth. So a zoomed-in view costs what the raster method costs, never much more.
//!
//! 4. With ambient occlusion and/or shadows (`--effects ao,shadows`), both halves (and the
//!    debug attachment's resolve) scale each hit's colour by the glyph's effect map at the hit,
//!    as the raster methods do (render::effect_maps): the splat shades every hit it tests, so
//!    the effects cost one map lookup per splatted pixel test that hits. With antialiasing
//!    (`aa`) each hit also records (depth ‖ glyph) in antialiasing's visibility words, as the
//!    raster methods' fragments do, and the silhouette listing and shading follow
//!    (render::antialias). The effects' addresses ride in the raster list's header: both
//!    halves' push constants are full.
//!
//! Device memory beyond the 32-byte records: 8 bytes per pixel (visibility buffer), 4 bytes per
//! glyph for the raster list (only while the method is prepared) after its 32-byte header, 4 bytes
//! per 16×16-pixel tile.

use std::sync::Arc;

use ash::vk;
use gpu_allocator::MemoryLocation;

use super::box_proxy::QUAD_INDICES;
use super::effect_maps::{EffectFrameConstants, EffectMaps};
use super::instances::{upload_device_local, InstanceBuffer};
use super::method::{DistanceBound, SplatMarch, SplatSettings};
use super::target::{Attachments, DEPTH_FORMAT};
use super::FRONT_FACE;
use crate::error::{Error, Result};
use crate::scene::camera::Projection;
use crate::scene::effects::Effects;
use crate::scene::FrameConstants;
use crate::vk::command::{Encoder, RenderPass};
use crate::vk::pipeline::{GraphicsPipelineDesc, Pipeline};
use crate::vk::{Buffer, Context};

/// What the splat pass pushes (`shaders/common/splat.glsl`, `SplatPush`): everything it reads
/// per frame, in 128 bytes (every device's minimum maxPushConstantsSize, and lavapipe's
/// maximum). Push constants are uniform loads; read through a buffer address, lavapipe loads
/// each value once per lane, which was most of a glyph's set-up.
#[repr(C)]
#[derive(Debug, Clone, Copy, bytemuck::Pod, bytemuck::Zeroable)]
pub struct SplatPush {
    /// Rows 0, 1 and 3 of the view-projection matrix (row 2 is constant for the reversed-Z
    /// infinite projection; row 3's xyz is the unit forward direction). Orthographic: rows 0, 1
    /// and 2 (row 3 is constant there, row 2 the affine depth).
    pub view_proj_rows: [[f32; 4]; 3],
    /// Eye position (world, relative to the scene origin) and the near-plane distance.
    pub eye_near: [f32; 4],
    /// Background colour (rgb, linear); alpha: with effects, the maps' resolution (u32 bits).
    pub background: [f32; 4],
    /// Width, height, glyph count, largest rectangle (pixels) splatted rather than rasterised.
    pub size_count: [u32; 4],
    /// Device address of the ellipsoid records.
    pub instances: u64,
    /// Device address of the per-pixel visibility buffer (64-bit depth|index words).
    pub visibility: u64,
    /// Device address of the raster list (indirect command, the effect maps' address, glyph
    /// indices).
    pub raster: u64,
    /// One u32 flag per 16×16-pixel tile that a splatted rectangle reaches.
    pub tiles: u64,
}

/// What the resolve pass pushes (`shaders/splat_resolve.frag`): all it reads per frame, so
/// that nothing uniform is loaded through a buffer per pixel.
#[repr(C)]
#[derive(Debug, Clone, Copy, bytemuck::Pod, bytemuck::Zeroable)]
struct ResolveFrame {
    /// As [`SplatPush::view_proj_rows`] (16 bytes fewer than the matrix: room for the maps).
    view_proj_rows: [[f32; 4]; 3],
    eye_near: [f32; 4],
    background: [f32; 4],
    size: [u32; 2],
    visibility: u64,
    instances: u64,
    tiles: u64,
    /// The effect maps (read only by the debug attachment's resolve, which shades), or 0.
    effect_maps: u64,
}

/// What the raster half pushes: the usual frame constants, then where its glyphs are (the
/// records, and the list the splat made).
#[repr(C)]
#[derive(Debug, Clone, Copy, bytemuck::Pod, bytemuck::Zeroable)]
struct SplatFrame {
    frame: FrameConstants,
    instances: u64,
    raster: u64,
}

/// The raster list's header (splat.glsl, `RasterList`): the indirect command, a reserved word,
/// the effect maps' and the antialiasing words' addresses.
const LIST_HEADER_BYTES: u64 = 40;

/// Glyphs per compute work group of the splat (one per invocation: shaders/ellipsoid_splat.comp).
const GLYPHS_PER_GROUP: u32 = 64;

/// The `splat` method: the compute splat and its visibility buffer, the resolve pass and the
/// quad pass for the large glyphs.
pub struct SplatPass {
    /// The settings this pass was built for.
    pub settings: SplatSettings,
    /// The effects its shaders apply (a shader variant).
    pub effects: Effects,
    splat: Pipeline,
    resolve: Pipeline,
    raster: Pipeline,
    quad_indices: Buffer,
    visibility: Buffer,
    tiles: Buffer,
    raster_list: Buffer,
    size: (u32, u32),
    /// Built for an orthographic camera (the push's third row is row 2, not 3).
    orthographic: bool,
}

fn storage_usage() -> vk::BufferUsageFlags {
    vk::BufferUsageFlags::STORAGE_BUFFER
        | vk::BufferUsageFlags::SHADER_DEVICE_ADDRESS
        | vk::BufferUsageFlags::TRANSFER_DST
}

/// Pixels per side of a resolve tile (`TILE` in the shaders).
const TILE: u32 = 16;

fn tile_count(size: (u32, u32)) -> u32 {
    size.0.div_ceil(TILE) * size.1.div_ceil(TILE)
}

fn tile_buffer(ctx: &Arc<Context>, size: (u32, u32)) -> Result<Buffer> {
    Buffer::new(
        ctx,
        "splat tile flags",
        tile_count(size) as u64 * 4,
        storage_usage(),
        MemoryLocation::GpuOnly,
    )
}

fn visibility_buffer(ctx: &Arc<Context>, size: (u32, u32)) -> Result<Buffer> {
    // The splat hands a rectangle's first pixel to its lanes as x | y << 16.
    if size.0 > u16::MAX as u32 || size.1 > u16::MAX as u32 {
        return Err(Error::Usage(format!(
            "method splat draws images of at most 65535 pixels per side, not {}x{}",
            size.0, size.1
        )));
    }
    Buffer::new(
        ctx,
        "splat visibility buffer",
        size.0 as u64 * size.1 as u64 * 8,
        storage_usage(),
        MemoryLocation::GpuOnly,
    )
}

impl SplatPass {
    /// The pipelines and buffers for `settings` at a target of `size`, for `projection`, with
    /// the `effects` of a shader variant.
    pub fn new(
        ctx: &Arc<Context>,
        settings: SplatSettings,
        effects: Effects,
        attachments: Attachments,
        size: (u32, u32),
        glyphs: u32,
        projection: Projection,
    ) -> Result<Self> {
        let orthographic = projection == Projection::Orthographic;
        if !ctx.info.compute_visibility {
            return Err(Error::MissingFeature(format!(
                "method splat needs bufferDeviceAddress, shaderInt64, shaderFloat64, \
                 shaderBufferInt64Atomics and subgroup shuffles in compute shaders (device {})",
                ctx.info.name
            )));
        }
        let label = match effects.any() {
            false => settings.label(),
            true => format!("{}, effects {effects}", settings.label()),
        };
        let mut defines: Vec<(&str, &str)> = attachments.defines().to_vec();
        defines.extend(effects.shader_defines());
        if settings.march == SplatMarch::Sdf {
            defines.push(("SPLAT_MARCH_SDF", "1"));
            defines.push((
                "SPLAT_MARCH_BOUND",
                match settings.bound {
                    DistanceBound::Directional => "0",
                    DistanceBound::Segment => "2",
                    DistanceBound::Lipschitz => {
                        return Err(Error::Usage(
                            "splat:march=sdf marches with bound=directional or segment".into(),
                        ))
                    }
                },
            ));
        }
        let splat = Pipeline::compute(
            ctx,
            &format!("splat: {label}"),
            "ellipsoid_splat.comp",
            &defines,
            std::mem::size_of::<SplatPush>() as u32,
            &[],
            orthographic,
        )?;
        let resolve_push = std::mem::size_of::<ResolveFrame>() as u32;
        let resolve = Pipeline::graphics(
            ctx,
            &GraphicsPipelineDesc {
                name: &format!("splat resolve: {label}"),
                vertex_shader: "splat_resolve.vert",
                fragment_shader: "splat_resolve.frag",
                defines: &defines,
                bindings: &[],
                attributes: &[],
                cull: vk::CullModeFlags::NONE,
                front_face: FRONT_FACE,
                depth_compare: vk::CompareOp::GREATER,
                color_formats: attachments.formats(),
                depth_format: DEPTH_FORMAT,
                push_constant_size: resolve_push,
                specialization: &[],
                orthographic,
                overlay: false,
                blended: false,
            },
        )?;
        defines.push(("SPLAT_PARAMS", "1"));
        defines.push(("LISTED_INSTANCES", "1"));
        // The listed glyphs are drawn in tight quads (the raster methods' default proxy).
        defines.push(("QUAD_PROXY", "1"));
        let push = std::mem::size_of::<SplatFrame>() as u32;
        let (fragment_shader, spec) = match settings.march {
            SplatMarch::Analytic => ("ellipsoid_analytic.frag", Vec::new()),
            SplatMarch::Sdf => (
                "ellipsoid_sdf.frag",
                super::spec_constants::SdfConstants::from(super::SdfSettings {
                    bound: settings.bound,
                    ..super::SdfSettings::default()
                })
                .values(),
            ),
        };
        let raster = Pipeline::graphics(
            ctx,
            &GraphicsPipelineDesc {
                name: &format!("splat raster half: {label}"),
                vertex_shader: "ellipsoid_quad.vert",
                fragment_shader,
                defines: &defines,
                bindings: &[],
                attributes: &[],
                cull: vk::CullModeFlags::NONE,
                front_face: FRONT_FACE,
                depth_compare: vk::CompareOp::GREATER,
                color_formats: attachments.formats(),
                depth_format: DEPTH_FORMAT,
                push_constant_size: push,
                specialization: &spec,
                orthographic,
                overlay: false,
                blended: false,
            },
        )?;
        let quad_indices = upload_device_local(
            ctx,
            "splat quad indices",
            bytemuck::cast_slice(&QUAD_INDICES),
            vk::BufferUsageFlags::INDEX_BUFFER,
        )?;
        let raster_list = Buffer::new(
            ctx,
            "splat raster list",
            LIST_HEADER_BYTES + 4 * glyphs.max(1) as u64,
            storage_usage() | vk::BufferUsageFlags::INDIRECT_BUFFER,
            MemoryLocation::GpuOnly,
        )?;
        Ok(SplatPass {
            settings,
            effects,
            splat,
            resolve,
            raster,
            quad_indices,
            visibility: visibility_buffer(ctx, size)?,
            tiles: tile_buffer(ctx, size)?,
            raster_list,
            size,
            orthographic,
        })
    }

    /// Follows a resized target (the device must be done with the old buffer).
    pub fn resize(&mut self, ctx: &Arc<Context>, size: (u32, u32)) -> Result<()> {
        if size != self.size {
            self.visibility = visibility_buffer(ctx, size)?;
            self.tiles = tile_buffer(ctx, size)?;
            self.size = size;
        }
        Ok(())
    }

    /// Device bytes this method adds to the records: per pixel and shared.
    pub fn extra_bytes(&self) -> (u64, u64) {
        (8, self.raster_list.size + self.tiles.size)
    }

    /// Rows 0, 1 and 3 (orthographic: 2) of the view-projection matrix.
    fn view_proj_rows(&self, frame: &FrameConstants) -> [[f32; 4]; 3] {
        let vp = glam::Mat4::from_cols_array_2d(&frame.view_proj);
        [
            vp.row(0).into(),
            vp.row(1).into(),
            vp.row(if self.orthographic { 2 } else { 3 }).into(),
        ]
    }

    /// `frame` for these shaders: with effects, the background's alpha carries the maps'
    /// resolution and the target's width (frame.glsl).
    fn with_effects(&self, frame: &FrameConstants, maps: Option<&EffectMaps>) -> FrameConstants {
        match self.effects.any() {
            true => EffectFrameConstants::new(frame, self.maps(maps), None, self.size.0).frame,
            false => *frame,
        }
    }

    /// `maps` where this pass reads them.
    fn maps<'m>(&self, maps: Option<&'m EffectMaps>) -> Option<&'m EffectMaps> {
        maps.filter(|_| self.effects.maps())
    }

    fn push(&self, frame: &FrameConstants, glyphs: &InstanceBuffer) -> SplatPush {
        let (w, h) = self.size;
        SplatPush {
            view_proj_rows: self.view_proj_rows(frame),
            eye_near: frame.eye_near,
            background: frame.background,
            size_count: [w, h, glyphs.count, self.settings.max_area_px],
            instances: glyphs.buffer.device_address(),
            visibility: self.visibility.device_address(),
            raster: self.raster_list.device_address(),
            tiles: self.tiles.device_address(),
        }
    }

    /// The compute half: clear, splat every glyph, list the large ones. Outside rendering.
    /// `maps`: the effect maps, `aa_words` antialiasing's visibility words (cleared before),
    /// for a pass built with those effects.
    pub fn record_compute(
        &self,
        enc: &mut Encoder<'_>,
        frame: &FrameConstants,
        glyphs: &InstanceBuffer,
        maps: Option<&EffectMaps>,
        aa_words: Option<u64>,
    ) {
        let frame = &self.with_effects(frame, maps);
        use vk::{AccessFlags2 as A, PipelineStageFlags2 as S};
        let mut enc = enc.label("splat");
        // The previous frame's passes are done reading these buffers before they are cleared.
        enc.memory_barrier(
            (
                S::COMPUTE_SHADER | S::VERTEX_SHADER | S::FRAGMENT_SHADER | S::DRAW_INDIRECT,
                A::SHADER_STORAGE_READ | A::SHADER_STORAGE_WRITE | A::INDIRECT_COMMAND_READ,
            ),
            (S::ALL_TRANSFER, A::TRANSFER_WRITE),
        );
        enc.fill_buffer(&self.visibility, 0);
        enc.fill_buffer(&self.tiles, 0);
        let maps = self.maps(maps).map_or(0, |m| m.address());
        let aa = aa_words.filter(|_| self.effects.aa.is_some()).unwrap_or(0);
        let header: [u32; 10] = [
            QUAD_INDICES.len() as u32,
            0,
            0,
            0,
            0,
            0,
            maps as u32,
            (maps >> 32) as u32,
            aa as u32,
            (aa >> 32) as u32,
        ];
        enc.update_buffer(&self.raster_list, bytemuck::cast_slice(&header));
        enc.memory_barrier(
            (S::ALL_TRANSFER, A::TRANSFER_WRITE),
            (
                S::COMPUTE_SHADER,
                A::SHADER_STORAGE_READ | A::SHADER_STORAGE_WRITE,
            ),
        );
        enc.dispatch(
            &self.splat,
            &self.push(frame, glyphs),
            glyphs.count.div_ceil(GLYPHS_PER_GROUP),
        );
        enc.memory_barrier(
            (
                S::COMPUTE_SHADER,
                A::SHADER_STORAGE_WRITE | A::SHADER_STORAGE_READ,
            ),
            (
                S::VERTEX_SHADER | S::FRAGMENT_SHADER | S::DRAW_INDIRECT,
                A::SHADER_STORAGE_READ | A::INDIRECT_COMMAND_READ,
            ),
        );
    }

    /// The graphics half, inside the target's rendering: resolve, then the listed glyphs.
    pub fn record_draw(
        &self,
        pass: &mut RenderPass<'_, '_>,
        frame: &FrameConstants,
        glyphs: &InstanceBuffer,
        maps: Option<&EffectMaps>,
    ) {
        let frame = &self.with_effects(frame, maps);
        let resolve = ResolveFrame {
            view_proj_rows: self.view_proj_rows(frame),
            eye_near: frame.eye_near,
            background: frame.background,
            size: [self.size.0, self.size.1],
            visibility: self.visibility.device_address(),
            instances: glyphs.buffer.device_address(),
            tiles: self.tiles.device_address(),
            effect_maps: self.maps(maps).map_or(0, |m| m.address()),
        };
        pass.bind_pipeline(&self.resolve, &resolve)
            .vertices_instanced(6, tile_count(self.size));
        let push = SplatFrame {
            frame: *frame,
            instances: glyphs.buffer.device_address(),
            raster: self.raster_list.device_address(),
        };
        pass.bind_pipeline(&self.raster, &push).indexed_indirect(
            (&self.quad_indices, vk::IndexType::UINT16),
            &self.raster_list,
        );
    }
}
