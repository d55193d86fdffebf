//! The offscreen render target: colour (RGBA8, linear) + depth (D32, reversed-Z), and the
//! read-back of both into host memory.

use std::path::Path;
use std::sync::Arc;

use ash::vk;
use gpu_allocator::MemoryLocation;

use crate::error::{Error, Result};
use crate::scene::camera::DepthMap;
use crate::vk::command::{Encoder, ImageTransition, RenderPass};
use crate::vk::{Buffer, Context, Image};

/// The colour attachment's format: 8-bit linear RGBA (what PNGs are written from).
pub const COLOR_FORMAT: vk::Format = vk::Format::R8G8B8A8_UNORM;
/// The depth attachment's format: 32-bit float, reversed-Z.
pub const DEPTH_FORMAT: vk::Format = vk::Format::D32_SFLOAT;
/// Per-pixel debug output (`debug_output()` in shaders/common/shading.glsl): the world normal
/// in octahedral encoding (xy), the marching steps (z) and the glyph's size (w).
pub const DEBUG_FORMAT: vk::Format = vk::Format::R32G32B32A32_SFLOAT;

/// Which colour attachments a target (and the pipelines drawing into it) have.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Attachments {
    /// Colour only (the bench, the viewer).
    Color,
    /// Colour plus the debug attachment, for `accuracy` and the stability tests: shaders are
    /// compiled with `DEBUG_OUTPUTS` and write normal and step count at location 1.
    ColorAndDebug,
}

impl Attachments {
    /// The colour attachments' formats, in location order.
    pub fn formats(self) -> &'static [vk::Format] {
        match self {
            Attachments::Color => &[COLOR_FORMAT],
            Attachments::ColorAndDebug => &[COLOR_FORMAT, DEBUG_FORMAT],
        }
    }

    /// The shader defines these attachments need.
    pub fn defines(self) -> &'static [(&'static str, &'static str)] {
        match self {
            Attachments::Color => &[],
            Attachments::ColorAndDebug => &[("DEBUG_OUTPUTS", "1")],
        }
    }
}

/// The offscreen target every method draws into, with host-visible read-back buffers.
pub struct RenderTarget {
    /// RGBA8 linear colour.
    pub color: Image,
    /// D32 reversed-Z depth.
    pub depth: Image,
    debug: Option<(Image, Buffer)>,
    /// Which colour attachments it has.
    pub attachments: Attachments,
    /// Whether compute shaders can write the colour image (STORAGE usage: antialiasing's
    /// shading pass); only targets that need it have it.
    pub storage: bool,
    color_readback: Buffer,
    depth_readback: Buffer,
}

/// A rendered image read back from the device.
#[derive(Debug, Clone)]
pub struct RenderedImage {
    /// Width in pixels.
    pub width: u32,
    /// Height in pixels.
    pub height: u32,
    /// RGBA8, row 0 at the top.
    pub rgba: Vec<u8>,
    /// Reversed-Z depth as `depth_map` encodes the view depth, 0 where nothing was drawn.
    pub depth: Vec<f32>,
    /// How `depth` encodes the view depth (near/z, or orthographic's affine map).
    pub depth_map: DepthMap,
    /// With [`Attachments::ColorAndDebug`]: per pixel the surface's world normal in octahedral
    /// encoding (xy), its marching steps (z) and its glyph's size (w), as [`DEBUG_FORMAT`]
    /// says; zeros where nothing was drawn.
    pub debug: Option<Vec<[f32; 4]>>,
}

impl RenderedImage {
    /// The colour of pixel (i, j) (column, row from the top).
    pub fn rgb(&self, i: u32, j: u32) -> [u8; 3] {
        let o = ((j * self.width + i) * 4) as usize;
        [self.rgba[o], self.rgba[o + 1], self.rgba[o + 2]]
    }

    /// Distance along the view direction at pixel (i, j); `None` where the background shows.
    pub fn view_depth(&self, i: u32, j: u32) -> Option<f64> {
        self.depth_map
            .view_depth(self.depth[(j * self.width + i) as usize])
    }

    /// The near-plane distance the depth is relative to.
    pub fn near(&self) -> f64 {
        self.depth_map.near()
    }

    /// Pixels whose colour differs from `background` (the coverage of the glyphs).
    pub fn coverage(&self, background: [f32; 3]) -> Vec<bool> {
        let bg = background.map(|x| (x.clamp(0.0, 1.0) * 255.0).round() as u8);
        self.rgba
            .chunks_exact(4)
            .map(|p| p[0] != bg[0] || p[1] != bg[1] || p[2] != bg[2])
            .collect()
    }

