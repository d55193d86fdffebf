//! Orientation letters on the device: each letter one quad over its cells, the fragment shader
//! testing the font bits (`shaders/label.frag`), drawn last in the frame over everything. Made
//! for the viewer, whose frames never come back to the CPU, and used by `render --labels` too;
//! the pixels are [`super::labels::draw_orientation_labels`]'s (tested against it). Built only
//! when letters are asked for.

use std::sync::Arc;

use ash::vk;

use super::labels::{glyph, label_places};
use super::target::{Attachments, DEPTH_FORMAT};
use crate::error::Result;
use crate::scene::Camera;
use crate::vk::command::RenderPass;
use crate::vk::pipeline::{GraphicsPipelineDesc, Pipeline};
use crate::vk::Context;

/// `label.vert`/`label.frag`'s push constants.
#[repr(C)]
#[derive(Debug, Clone, Copy, bytemuck::Pod, bytemuck::Zeroable)]
struct LabelPush {
    /// Left column and top row of the ink, cell size (pixels), unused.
    place: [i32; 4],
    /// The font's 7 rows, a byte each: rows 0–3 in the first word (row 0 lowest), 4–6 in the
    /// second.
    rows: [u32; 2],
    /// The target's width and height.
    size: [u32; 2],
}

/// The letters' pipeline.
pub struct LabelPass {
    pipeline: Pipeline,
}

impl LabelPass {
    /// The pipeline for a target with `attachments`.
    pub fn new(ctx: &Arc<Context>, attachments: Attachments) -> Result<Self> {
        let pipeline = Pipeline::graphics(
            ctx,
            &GraphicsPipelineDesc {
                name: "orientation letters",
                vertex_shader: "label.vert",
                fragment_shader: "label.frag",
                defines: attachments.defines(),
                bindings: &[],
                attributes: &[],
                cull: vk::CullModeFlags::NONE,
                front_face: vk::FrontFace::COUNTER_CLOCKWISE,
                // Over everything drawn before.
                depth_compare: vk::CompareOp::ALWAYS,
                color_formats: attachments.formats(),
                depth_format: DEPTH_FORMAT,
                push_constant_size: std::mem::size_of::<LabelPush>() as u32,
                specialization: &[],
                orthographic: false,
                overlay: false,
                blended: false,
            },
        )?;
        Ok(LabelPass { pipeline })
    }

    /// Draws `camera`'s four edge letters into a target of `size`.
    pub fn draw(&self, pass: &mut RenderPass<'_, '_>, camera: &Camera, size: (u32, u32)) {
        let (scale, places) = label_places(camera, size.0, size.1);
        for (c, x0, y0) in places {
            let g = glyph(c);
            let word = |rows: &[u8]| {
                rows.iter()
                    .enumerate()
                    .fold(0u32, |w, (k, &r)| w | (r as u32) << (8 * k))
            };
            let push = LabelPush {
                place: [x0 as i32, y0 as i32, scale as i32, 0],
                rows: [word(&g[..4]), word(&g[4..])],
                size: [size.0, size.1],
            };
            pass.bind_pipeline(&self.pipeline, &push)
                .vertices_instanced(6, 1);
        }
    }
}
