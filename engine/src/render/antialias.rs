//! Antialiasing (`--effects aa`): silhouette pixels cast again, exactly, with several shaded
//! samples each (README, "Antialiasing").
//!
//! 1. The sdf and analytic glyph pass, built with `EFFECT_AA`, records per pixel the glyph its
//!    centre sees: a 64-bit `atomicMax` of (reversed-Z depth ‖ record index + 1) into a
//!    visibility buffer, 8 bytes per pixel (the splat path's encoding), beside its colour.
//! 2. After the ellipsoids' rendering, a compute pass (`antialias_classify.comp`) lists the
//!    silhouette pixels: those whose 3×3 neighbourhood of centres sees more than one glyph,
//!    or glyph and background. A pixel whose nine centres see one glyph is left as drawn:
//!    silhouettes are convex, so that glyph covers the pixel.
//! 3. A second compute pass (`antialias_shade.comp`, dispatched indirectly: one group per 64
//!    listed pixels) intersects N rays through each listed pixel exactly with the glyphs of
//!    its neighbourhood, shades each sample's nearest hit as the glyph pass shades it
//!    (ambient occlusion and shadows included), the background where none is hit, and writes
//!    the mean into the colour target (a storage image for this). Every sample finds its own
//!    nearest surface, so edges over the background, over other glyphs and where glyphs cut
//!    each other blend right with no sorting and no second layer stored. Listing first keeps
//!    the costly part on full SIMD lanes of silhouette pixels only (on a CPU rasterizer a
//!    full-screen fragment pass ran it for the busiest lane of every stamp).
//! 4. Rendering resumes for the orientation letters.
//!
//! A scene's cones take part as glyphs of their own kind: drawn before the listing (their pass
//! built with `EFFECT_AA` records them too, their ids marked `AA_CONE`), and cast exactly
//! (ray ∩ double cone ∩ box) by a shading pass built with `AA_CONES`, only in scenes with cones.
//!
//! In a scene with a slice underlay the target is also copied once the underlay is drawn,
//! before the glyphs (4 bytes per pixel): what a sample that hits no glyph shows.
//!
//! Nothing of this exists without `aa`: no buffer, pipeline, atomic, storage usage or shader
//! variant.

use std::sync::Arc;

use ash::vk;
use gpu_allocator::MemoryLocation;

use super::effect_maps::EffectMaps;
use super::instances::InstanceBuffer;
use crate::error::{Error, Result};
use crate::scene::camera::Projection;
use crate::scene::effects::Effects;
use crate::scene::{Camera, FrameConstants};
use crate::vk::command::{Encoder, ImageTransition};
use crate::vk::descriptor::StorageImageSet;
use crate::vk::pipeline::{Pipeline, SpecValue};
use crate::vk::{Buffer, Context, Image};

/// Pixels of a row one listing invocation takes (`AA_RUN` in common/antialias.glsl).
const RUN: u32 = 8;

/// What the listing pass pushes (`antialias_classify.comp`).
#[repr(C)]
#[derive(Debug, Clone, Copy, bytemuck::Pod, bytemuck::Zeroable)]
struct ClassifyPush {
    /// Device address of the visibility words.
    ids: u64,
    /// Device address of the silhouette list.
    list: u64,
    /// The target's width and height.
    size: [u32; 2],
    /// The most shading groups to count (each then loops over its share of the list).
    max_groups: u32,
    _pad: u32,
}

/// What the shading pass pushes (`antialias_shade.comp`, `Shade`): everything it reads per
/// frame.
#[repr(C)]
#[derive(Debug, Clone, Copy, bytemuck::Pod, bytemuck::Zeroable)]
pub struct ShadePush {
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
    /// Device address of the silhouette list.
    pub list: u64,
    /// Device address of the colours behind the glyphs (RGBA8 per pixel: the slice
    /// underlay as drawn), 0 where the background colour is behind them.
    pub behind: u64,
    /// Device address of the cone records (0 in a scene without cones).
    pub cones: u64,
}

/// One shading pipeline: for the map effects (ambient occlusion, shadows) it shades with and
/// its samples per pixel (a specialisation constant: its loop unrolls).
struct Shade {
    maps: Effects,
    samples: u32,
    pipeline: Pipeline,
}