    /// Writes the image as an 8-bit RGBA PNG of the linear values (for measurement),
    /// atomically (whole or not at all).
    pub fn save_png(&self, path: &Path) -> Result<()> {
        self.save_png_encoded(path, PngEncoding::Linear)
    }

    /// [`save_png`](Self::save_png) with the colour values stored as `encoding` says.
    pub fn save_png_encoded(&self, path: &Path, encoding: PngEncoding) -> Result<()> {
        crate::files::write_atomic_with(path, |out| self.encode_png(path, out, encoding))
    }

    fn encode_png(
        &self,
        path: &Path,
        out: &mut dyn std::io::Write,
        encoding: PngEncoding,
    ) -> Result<()> {
        let mut encoder = png::Encoder::new(out, self.width, self.height);
        encoder.set_color(png::ColorType::Rgba);
        encoder.set_depth(png::BitDepth::Eight);
        let srgb_pixels;
        let pixels = match encoding {
            PngEncoding::Linear => &self.rgba,
            PngEncoding::Srgb => {
                encoder.set_source_srgb(png::SrgbRenderingIntent::Perceptual);
                let lut = srgb_lut();
                srgb_pixels = self
                    .rgba
                    .chunks_exact(4)
                    .flat_map(|p| {
                        [
                            lut[p[0] as usize],
                            lut[p[1] as usize],
                            lut[p[2] as usize],
                            p[3],
                        ]
                    })
                    .collect::<Vec<u8>>();
                &srgb_pixels
            }
        };
        let mut writer = encoder
            .write_header()
            .map_err(|e| Error::input(path, format!("writing PNG: {e}")))?;
        writer
            .write_image_data(pixels)
            .map_err(|e| Error::input(path, format!("writing PNG: {e}")))?;
        writer
            .finish()
            .map_err(|e| Error::input(path, format!("writing PNG: {e}")))
    }
}

/// How a PNG stores the rendered colours.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum PngEncoding {
    /// The linear 8-bit values as rendered (the default: what the tests and the accuracy
    /// tool measure); viewers show them darker than meant.
    #[default]
    Linear,
    /// sRGB-encoded (the IEC 61966-2-1 transfer function on each 8-bit value, with the PNG's
    /// sRGB chunk), for people looking at the picture; dark tones keep only the 8-bit linear
    /// steps they had.
    Srgb,
}

/// The sRGB transfer function on every 8-bit linear value, rounded.
pub fn srgb_lut() -> [u8; 256] {
    std::array::from_fn(|i| {
        let l = i as f64 / 255.0;
        let s = if l <= 0.003_130_8 {
            12.92 * l
        } else {
            1.055 * l.powf(1.0 / 2.4) - 0.055
        };
        (s * 255.0).round() as u8
    })
}

/// Checks an image size against the device before anything is allocated.
pub fn check_size(ctx: &Context, width: u32, height: u32) -> Result<()> {
    let max = ctx.info.max_image_dimension;
    if width == 0 || height == 0 {
        return Err(Error::Usage(format!(
            "image size {width}x{height}: both sides must be at least 1"
        )));
    }
    if width > max || height > max {
        return Err(Error::Usage(format!(
            "image size {width}x{height} exceeds the device limit of {max} pixels per side ({})",
            ctx.info.name
        )));
    }
    Ok(())
}

impl RenderTarget {
    /// A target of `width`×`height` (checked against the device's limit) with `attachments`.
    pub fn new(
        ctx: &Arc<Context>,
        width: u32,
        height: u32,
        attachments: Attachments,
    ) -> Result<Self> {
        Self::with_storage(ctx, width, height, attachments, false)
    }

