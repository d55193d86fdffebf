//! The slice underlay: a scalar image (an FA map, a T1, a b0) resampled on the CPU onto the
//! tensor field's slice plane ([`crate::scene::underlay`]) and drawn as one quad before the
//! glyphs, without depth (its fragments write the far plane, compare ALWAYS), so every glyph
//! of the slice shows over it and nothing else changes. Built only for scenes that have one.

use std::sync::Arc;

use ash::vk;
use glam::DVec3;

use super::instances::upload_device_local;
use super::target::{Attachments, DEPTH_FORMAT};
use crate::error::{Error, Result};
use crate::scene::underlay::UnderlayImage;
use crate::scene::FrameConstants;
use crate::vk::command::RenderPass;
use crate::vk::pipeline::{GraphicsPipelineDesc, Pipeline};
use crate::vk::{Buffer, Context};

/// `underlay.vert`/`underlay.frag`'s push constants (120 bytes).
#[repr(C)]
#[derive(Debug, Clone, Copy, bytemuck::Pod, bytemuck::Zeroable)]
struct UnderlayPush {
    view_proj: [[f32; 4]; 4],
    /// xyz: the plane's corner (relative to the scene origin); w: texels across.
    corner_width: [f32; 4],
    /// xyz: the first edge; w: texels down.
    edge_u_height: [f32; 4],
    /// xyz: the second edge.
    edge_v: [f32; 4],
    /// Device address of the grey values, row-major, f32.
    texels: u64,
    _pad: u64,
}

/// The underlay pipeline and each underlay's texels on the device.
pub struct UnderlayPass {
    pipeline: Pipeline,
    layers: Vec<(UnderlayImage, Buffer)>,
}

impl UnderlayPass {
    /// Uploads `images` and builds the pipeline (needs buffer device addresses).
    pub fn new(
        ctx: &Arc<Context>,
        images: &[UnderlayImage],
        attachments: Attachments,
    ) -> Result<Self> {
        if !ctx.info.buffer_device_address {
            return Err(Error::MissingFeature(format!(
                "an underlay needs bufferDeviceAddress (device {})",
                ctx.info.name
            )));
        }
        let pipeline = Pipeline::graphics(
            ctx,
            &GraphicsPipelineDesc {
                name: "underlay",
                vertex_shader: "underlay.vert",
                fragment_shader: "underlay.frag",
                defines: attachments.defines(),
                bindings: &[],
                attributes: &[],
                cull: vk::CullModeFlags::NONE,
                front_face: vk::FrontFace::COUNTER_CLOCKWISE,
                // Drawn first over the cleared depth, writing the far plane: hides nothing.
                depth_compare: vk::CompareOp::ALWAYS,
                color_formats: attachments.formats(),
                depth_format: DEPTH_FORMAT,
                push_constant_size: std::mem::size_of::<UnderlayPush>() as u32,
                specialization: &[],
                orthographic: false,
                overlay: false,
                blended: false,
            },
        )?;
        let layers = images
            .iter()
            .enumerate()
            .map(|(i, image)| {
                let buffer = upload_device_local(
                    ctx,
                    &format!("underlay {i} texels"),
                    bytemuck::cast_slice(&image.values),
                    vk::BufferUsageFlags::STORAGE_BUFFER
                        | vk::BufferUsageFlags::SHADER_DEVICE_ADDRESS,
                )?;
                Ok((image.clone(), buffer))
            })
            .collect::<Result<_>>()?;
        Ok(UnderlayPass { pipeline, layers })
    }

    /// Draws every underlay inside the target's rendering, first, positions relative to the
    /// scene `origin`.
    pub fn draw(&self, pass: &mut RenderPass<'_, '_>, frame: &FrameConstants, origin: DVec3) {
        for (image, buffer) in &self.layers {
            let v = |d: DVec3, w: f32| {
                let d = d.as_vec3();
                [d.x, d.y, d.z, w]
            };
            let push = UnderlayPush {
                view_proj: frame.view_proj,
                corner_width: v(image.corner - origin, image.width as f32),
                edge_u_height: v(image.edge_u, image.height as f32),
                edge_v: v(image.edge_v, 0.0),
                texels: buffer.device_address(),
                _pad: 0,
            };
            pass.bind_pipeline(&self.pipeline, &push)
                .vertices_instanced(6, 1);
        }
    }
}
