//! Antialiasing (`--effects aa`): silhouette pixels cast again, exactly, with several shaded
//! samples each (README, "Effects").
//!
//! 1. The sdf and analytic glyph pass, built with `EFFECT_AA`, records per pixel the glyph its
//!    centre sees: a 64-bit `atomicMax` of (reversed-Z depth ‖ record index + 1) into a
//!    visibility buffer, 8 bytes per pixel (the splat path's encoding), beside its colour.
//! 2. After the ellipsoids (the rendering ended and resumed, so the words are complete), a
//!    full-screen pass (`antialias_resolve.frag`) leaves every pixel whose 3×3 neighbourhood
//!    holds one glyph, or none, as drawn: silhouettes are convex, so the glyph covering the
//!    nine centres covers the pixel. Each other pixel is a silhouette pixel: N rays through it
//!    are intersected exactly with the neighbourhood's glyphs, each sample's nearest hit shaded
//!    as the glyph pass shades it (ambient occlusion and shadows included), the background
//!    where none is hit, and the mean written. Every sample finds its own nearest surface, so
//!    edges over the background, over other glyphs and where glyphs cut each other blend
//!    right with no sorting and no second layer stored.
//! 3. Cones and the orientation letters are drawn after it, not antialiased.
//!
//! Nothing of this exists without `aa`: no buffer, pipeline, atomic or shader variant.

use std::sync::Arc;

use ash::vk;
use gpu_allocator::MemoryLocation;

use super::effect_maps::EffectMaps;
use super::instances::InstanceBuffer;
use super::target::{Attachments, DEPTH_FORMAT};
use super::FRONT_FACE;
use crate::error::{Error, Result};
use crate::scene::camera::Projection;
use crate::scene::effects::Effects;
use crate::scene::{Camera, FrameConstants};
use crate::vk::command::{Encoder, RenderPass};
use crate::vk::pipeline::{GraphicsPipelineDesc, Pipeline, SpecValue};
use crate::vk::{Buffer, Context};

/// What the resolve pushes (`antialias_resolve.frag`, `Resolve`): everything it reads per frame.
#[repr(C)]
#[derive(Debug, Clone, Copy, bytemuck::Pod, bytemuck::Zeroable)]
pub struct ResolvePush {
    /// Eye relative to the scene origin, near-plane distance.
    pub eye_near: [f32; 4],
    /// Unit view direction; w: the target's width (u32 bits).
    pub forward: [f32; 4],
    /// World extent of one NDC unit along x at view depth 1 (perspective) or anywhere
    /// (orthographic); w: the height (u32 bits).
    pub right: [f32; 4],
    /// The same along y; w: samples per silhouette pixel (u32 bits).
    pub up: [f32; 4],
    /// Background colour; w: the effect maps' resolution (u32 bits, 0 without maps).
    pub background: [f32; 4],
    /// Device address of the ellipsoid records.
    pub instances: u64,
    /// Device address of the visibility words.
    pub visibility: u64,
    /// Device address of the effect maps (0 without ambient occlusion and shadows).
    pub maps: u64,
}

/// One resolve pipeline: for the map effects (ambient occlusion, shadows) it shades with and
/// its samples per pixel (a specialisation constant: its loop unrolls).
struct Resolve {
    maps: Effects,
    samples: u32,
    pipeline: Pipeline,
}

/// The visibility words and the resolve pipelines of one target.
pub struct AntialiasPass {
    visibility: Buffer,
    size: (u32, u32),
    resolves: Vec<Resolve>,
    attachments: Attachments,
    projection: Projection,
}

fn visibility_buffer(ctx: &Arc<Context>, size: (u32, u32)) -> Result<Buffer> {
    let bytes = size.0 as u64 * size.1 as u64 * 8;
    Buffer::new(
        ctx,
        "antialiasing visibility words",
        bytes,
        vk::BufferUsageFlags::STORAGE_BUFFER
            | vk::BufferUsageFlags::SHADER_DEVICE_ADDRESS
            | vk::BufferUsageFlags::TRANSFER_DST,
        MemoryLocation::GpuOnly,
    )
}

impl AntialiasPass {
    /// The visibility words for a target of `size`, with `attachments`, for `projection`.
    pub fn new(
        ctx: &Arc<Context>,
        size: (u32, u32),
        attachments: Attachments,
        projection: Projection,
    ) -> Result<Self> {
        if !ctx.info.antialiasing {
            return Err(Error::MissingFeature(format!(
                "--effects aa needs bufferDeviceAddress, shaderInt64, shaderBufferInt64Atomics \
                 and fragmentStoresAndAtomics (device {})",
                ctx.info.name
            )));
        }
        Ok(AntialiasPass {
            visibility: visibility_buffer(ctx, size)?,
            size,
            resolves: Vec::new(),
            attachments,
            projection,
        })
    }

    /// Builds the resolve for `effects`' map effects and samples, once.
    pub fn prepare(&mut self, ctx: &Arc<Context>, effects: Effects) -> Result<()> {
        let (maps, samples) = resolve_key(effects);
        if self
            .resolves
            .iter()
            .any(|r| r.maps == maps && r.samples == samples)
        {
            return Ok(());
        }
        let mut defines = self.attachments.defines().to_vec();
        defines.extend(maps.shader_defines());
        let pipeline = Pipeline::graphics(
            ctx,
            &GraphicsPipelineDesc {
                name: &format!("antialiasing resolve, {samples} samples ({maps})"),
                vertex_shader: "fullscreen.vert",
                fragment_shader: "antialias_resolve.frag",
                defines: &defines,
                bindings: &[],
                attributes: &[],
                cull: vk::CullModeFlags::NONE,
                front_face: FRONT_FACE,
                // Every pixel it keeps gets back the depth it had (the centre's).
                depth_compare: vk::CompareOp::ALWAYS,
                color_formats: self.attachments.formats(),
                depth_format: DEPTH_FORMAT,
                push_constant_size: std::mem::size_of::<ResolvePush>() as u32,
                specialization: &[SpecValue::U32(samples)],
                orthographic: self.projection == Projection::Orthographic,
                overlay: true,
            },
        )?;
        self.resolves.push(Resolve {
            maps,
            samples,
            pipeline,
        });
        Ok(())
    }