    /// [`RenderTarget::new`], with a colour image compute shaders can write when `storage`.
    pub fn with_storage(
        ctx: &Arc<Context>,
        width: u32,
        height: u32,
        attachments: Attachments,
        storage: bool,
    ) -> Result<Self> {
        check_size(ctx, width, height)?;
        let extent = vk::Extent2D { width, height };
        let mut color_usage =
            vk::ImageUsageFlags::COLOR_ATTACHMENT | vk::ImageUsageFlags::TRANSFER_SRC;
        if storage {
            color_usage |= vk::ImageUsageFlags::STORAGE;
        }
        let color = Image::new_2d(
            ctx,
            "colour target",
            extent,
            COLOR_FORMAT,
            color_usage,
            vk::ImageAspectFlags::COLOR,
        )?;
        let depth = Image::new_2d(
            ctx,
            "depth target",
            extent,
            DEPTH_FORMAT,
            vk::ImageUsageFlags::DEPTH_STENCIL_ATTACHMENT | vk::ImageUsageFlags::TRANSFER_SRC,
            vk::ImageAspectFlags::DEPTH,
        )?;
        let pixels = width as u64 * height as u64 * 4;
        let color_readback = Buffer::new(
            ctx,
            "colour read-back",
            pixels,
            vk::BufferUsageFlags::TRANSFER_DST,
            MemoryLocation::GpuToCpu,
        )?;
        let depth_readback = Buffer::new(
            ctx,
            "depth read-back",
            pixels,
            vk::BufferUsageFlags::TRANSFER_DST,
            MemoryLocation::GpuToCpu,
        )?;
        let debug = match attachments {
            Attachments::Color => None,
            Attachments::ColorAndDebug => Some((
                Image::new_2d(
                    ctx,
                    "debug target",
                    extent,
                    DEBUG_FORMAT,
                    vk::ImageUsageFlags::COLOR_ATTACHMENT | vk::ImageUsageFlags::TRANSFER_SRC,
                    vk::ImageAspectFlags::COLOR,
                )?,
                Buffer::new(
                    ctx,
                    "debug read-back",
                    pixels * 4,
                    vk::BufferUsageFlags::TRANSFER_DST,
                    MemoryLocation::GpuToCpu,
                )?,
            )),
        };
        Ok(RenderTarget {
            color,
            depth,
            debug,
            attachments,
            storage,
            color_readback,
            depth_readback,
        })
    }

    /// The colour attachments in location order: colour, then debug if present.
    fn color_images(&self) -> impl Iterator<Item = &Image> {
        std::iter::once(&self.color).chain(self.debug.as_ref().map(|(image, _)| image))
    }

    /// Its size in pixels.
    pub fn extent(&self) -> vk::Extent2D {
        self.color.extent
    }

    /// Starts rendering into the target, cleared to `background` and depth 0 (reversed-Z).
    /// The previous contents are discarded (old layout UNDEFINED), after any earlier frame's
    /// attachment writes and read-back copies. The frames in flight share this target, so the
    /// transition (itself a write) waits for the previous frame's attachment writes and makes
    /// them available first (write-after-write; the newer validation layers check it).
    pub fn begin<'e, 'a>(
        &self,
        enc: &'e mut Encoder<'a>,
        background: [f32; 3],
    ) -> RenderPass<'e, 'a> {
        use vk::{AccessFlags2 as A, PipelineStageFlags2 as S};
        let mut transitions: Vec<ImageTransition> = self
            .color_images()
            .map(|image| ImageTransition {
                image: image.raw,
                aspect: vk::ImageAspectFlags::COLOR,
                from: vk::ImageLayout::UNDEFINED,
                to: vk::ImageLayout::COLOR_ATTACHMENT_OPTIMAL,
                src_stage: S::COLOR_ATTACHMENT_OUTPUT | S::COPY,
                src_access: A::COLOR_ATTACHMENT_WRITE,
                dst_stage: S::COLOR_ATTACHMENT_OUTPUT,
                dst_access: A::COLOR_ATTACHMENT_WRITE | A::COLOR_ATTACHMENT_READ,
            })
            .collect();
        transitions.push(ImageTransition {
            image: self.depth.raw,
            aspect: vk::ImageAspectFlags::DEPTH,
            from: vk::ImageLayout::UNDEFINED,
            to: vk::ImageLayout::DEPTH_ATTACHMENT_OPTIMAL,
            src_stage: S::EARLY_FRAGMENT_TESTS | S::LATE_FRAGMENT_TESTS | S::COPY,
            src_access: A::DEPTH_STENCIL_ATTACHMENT_WRITE,
            dst_stage: S::EARLY_FRAGMENT_TESTS | S::LATE_FRAGMENT_TESTS,
            dst_access: A::DEPTH_STENCIL_ATTACHMENT_WRITE | A::DEPTH_STENCIL_ATTACHMENT_READ,
        });
        enc.transition_images(&transitions);
        self.render(enc, vk::AttachmentLoadOp::CLEAR, background)
    }