/// The visibility words, the silhouette list and the two passes of one target.
pub struct AntialiasPass {
    visibility: Buffer,
    silhouettes: Buffer,
    /// What the target shows before the glyphs are drawn, 4 bytes per pixel: only for
    /// scenes with a slice underlay (otherwise the background colour is behind every glyph).
    behind: Option<Buffer>,
    target: StorageImageSet,
    size: (u32, u32),
    classify: Pipeline,
    shades: Vec<Shade>,
    projection: Projection,
    /// The most groups the shading pass runs ([`shading_groups_cap`]).
    max_groups: u32,
    /// Whether the scene has cones (the shading passes are then built to cast them).
    cones: bool,
}

/// The most groups the shading pass is dispatched with. On a GPU, one per 64 listed pixels up
/// to 65,535 (the spec's minimum per dimension; the shader loops over the rest). On a CPU
/// driver, 8 per core: lavapipe pays a large set-up per group of this shader whatever the
/// group's work (measured on the FURY ROI slice, `bench --count-instructions`: one group per 64
/// listed pixels of a shading pass that returned at once cost 4.6e7 instructions, more than
/// the frame without antialiasing; 16 groups, each looping over its share, cut the whole frame
/// from 2.09e8 to 1.64e8 with the same image).
fn shading_groups_cap(ctx: &Context) -> u32 {
    if ctx.info.kind == "cpu" {
        let cores = std::thread::available_parallelism().map_or(2, |n| n.get()) as u32;
        (8 * cores).clamp(16, 65_535)
    } else {
        65_535
    }
}

fn pixels(size: (u32, u32)) -> u64 {
    size.0 as u64 * size.1 as u64
}

/// The per-pixel buffers: the visibility words (8 bytes per pixel), the silhouette list (its
/// 16-byte header, then room for every pixel: 4 bytes each) and, for a scene with an
/// `underlay`, the colours behind the glyphs (4 bytes per pixel).
fn buffers(
    ctx: &Arc<Context>,
    size: (u32, u32),
    underlay: bool,
) -> Result<(Buffer, Buffer, Option<Buffer>)> {
    use vk::BufferUsageFlags as U;
    let usage = U::STORAGE_BUFFER | U::SHADER_DEVICE_ADDRESS | U::TRANSFER_DST;
    let visibility = Buffer::new(
        ctx,
        "antialiasing visibility words",
        pixels(size) * 8,
        usage,
        MemoryLocation::GpuOnly,
    )?;
    let silhouettes = Buffer::new(
        ctx,
        "antialiasing silhouette list",
        16 + pixels(size) * 4,
        usage | U::INDIRECT_BUFFER,
        MemoryLocation::GpuOnly,
    )?;
    let behind = underlay
        .then(|| {
            Buffer::new(
                ctx,
                "antialiasing colours behind the glyphs",
                pixels(size) * 4,
                usage,
                MemoryLocation::GpuOnly,
            )
        })
        .transpose()?;
    Ok((visibility, silhouettes, behind))
}

impl AntialiasPass {
    /// The buffers and the listing pass for a target of `size` whose colour image is `color`
    /// (created with STORAGE usage), for `projection`; `underlay`: the scene draws a slice
    /// underlay behind its glyphs; `cones`: it has cones.
    pub fn new(
        ctx: &Arc<Context>,
        size: (u32, u32),
        color: &Image,
        projection: Projection,
        underlay: bool,
        cones: bool,
    ) -> Result<Self> {
        if !ctx.info.antialiasing {
            return Err(Error::MissingFeature(format!(
                "--effects aa needs bufferDeviceAddress, shaderInt64, shaderBufferInt64Atomics \
                 and fragmentStoresAndAtomics (device {})",
                ctx.info.name
            )));
        }
        let (visibility, silhouettes, behind) = buffers(ctx, size, underlay)?;
        let classify = Pipeline::compute(
            ctx,
            "antialiasing classify",
            "antialias_classify.comp",
            &[],
            std::mem::size_of::<ClassifyPush>() as u32,
            &[],
            false,
        )?;
        Ok(AntialiasPass {
            visibility,
            silhouettes,
            behind,
            target: StorageImageSet::new(ctx, "antialiasing colour target", color)?,
            size,
            classify,
            shades: Vec::new(),
            projection,
            max_groups: shading_groups_cap(ctx),
            cones,
        })
    }

