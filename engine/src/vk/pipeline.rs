//! Graphics pipelines for dynamic rendering: one description struct, one owned pipeline.

use std::sync::Arc;

use ash::vk;

use super::descriptor::StorageImageSet;
use super::shader::ShaderModule;
use super::Context;
use crate::error::{Error, Result, VkResultExt};

/// A specialisation constant value (both stages see the same ids).
#[derive(Debug, Clone, Copy)]
pub enum SpecValue {
    /// A 32-bit unsigned constant.
    U32(u32),
    /// A 32-bit float constant.
    F32(f32),
}

/// The `constant_id` of ORTHOGRAPHIC (`shaders/common/config.glsl`), which every glyph shader
/// sees: 1 for an orthographic camera, 0 for a perspective one. Apart from the positional
/// constants so that no shader's own list has to make room for it.
pub const ORTHOGRAPHIC_CONSTANT_ID: u32 = 100;

/// The bytes and map entries of specialisation constants: constant `i` at offset 4·i, then
/// ORTHOGRAPHIC (an entry for an id a shader does not declare is ignored).
fn specialization_data(
    values: &[SpecValue],
    orthographic: bool,
) -> (Vec<u8>, Vec<vk::SpecializationMapEntry>) {
    let data = values
        .iter()
        .chain(&[SpecValue::U32(orthographic as u32)])
        .flat_map(|v| match v {
            SpecValue::U32(u) => u.to_ne_bytes(),
            SpecValue::F32(f) => f.to_ne_bytes(),
        })
        .collect();
    let entries = (0..=values.len())
        .map(|i| vk::SpecializationMapEntry {
            constant_id: if i < values.len() {
                i as u32
            } else {
                ORTHOGRAPHIC_CONSTANT_ID
            },
            offset: (i * 4) as u32,
            size: 4,
        })
        .collect();
    (data, entries)
}

/// What a graphics pipeline is made of: shaders, vertex input, raster and depth state,
/// attachment formats, push-constant size and specialisation constants.
pub struct GraphicsPipelineDesc<'a> {
    /// Debug name of the pipeline.
    pub name: &'a str,
    /// Vertex shader file under shaders/.
    pub vertex_shader: &'a str,
    /// Fragment shader file under shaders/.
    pub fragment_shader: &'a str,
    /// Preprocessor defines of both shaders (a built variant: build/shader_variants.rs).
    pub defines: &'a [(&'a str, &'a str)],
    /// Vertex buffer bindings.
    pub bindings: &'a [vk::VertexInputBindingDescription],
    /// Vertex attributes.
    pub attributes: &'a [vk::VertexInputAttributeDescription],
    /// Face culling.
    pub cull: vk::CullModeFlags,
    /// Which winding is front-facing.
    pub front_face: vk::FrontFace,
    /// Depth test (GREATER for reversed-Z).
    pub depth_compare: vk::CompareOp,
    /// One entry per colour attachment, in location order.
    pub color_formats: &'a [vk::Format],
    /// The depth attachment's format.
    pub depth_format: vk::Format,
    /// Bytes of push constants (vertex + fragment stages).
    pub push_constant_size: u32,
    /// Constant `i` gets `constant_id = i`.
    pub specialization: &'a [SpecValue],
    /// ORTHOGRAPHIC ([`ORTHOGRAPHIC_CONSTANT_ID`]): built for an orthographic camera.
    pub orthographic: bool,
    /// Drawn over what is there: each attachment blended by its output's alpha, premultiplied
    /// (the shader writes colour × alpha; alpha 0 keeps the pixel: `discard` costs a CPU
    /// rasterizer the whole shader), and depth tested but not written (what is drawn later
    /// still shows behind it).
    pub overlay: bool,
    /// The colour attachment (location 0) blended by its output's alpha as an overlay's is
    /// (premultiplied), depth written; any other attachment written as it is (needs
    /// `independentBlend`).
    pub blended: bool,
}

/// A pipeline and its layout (one push-constant range), destroyed together.
pub struct Pipeline {
    ctx: Arc<Context>,
    pub(crate) layout: vk::PipelineLayout,
    pub(crate) raw: vk::Pipeline,
}