    /// Begins dynamic rendering on the target's attachments (already in attachment layouts).
    fn render<'e, 'a>(
        &self,
        enc: &'e mut Encoder<'a>,
        load_op: vk::AttachmentLoadOp,
        background: [f32; 3],
    ) -> RenderPass<'e, 'a> {
        let extent = self.extent();
        let attachment = |view, clear: [f32; 4]| {
            vk::RenderingAttachmentInfo::default()
                .image_view(view)
                .image_layout(vk::ImageLayout::COLOR_ATTACHMENT_OPTIMAL)
                .load_op(load_op)
                .store_op(vk::AttachmentStoreOp::STORE)
                .clear_value(vk::ClearValue {
                    color: vk::ClearColorValue { float32: clear },
                })
        };
        let mut color_attachment = vec![attachment(
            self.color.view,
            [background[0], background[1], background[2], 1.0],
        )];
        if let Some((image, _)) = &self.debug {
            color_attachment.push(attachment(image.view, [0.0; 4]));
        }
        let depth_attachment = vk::RenderingAttachmentInfo::default()
            .image_view(self.depth.view)
            .image_layout(vk::ImageLayout::DEPTH_ATTACHMENT_OPTIMAL)
            .load_op(load_op)
            .store_op(vk::AttachmentStoreOp::STORE)
            .clear_value(vk::ClearValue {
                depth_stencil: vk::ClearDepthStencilValue {
                    depth: 0.0,
                    stencil: 0,
                },
            });
        let area = vk::Rect2D {
            offset: vk::Offset2D { x: 0, y: 0 },
            extent,
        };
        let info = vk::RenderingInfo::default()
            .render_area(area)
            .layer_count(1)
            .color_attachments(&color_attachment)
            .depth_attachment(&depth_attachment);
        enc.begin_rendering(&info)
    }

    /// Copies the depth drawn so far into `buffer` (f32 per pixel, row-major) between a pass
    /// and `resume`: the base of the occlusion culler's depth pyramid.
    pub fn copy_depth(&self, enc: &mut Encoder<'_>, buffer: &Buffer) {
        use vk::{AccessFlags2 as A, PipelineStageFlags2 as S};
        copy_attachment(
            enc,
            (&self.depth, vk::ImageAspectFlags::DEPTH),
            vk::ImageLayout::DEPTH_ATTACHMENT_OPTIMAL,
            S::EARLY_FRAGMENT_TESTS | S::LATE_FRAGMENT_TESTS,
            (
                A::DEPTH_STENCIL_ATTACHMENT_WRITE,
                A::DEPTH_STENCIL_ATTACHMENT_READ,
            ),
            buffer,
        );
    }

    /// Copies the colour drawn so far into `buffer` (RGBA8 per pixel, row-major) between a
    /// pass and `resume`: what antialiasing's shading shows where a sample hits no glyph (the
    /// slice underlay). The copy's writes are made visible to compute shaders' reads.
    pub fn copy_color(&self, enc: &mut Encoder<'_>, buffer: &Buffer) {
        use vk::{AccessFlags2 as A, PipelineStageFlags2 as S};
        copy_attachment(
            enc,
            (&self.color, vk::ImageAspectFlags::COLOR),
            vk::ImageLayout::COLOR_ATTACHMENT_OPTIMAL,
            S::COLOR_ATTACHMENT_OUTPUT,
            (A::COLOR_ATTACHMENT_WRITE, A::COLOR_ATTACHMENT_READ),
            buffer,
        );
        enc.memory_barrier(
            (S::COPY, A::TRANSFER_WRITE),
            (S::COMPUTE_SHADER, A::SHADER_STORAGE_READ),
        );
    }

    /// Starts rendering again on top of what an earlier pass drew (colour and depth kept).
    pub fn resume<'e, 'a>(&self, enc: &'e mut Encoder<'a>) -> RenderPass<'e, 'a> {
        use vk::{AccessFlags2 as A, PipelineStageFlags2 as S};
        enc.memory_barrier(
            (S::COLOR_ATTACHMENT_OUTPUT, A::COLOR_ATTACHMENT_WRITE),
            (
                S::COLOR_ATTACHMENT_OUTPUT,
                A::COLOR_ATTACHMENT_READ | A::COLOR_ATTACHMENT_WRITE,
            ),
        );
        self.render(enc, vk::AttachmentLoadOp::LOAD, [0.0; 3])
    }