    /// Builds the shading pass for `effects`' map effects and samples, once.
    pub fn prepare(&mut self, ctx: &Arc<Context>, effects: Effects) -> Result<()> {
        let (maps, samples) = shade_key(effects);
        if self
            .shades
            .iter()
            .any(|r| r.maps == maps && r.samples == samples)
        {
            return Ok(());
        }
        let mut defines = maps.shader_defines();
        if self.cones {
            defines.push(("AA_CONES", "1"));
        }
        let pipeline = Pipeline::compute_with_image(
            ctx,
            &self.shade_name(samples, maps),
            "antialias_shade.comp",
            &defines,
            std::mem::size_of::<ShadePush>() as u32,
            &[SpecValue::U32(samples)],
            self.projection == Projection::Orthographic,
            Some(&self.target),
        )?;
        self.shades.push(Shade {
            maps,
            samples,
            pipeline,
        });
        Ok(())
    }

    /// Follows a replaced target of `size` whose colour image is `color` (the device must be
    /// done with the old one).
    pub fn resize(&mut self, ctx: &Arc<Context>, size: (u32, u32), color: &Image) -> Result<()> {
        if size != self.size {
            (self.visibility, self.silhouettes, self.behind) =
                buffers(ctx, size, self.behind.is_some())?;
            self.size = size;
        }
        self.target.point_at(color);
        Ok(())
    }

    /// Names of the pipelines built.
    pub fn pipeline_names(&self) -> Vec<String> {
        std::iter::once("antialiasing classify".to_string())
            .chain(
                self.shades
                    .iter()
                    .map(|r| self.shade_name(r.samples, r.maps)),
            )
            .collect()
    }

    /// Where the target's colours behind the glyphs go (`RenderTarget::copy_color` once the
    /// underlay is drawn), for a scene with an underlay; `None`: the background colour is
    /// behind every glyph.
    pub fn behind(&self) -> Option<&Buffer> {
        self.behind.as_ref()
    }

    /// Device address of the visibility words (the glyph pass's `aa_vis`).
    pub fn visibility_address(&self) -> u64 {
        self.visibility.device_address()
    }

    /// Clears the visibility words and the silhouette list before the glyph pass (outside
    /// rendering), after the previous frame's passes have read them.
    pub fn record_clear(&self, enc: &mut Encoder<'_>) {
        use vk::{AccessFlags2 as A, PipelineStageFlags2 as S};
        let storage = A::SHADER_STORAGE_READ | A::SHADER_STORAGE_WRITE;
        enc.memory_barrier(
            (
                S::FRAGMENT_SHADER | S::COMPUTE_SHADER | S::DRAW_INDIRECT,
                storage | A::INDIRECT_COMMAND_READ,
            ),
            (S::ALL_TRANSFER, A::TRANSFER_WRITE),
        );
        enc.fill_buffer(&self.visibility, 0);
        // No group and no pixel listed yet: VkDispatchIndirectCommand {0, 1, 1}, count 0.
        enc.update_buffer(&self.silhouettes, bytemuck::bytes_of(&[0u32, 1, 1, 0]));
        enc.memory_barrier(
            (S::ALL_TRANSFER, A::TRANSFER_WRITE),
            (S::FRAGMENT_SHADER | S::COMPUTE_SHADER, storage),
        );
    }

    /// A shading pipeline's name.
    fn shade_name(&self, samples: u32, maps: Effects) -> String {
        let cones = if self.cones { ", cones" } else { "" };
        format!("antialiasing shade, {samples} samples ({maps}{cones})")
    }