impl Pipeline {
    /// A pipeline without its handle yet: the layout (one push-constant range for `stages`,
    /// and `set_layouts`), destroyed with it if building the pipeline fails.
    fn with_layout(
        ctx: &Arc<Context>,
        name: &str,
        stages: vk::ShaderStageFlags,
        push_constant_size: u32,
        set_layouts: &[vk::DescriptorSetLayout],
    ) -> Result<Self> {
        let ranges = [vk::PushConstantRange::default()
            .stage_flags(stages)
            .offset(0)
            .size(push_constant_size)];
        let layout_info = vk::PipelineLayoutCreateInfo::default()
            .set_layouts(set_layouts)
            .push_constant_ranges(if push_constant_size > 0 { &ranges } else { &[] });
        // SAFETY: valid create info; owned by the returned Pipeline (destroyed on its drop).
        let layout = unsafe { ctx.device.create_pipeline_layout(&layout_info, None) }
            .vk_call("vkCreatePipelineLayout")?;
        ctx.set_name(layout, &format!("{name} layout"));
        Ok(Pipeline {
            ctx: ctx.clone(),
            layout,
            raw: vk::Pipeline::null(),
        })
    }

    /// A graphics pipeline for dynamic rendering, as `desc` says.
    pub fn graphics(ctx: &Arc<Context>, desc: &GraphicsPipelineDesc<'_>) -> Result<Self> {
        if desc.blended && desc.color_formats.len() > 1 && !ctx.info.independent_blend {
            return Err(Error::MissingFeature(format!(
                "independentBlend, for pipeline {} (device {})",
                desc.name, ctx.info.name
            )));
        }
        let vs = ShaderModule::new(ctx, desc.vertex_shader, desc.defines)?;
        let fs = ShaderModule::new(ctx, desc.fragment_shader, desc.defines)?;

        let mut pipeline = Pipeline::with_layout(
            ctx,
            desc.name,
            vk::ShaderStageFlags::VERTEX | vk::ShaderStageFlags::FRAGMENT,
            desc.push_constant_size,
            &[],
        )?;

        let (spec_data, spec_entries) = specialization_data(desc.specialization, desc.orthographic);
        let spec = vk::SpecializationInfo::default()
            .map_entries(&spec_entries)
            .data(&spec_data);
        let stages = [
            vk::PipelineShaderStageCreateInfo::default()
                .stage(vk::ShaderStageFlags::VERTEX)
                .module(vs.raw)
                .name(c"main")
                .specialization_info(&spec),
            vk::PipelineShaderStageCreateInfo::default()
                .stage(vk::ShaderStageFlags::FRAGMENT)
                .module(fs.raw)
                .name(c"main")
                .specialization_info(&spec),
        ];
        let vertex_input = vk::PipelineVertexInputStateCreateInfo::default()
            .vertex_binding_descriptions(desc.bindings)
            .vertex_attribute_descriptions(desc.attributes);
        let assembly = vk::PipelineInputAssemblyStateCreateInfo::default()
            .topology(vk::PrimitiveTopology::TRIANGLE_LIST);
        let viewport = vk::PipelineViewportStateCreateInfo::default()
            .viewport_count(1)
            .scissor_count(1);
        let raster = vk::PipelineRasterizationStateCreateInfo::default()
            .polygon_mode(vk::PolygonMode::FILL)
            .cull_mode(desc.cull)
            .front_face(desc.front_face)
            .line_width(1.0);
        let multisample = vk::PipelineMultisampleStateCreateInfo::default()
            .rasterization_samples(vk::SampleCountFlags::TYPE_1);
        let depth = vk::PipelineDepthStencilStateCreateInfo::default()
            .depth_test_enable(true)
            .depth_write_enable(!desc.overlay)
            .depth_compare_op(desc.depth_compare);
        // An overlay blends every attachment alike (independentBlend is not required): its
        // shader writes alpha 0 wherever an attachment is to be kept. A blended pipeline
        // blends the colour only. Premultiplied ("over"): the shader writes colour × alpha,
        // and every channel, alpha too, has the same factors (ONE, ONE_MINUS_SRC_ALPHA), so
        // an opaque target stays opaque and an attachment under alpha 0 is kept as it is.
        // Lavapipe blends the four channels as one then: 2.15e7 instructions per frame of
        // straight alpha's blending on the 10,000-glyph grid's aa=coverage frame cost
        // 1.0e7 so.
        let blend_attachments: Vec<vk::PipelineColorBlendAttachmentState> = desc
            .color_formats
            .iter()
            .enumerate()
            .map(|(i, _)| match desc.overlay || (desc.blended && i == 0) {
                false => vk::PipelineColorBlendAttachmentState::default()
                    .color_write_mask(vk::ColorComponentFlags::RGBA),
                true => vk::PipelineColorBlendAttachmentState::default()
                    .blend_enable(true)
                    .src_color_blend_factor(vk::BlendFactor::ONE)
                    .dst_color_blend_factor(vk::BlendFactor::ONE_MINUS_SRC_ALPHA)
                    .color_blend_op(vk::BlendOp::ADD)
                    .src_alpha_blend_factor(vk::BlendFactor::ONE)
                    .dst_alpha_blend_factor(vk::BlendFactor::ONE_MINUS_SRC_ALPHA)
                    .alpha_blend_op(vk::BlendOp::ADD)
                    .color_write_mask(vk::ColorComponentFlags::RGBA),
            })
            .collect();
        let blend =
            vk::PipelineColorBlendStateCreateInfo::default().attachments(&blend_attachments);
        let dynamic_states = [vk::DynamicState::VIEWPORT, vk::DynamicState::SCISSOR];
        let dynamic = vk::PipelineDynamicStateCreateInfo::default().dynamic_states(&dynamic_states);
        let mut rendering = vk::PipelineRenderingCreateInfo::default()
            .color_attachment_formats(desc.color_formats)
            .depth_attachment_format(desc.depth_format);
        let info = vk::GraphicsPipelineCreateInfo::default()
            .stages(&stages)
            .vertex_input_state(&vertex_input)
            .input_assembly_state(&assembly)
            .viewport_state(&viewport)
            .rasterization_state(&raster)
            .multisample_state(&multisample)
            .depth_stencil_state(&depth)
            .color_blend_state(&blend)
            .dynamic_state(&dynamic)
            .layout(pipeline.layout)
            .push_next(&mut rendering);
        // SAFETY: all referenced state lives through the call; modules are valid.
        let raw = unsafe {
            ctx.device
                .create_graphics_pipelines(vk::PipelineCache::null(), &[info], None)
        }
        .map_err(|(_, e)| e)
        .vk_call("vkCreateGraphicsPipelines")?[0];
        pipeline.raw = raw;
        ctx.set_name(raw, desc.name);
        Ok(pipeline)
    }
}