    /// Copies colour and depth into the host-visible read-back buffers (after the last pass).
    pub fn record_readback(&self, enc: &mut Encoder<'_>) {
        use vk::{AccessFlags2 as A, PipelineStageFlags2 as S};
        let mut transitions: Vec<ImageTransition> = self
            .color_images()
            .map(|image| ImageTransition {
                image: image.raw,
                aspect: vk::ImageAspectFlags::COLOR,
                from: vk::ImageLayout::COLOR_ATTACHMENT_OPTIMAL,
                to: vk::ImageLayout::TRANSFER_SRC_OPTIMAL,
                src_stage: S::COLOR_ATTACHMENT_OUTPUT,
                src_access: A::COLOR_ATTACHMENT_WRITE,
                dst_stage: S::COPY,
                dst_access: A::TRANSFER_READ,
            })
            .collect();
        transitions.push(ImageTransition {
            image: self.depth.raw,
            aspect: vk::ImageAspectFlags::DEPTH,
            from: vk::ImageLayout::DEPTH_ATTACHMENT_OPTIMAL,
            to: vk::ImageLayout::TRANSFER_SRC_OPTIMAL,
            src_stage: S::EARLY_FRAGMENT_TESTS | S::LATE_FRAGMENT_TESTS,
            src_access: A::DEPTH_STENCIL_ATTACHMENT_WRITE,
            dst_stage: S::COPY,
            dst_access: A::TRANSFER_READ,
        });
        enc.transition_images(&transitions);
        let source = vk::ImageLayout::TRANSFER_SRC_OPTIMAL;
        let color = vk::ImageAspectFlags::COLOR;
        enc.copy_image_to_buffer(self.color.in_layout(color, source), &self.color_readback);
        enc.copy_image_to_buffer(
            self.depth.in_layout(vk::ImageAspectFlags::DEPTH, source),
            &self.depth_readback,
        );
        if let Some((image, buffer)) = &self.debug {
            enc.copy_image_to_buffer(image.in_layout(color, source), buffer);
        }
        // Make the copies visible to the host once the submission's fence has signalled.
        enc.memory_barrier((S::COPY, A::TRANSFER_WRITE), (S::HOST, A::HOST_READ));
    }

    /// The read-back contents; valid after the submission with `record_readback` finished.
    pub fn read(&self, depth_map: DepthMap) -> Result<RenderedImage> {
        let extent = self.extent();
        let rgba = self.color_readback.read()?.to_vec();
        let depth = self
            .depth_readback
            .read()?
            .chunks_exact(4)
            .map(|c| f32::from_ne_bytes([c[0], c[1], c[2], c[3]]))
            .collect();
        let debug = match &self.debug {
            Some((_, buffer)) => Some(
                buffer
                    .read()?
                    .chunks_exact(16)
                    .map(|c| {
                        let f = |k: usize| f32::from_ne_bytes([c[k], c[k + 1], c[k + 2], c[k + 3]]);
                        [f(0), f(4), f(8), f(12)]
                    })
                    .collect(),
            ),
            None => None,
        };
        Ok(RenderedImage {
            width: extent.width,
            height: extent.height,
            rgba,
            depth,
            depth_map,
            debug,
        })
    }
}

/// Copies an attachment (`image` with `aspect`, in `layout`, written and read by `stages` with
/// the (write, read) accesses) into `buffer` between renderings, and returns it to `layout`
/// for rendering to resume.
fn copy_attachment(
    enc: &mut Encoder<'_>,
    (image, aspect): (&Image, vk::ImageAspectFlags),
    layout: vk::ImageLayout,
    stages: vk::PipelineStageFlags2,
    (write, read): (vk::AccessFlags2, vk::AccessFlags2),
    buffer: &Buffer,
) {
    use vk::{AccessFlags2 as A, PipelineStageFlags2 as S};
    let source = vk::ImageLayout::TRANSFER_SRC_OPTIMAL;
    let transition = |layouts, src, dst| ImageTransition::new(image.raw, aspect, layouts, src, dst);
    enc.transition_images(&[transition(
        (layout, source),
        (stages, write),
        (S::COPY, A::TRANSFER_READ),
    )]);
    enc.copy_image_to_buffer(image.in_layout(aspect, source), buffer);
    enc.transition_images(&[transition(
        (source, layout),
        (S::COPY, A::empty()),
        (stages, read | write),
    )]);
}