    /// After the glyph pass's rendering has ended (the ellipsoids in `glyphs` and the cones in
    /// `cones` drawn, either absent): lists the silhouette pixels and shades
    /// them, `samples` each with `effects`' map effects (whose maps are `maps`), into `color`
    /// (the target's colour image, left in COLOR_ATTACHMENT_OPTIMAL for rendering to resume).
    /// `prepare(effects)` must have run.
    #[allow(clippy::too_many_arguments)]
    pub fn record_resolve(
        &self,
        enc: &mut Encoder<'_>,
        camera: &Camera,
        frame: &FrameConstants,
        glyphs: Option<&InstanceBuffer>,
        cones: Option<&InstanceBuffer>,
        effects: Effects,
        maps: Option<&EffectMaps>,
        color: &Image,
    ) {
        use vk::{AccessFlags2 as A, PipelineStageFlags2 as S};
        let (key, samples) = shade_key(effects);
        let Some(shade) = self
            .shades
            .iter()
            .find(|r| r.maps == key && r.samples == samples)
        else {
            return;
        };
        // The glyph fragments' atomics done before the listing reads them; the colour
        // attachment's writes before the shading overwrites silhouette pixels.
        enc.memory_barrier(
            (S::FRAGMENT_SHADER, A::SHADER_STORAGE_WRITE),
            (S::COMPUTE_SHADER, A::SHADER_STORAGE_READ),
        );
        enc.transition_images(&[ImageTransition {
            image: color.raw,
            aspect: vk::ImageAspectFlags::COLOR,
            from: vk::ImageLayout::COLOR_ATTACHMENT_OPTIMAL,
            to: vk::ImageLayout::GENERAL,
            src_stage: S::COLOR_ATTACHMENT_OUTPUT,
            src_access: A::COLOR_ATTACHMENT_WRITE,
            dst_stage: S::COMPUTE_SHADER,
            dst_access: A::SHADER_STORAGE_WRITE,
        }]);
        let classify = ClassifyPush {
            ids: self.visibility.device_address(),
            list: self.silhouettes.device_address(),
            size: [self.size.0, self.size.1],
            max_groups: self.max_groups,
            _pad: 0,
        };
        let runs = self.size.0.div_ceil(RUN) as u64 * self.size.1 as u64;
        let groups = runs.div_ceil(64);
        enc.dispatch(
            &self.classify,
            &classify,
            groups.min(u32::MAX as u64) as u32,
        );
        enc.memory_barrier(
            (S::COMPUTE_SHADER, A::SHADER_STORAGE_WRITE),
            (
                S::COMPUTE_SHADER | S::DRAW_INDIRECT,
                A::SHADER_STORAGE_READ | A::INDIRECT_COMMAND_READ,
            ),
        );
        let push = shade_push(
            camera,
            frame,
            self.size,
            samples,
            (glyphs, cones),
            self,
            maps,
        );
        enc.dispatch_indirect(&shade.pipeline, &push, &self.target, &self.silhouettes);
        enc.transition_images(&[ImageTransition {
            image: color.raw,
            aspect: vk::ImageAspectFlags::COLOR,
            from: vk::ImageLayout::GENERAL,
            to: vk::ImageLayout::COLOR_ATTACHMENT_OPTIMAL,
            src_stage: S::COMPUTE_SHADER,
            src_access: A::SHADER_STORAGE_WRITE,
            dst_stage: S::COLOR_ATTACHMENT_OUTPUT,
            dst_access: A::COLOR_ATTACHMENT_READ | A::COLOR_ATTACHMENT_WRITE,
        }]);
    }
}

/// What a shading pipeline is built for: the map effects, and the samples per pixel.
fn shade_key(effects: Effects) -> (Effects, u32) {
    let maps = Effects {
        ao: effects.ao,
        shadows: effects.shadows,
        ..Effects::NONE
    };
    (maps, effects.aa.unwrap_or(Effects::DEFAULT_AA_SAMPLES))
}

/// The shading pass's constants: the camera's ray basis at the frame's f32 origin; `glyphs`:
/// the ellipsoid and the cone records, where the scene has them.
fn shade_push(
    camera: &Camera,
    frame: &FrameConstants,
    size: (u32, u32),
    samples: u32,
    glyphs: (Option<&InstanceBuffer>, Option<&InstanceBuffer>),
    aa: &AntialiasPass,
    maps: Option<&EffectMaps>,
) -> ShadePush {
    let (f, r, u) = camera.basis();
    let (w, h) = (size.0 as f64, size.1 as f64);
    let half_y = match camera.projection {
        Projection::Perspective => (camera.fov_y_deg.to_radians() * 0.5).tan(),
        Projection::Orthographic => 0.5 * camera.ortho_height(),
    };
    let half_x = half_y * w / h;
    let v4 = |v: glam::DVec3, bits: u32| [v.x as f32, v.y as f32, v.z as f32, f32::from_bits(bits)];
    let bg = frame.background;
    ShadePush {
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
        instances: glyphs.0.map_or(0, |g| g.buffer.device_address()),
        visibility: aa.visibility_address(),
        maps: maps.map_or(0, |m| m.address()),
        list: aa.silhouettes.device_address(),
        behind: aa.behind.as_ref().map_or(0, |b| b.device_address()),
        cones: glyphs.1.map_or(0, |c| c.buffer.device_address()),
    }
}