    /// Follows a resized target (the device must be done with the old buffer).
    pub fn resize(&mut self, ctx: &Arc<Context>, size: (u32, u32)) -> Result<()> {
        if size != self.size {
            self.visibility = visibility_buffer(ctx, size)?;
            self.size = size;
        }
        Ok(())
    }

    /// Names of the resolve pipelines built.
    pub fn pipeline_names(&self) -> Vec<String> {
        self.resolves
            .iter()
            .map(|r| format!("antialiasing resolve, {} samples ({})", r.samples, r.maps))
            .collect()
    }

    /// Device address of the visibility words (the glyph pass's `aa_vis`).
    pub fn visibility_address(&self) -> u64 {
        self.visibility.device_address()
    }

    /// Clears the visibility words before the glyph pass (outside rendering), after the
    /// previous frame's resolve has read them.
    pub fn record_clear(&self, enc: &mut Encoder<'_>) {
        use vk::{AccessFlags2 as A, PipelineStageFlags2 as S};
        enc.memory_barrier(
            (
                S::FRAGMENT_SHADER,
                A::SHADER_STORAGE_READ | A::SHADER_STORAGE_WRITE,
            ),
            (S::ALL_TRANSFER, A::TRANSFER_WRITE),
        );
        enc.fill_buffer(&self.visibility, 0);
        enc.memory_barrier(
            (S::ALL_TRANSFER, A::TRANSFER_WRITE),
            (
                S::FRAGMENT_SHADER,
                A::SHADER_STORAGE_READ | A::SHADER_STORAGE_WRITE,
            ),
        );
    }

    /// Between the glyph pass's rendering and the resolve's (outside rendering): the atomics
    /// and depth writes done before the resolve reads and writes.
    pub fn record_barrier(&self, enc: &mut Encoder<'_>) {
        use vk::{AccessFlags2 as A, PipelineStageFlags2 as S};
        let tests = S::EARLY_FRAGMENT_TESTS | S::LATE_FRAGMENT_TESTS;
        enc.memory_barrier(
            (
                S::FRAGMENT_SHADER | tests,
                A::SHADER_STORAGE_WRITE | A::DEPTH_STENCIL_ATTACHMENT_WRITE,
            ),
            (
                S::FRAGMENT_SHADER | tests,
                A::SHADER_STORAGE_READ
                    | A::DEPTH_STENCIL_ATTACHMENT_READ
                    | A::DEPTH_STENCIL_ATTACHMENT_WRITE,
            ),
        );
    }

    /// The resolve, inside the resumed rendering: `samples` per silhouette pixel, shaded with
    /// `effects`' map effects (whose maps are `maps`). `prepare(effects)` must have run.
    #[allow(clippy::too_many_arguments)]
    pub fn draw(
        &self,
        pass: &mut RenderPass<'_, '_>,
        camera: &Camera,
        frame: &FrameConstants,
        glyphs: &InstanceBuffer,
        effects: Effects,
        maps: Option<&EffectMaps>,
    ) {
        let (key, samples) = resolve_key(effects);
        let Some(resolve) = self
            .resolves
            .iter()
            .find(|r| r.maps == key && r.samples == samples)
        else {
            return;
        };
        let push = resolve_push(camera, frame, self.size, samples, glyphs, self, maps);
        pass.bind_pipeline(&resolve.pipeline, &push)
            .vertices_instanced(3, 1);
    }
}

/// What a resolve pipeline is built for: the map effects, and the samples per pixel.
fn resolve_key(effects: Effects) -> (Effects, u32) {
    let maps = Effects {
        ao: effects.ao,
        shadows: effects.shadows,
        ..Effects::NONE
    };
    (maps, effects.aa.unwrap_or(Effects::DEFAULT_AA_SAMPLES))
}

/// The resolve's constants: the camera's ray basis at the frame's f32 origin.
fn resolve_push(
    camera: &Camera,
    frame: &FrameConstants,
    size: (u32, u32),
    samples: u32,
    glyphs: &InstanceBuffer,
    aa: &AntialiasPass,
    maps: Option<&EffectMaps>,
) -> ResolvePush {
    let (f, r, u) = camera.basis();
    let (w, h) = (size.0 as f64, size.1 as f64);
    let half_y = match camera.projection {
        Projection::Perspective => (camera.fov_y_deg.to_radians() * 0.5).tan(),
        Projection::Orthographic => 0.5 * camera.ortho_height(),
    };
    let half_x = half_y * w / h;
    let v4 = |v: glam::DVec3, bits: u32| [v.x as f32, v.y as f32, v.z as f32, f32::from_bits(bits)];
    let bg = frame.background;
    ResolvePush {
        eye_near: frame.eye_near,
        forward: v4(f, size.0),
        right: v4(r * half_x, size.1),
        up: v4(u * half_y, samples),
        background: [
            bg[0],
            bg[1],
            bg[2],
            f32::from_bits(maps.map_or(0, |m| m.resolution)),
        ],
        instances: glyphs.buffer.device_address(),
        visibility: aa.visibility_address(),
        maps: maps.map_or(0, |m| m.address()),
    }
}