impl Pipeline {
    /// A compute pipeline: one shader, push constants for the compute stage, specialisation
    /// constants `i` → `constant_id = i`, and ORTHOGRAPHIC.
    pub fn compute(
        ctx: &Arc<Context>,
        name: &str,
        shader: &str,
        defines: &[(&str, &str)],
        push_constant_size: u32,
        specialization: &[SpecValue],
        orthographic: bool,
    ) -> Result<Self> {
        Self::compute_with_image(
            ctx,
            name,
            shader,
            defines,
            push_constant_size,
            specialization,
            orthographic,
            None,
        )
    }

    /// [`Pipeline::compute`] whose shader also writes a storage image (set 0, binding 0, bound
    /// with the dispatch), when `image` is given.
    #[allow(clippy::too_many_arguments)]
    pub fn compute_with_image(
        ctx: &Arc<Context>,
        name: &str,
        shader: &str,
        defines: &[(&str, &str)],
        push_constant_size: u32,
        specialization: &[SpecValue],
        orthographic: bool,
        image: Option<&StorageImageSet>,
    ) -> Result<Self> {
        let cs = ShaderModule::new(ctx, shader, defines)?;
        let set_layouts: Vec<vk::DescriptorSetLayout> = image.iter().map(|s| s.layout).collect();
        let mut pipeline = Pipeline::with_layout(
            ctx,
            name,
            vk::ShaderStageFlags::COMPUTE,
            push_constant_size,
            &set_layouts,
        )?;
        let (spec_data, spec_entries) = specialization_data(specialization, orthographic);
        let spec = vk::SpecializationInfo::default()
            .map_entries(&spec_entries)
            .data(&spec_data);
        let stage = vk::PipelineShaderStageCreateInfo::default()
            .stage(vk::ShaderStageFlags::COMPUTE)
            .module(cs.raw)
            .name(c"main")
            .specialization_info(&spec);
        let info = vk::ComputePipelineCreateInfo::default()
            .stage(stage)
            .layout(pipeline.layout);
        // SAFETY: all referenced state lives through the call; the module is valid.
        let raw = unsafe {
            ctx.device
                .create_compute_pipelines(vk::PipelineCache::null(), &[info], None)
        }
        .map_err(|(_, e)| e)
        .vk_call("vkCreateComputePipelines")?[0];
        pipeline.raw = raw;
        ctx.set_name(raw, name);
        Ok(pipeline)
    }
}

impl Drop for Pipeline {
    fn drop(&mut self) {
        // SAFETY: owners keep pipelines alive until frames using them have finished.
        unsafe {
            if self.raw != vk::Pipeline::null() {
                self.ctx.device.destroy_pipeline(self.raw, None);
            }
            self.ctx.device.destroy_pipeline_layout(self.layout, None);
        }
    }
}
