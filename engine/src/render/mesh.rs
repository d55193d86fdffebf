//! Polygon glyphs: one instanced, indexed draw of a shared unit-sphere mesh, with the same
//! instance records, colours and lighting as the SDF glyphs, and (`--effects ao,shadows`) the
//! same effect maps: each fragment reads its glyph's map at the interpolated unit-sphere point,
//! as the SDF glyphs read it at their hit.

use std::sync::Arc;

use ash::vk;

use super::effect_maps::EffectFrameConstants;
use super::instances::{
    ellipsoid_attributes, ellipsoid_binding, record_index_stream, upload_device_local,
    InstanceBuffer,
};
use super::target::{Attachments, DEPTH_FORMAT};
use super::FRONT_FACE;
use crate::error::{Error, Result};
use crate::mesh::repulsion_sphere;
use crate::scene::camera::Projection;
use crate::scene::effects::Effects;
use crate::vk::command::RenderPass;
use crate::vk::pipeline::{GraphicsPipelineDesc, Pipeline};
use crate::vk::{Buffer, Context};

/// Seed of the repulsion spheres, fixed so every run draws the same mesh (the one
/// `tests/mesh_dipy.rs` checks against DIPY's).
pub const SPHERE_SEED: u64 = 2024;

/// The polygon method `polyN`: one repulsion sphere of N vertices, instanced per glyph.
pub struct MeshPass {
    /// The map effects its shaders apply (a shader variant: ao, shadows; never aa).
    pub effects: Effects,
    /// Drawn from occlusion culling's listed copies, each one's record index in a third vertex
    /// stream (with effects only).
    pub listed_origins: bool,
    pipeline: Pipeline,
    vertices: Buffer,
    indices: Buffer,
    index_count: u32,
    /// Vertices of the sphere (N).
    pub vertex_count: u32,
}

impl MeshPass {
    /// The pipeline and sphere buffers for `poly{sphere_vertices}`, shaded for `projection`
    /// with the map `effects`; `listed_origins` as for the proxies (box_proxy::ProxyPass).
    pub fn new(
        ctx: &Arc<Context>,
        sphere_vertices: u32,
        attachments: Attachments,
        projection: Projection,
        effects: Effects,
        listed_origins: bool,
    ) -> Result<Self> {
        if effects.aa.is_some() {
            return Err(Error::Internal(format!(
                "poly{sphere_vertices}: polygon glyphs have no antialiasing"
            )));
        }
        let sphere = repulsion_sphere(sphere_vertices as usize, SPHERE_SEED)
            .map_err(|e| Error::Internal(format!("poly{sphere_vertices}: {e}")))?;
        // Triangles in vertex-cache order, vertices in first-use order (mesh::vertex_cache).
        let (sphere_indices, old_of_new) =
            crate::mesh::vertex_cache::optimize(&sphere.indices, sphere.vertices.len());
        let sphere_vertices_ordered: Vec<[f32; 3]> = old_of_new
            .iter()
            .map(|&old| sphere.vertices[old as usize])
            .collect();
        let mut bindings = vec![
            vk::VertexInputBindingDescription {
                binding: 0,
                stride: 12,
                input_rate: vk::VertexInputRate::VERTEX,
            },
            ellipsoid_binding(1),
        ];
        let mut attributes = vec![vk::VertexInputAttributeDescription {
            location: 0,
            binding: 0,
            format: vk::Format::R32G32B32_SFLOAT,
            offset: 0,
        }];
        attributes.extend(ellipsoid_attributes(1, 1));
        let mut defines = attachments.defines().to_vec();
        defines.extend(effects.shader_defines());
        let listed_origins = listed_origins && effects.any();
        if listed_origins {
            defines.push(("LISTED_ORIGINS", "1"));
            let (binding, attribute) = record_index_stream(2, 6);
            bindings.push(binding);
            attributes.push(attribute);
        }
        let push_constant_size = EffectFrameConstants::push_size(effects);
        let name = match (effects.any(), listed_origins) {
            (false, _) => format!("poly{sphere_vertices} ellipsoids"),
            (true, false) => format!("poly{sphere_vertices} ellipsoids with {effects}"),
            (true, true) => format!("poly{sphere_vertices} ellipsoids with {effects}, listed"),
        };
        let pipeline = Pipeline::graphics(
            ctx,
            &GraphicsPipelineDesc {
                name: &name,
                vertex_shader: "ellipsoid_mesh.vert",
                fragment_shader: "glyph_mesh.frag",
                defines: &defines,
                bindings: &bindings,
                attributes: &attributes,
                cull: vk::CullModeFlags::BACK,
                front_face: FRONT_FACE,
                depth_compare: vk::CompareOp::GREATER,
                color_formats: attachments.formats(),
                depth_format: DEPTH_FORMAT,
                push_constant_size,
                specialization: &[],
                orthographic: projection == Projection::Orthographic,
                overlay: false,
                blended: false,
            },
        )?;
        let vertices = upload_device_local(
            ctx,
            &format!("sphere{sphere_vertices} vertices"),
            bytemuck::cast_slice(&sphere_vertices_ordered),
            vk::BufferUsageFlags::VERTEX_BUFFER,
        )?;
        let indices = upload_device_local(
            ctx,
            &format!("sphere{sphere_vertices} indices"),
            bytemuck::cast_slice(&sphere_indices),
            vk::BufferUsageFlags::INDEX_BUFFER,
        )?;
        Ok(MeshPass {
            effects,
            listed_origins,
            pipeline,
            vertices,
            indices,
            index_count: sphere_indices.len() as u32,
            vertex_count: sphere.vertices.len() as u32,
        })
    }

    /// Draws the `ranges` (first, count) of `glyphs` inside the target's rendering; `frame`:
    /// [`FrameConstants`](crate::scene::FrameConstants), or with effects [`EffectFrameConstants`].
    pub fn draw<F: bytemuck::Pod>(
        &self,
        pass: &mut RenderPass<'_, '_>,
        frame: &F,
        glyphs: &InstanceBuffer,
        ranges: &[(u32, u32)],
    ) {
        pass.bind_pipeline(&self.pipeline, frame).indexed_instanced(
            &[&self.vertices, &glyphs.buffer],
            (&self.indices, vk::IndexType::UINT32),
            self.index_count,
            ranges,
        );
    }

    /// Indices per sphere (the indirect draws' index count).
    pub fn index_count(&self) -> u32 {
        self.index_count
    }

    /// Draws the records in `list` that the indirect command at `args` names (occlusion
    /// culling's early or late pass); `frame` as in `draw`. A pass built with
    /// `listed_origins` also reads the records' indices, `origins` (the same slots).
    pub fn draw_listed<F: bytemuck::Pod>(
        &self,
        pass: &mut RenderPass<'_, '_>,
        frame: &F,
        list: &Buffer,
        origins: Option<&Buffer>,
        args: (&Buffer, u64),
    ) {
        let three;
        let two = [&self.vertices, list];
        let streams: &[&Buffer] = match origins.filter(|_| self.listed_origins) {
            Some(origins) => {
                three = [&self.vertices, list, origins];
                &three
            }
            None => &two,
        };
        pass.bind_pipeline(&self.pipeline, frame)
            .indexed_indirect_instanced(streams, (&self.indices, vk::IndexType::UINT32), args);
    }
}
