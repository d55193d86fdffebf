//! Raster proxies: one instanced, indexed draw of a stand-in shape per glyph, either its
//! oriented bounding box (8 corners, 12 triangles) or the screen-aligned rectangle around its
//! exact silhouette (4 corners, 2 triangles; `ellipsoid_quad.vert`). The fragment shader
//! decides what the proxy shows: the sphere-traced SDF (`sdf`), the exact ray–ellipsoid
//! intersection (`analytic`), or nothing but the proxy itself (`boxes`, to measure what the
//! proxies alone cost).

use std::sync::Arc;

use ash::vk;

use super::effect_maps::EffectFrameConstants;
use super::instances::{
    cone_attributes, ellipsoid_attributes, ellipsoid_binding, record_index_stream,
    upload_device_local, InstanceBuffer,
};
use super::method::{Proxy, SdfSettings};
use super::spec_constants::{ConeConstants, SdfConstants, SuperquadricConstants};
use super::target::{Attachments, DEPTH_FORMAT};
use super::FRONT_FACE;
use crate::error::Result;
use crate::scene::camera::Projection;
use crate::scene::effects::Effects;
use crate::vk::command::RenderPass;
use crate::vk::pipeline::{GraphicsPipelineDesc, Pipeline};
use crate::vk::{Buffer, Context};

/// The 36 indices of a box whose corner `c` is at ((c&1)·2−1, (c>>1&1)·2−1, (c>>2&1)·2−1),
/// wound counter-clockwise seen from outside (the same convention as the sphere meshes).
pub fn box_indices() -> [u16; 36] {
    let corner = |c: u16| {
        glam::Vec3::new(
            (c & 1) as f32 * 2.0 - 1.0,
            ((c >> 1) & 1) as f32 * 2.0 - 1.0,
            ((c >> 2) & 1) as f32 * 2.0 - 1.0,
        )
    };
    let mut out = [0u16; 36];
    let mut n = 0;
    for axis in 0..3u16 {
        for side in 0..2u16 {
            let (b, c) = ((axis + 1) % 3, (axis + 2) % 3);
            let quad: [u16; 4] =
                [(0, 0), (1, 0), (1, 1), (0, 1)].map(|(u, v)| (side << axis) | (u << b) | (v << c));
            let mut normal = glam::Vec3::ZERO;
            normal[axis as usize] = if side == 1 { 1.0 } else { -1.0 };
            for tri in [[quad[0], quad[1], quad[2]], [quad[0], quad[2], quad[3]]] {
                let (p0, p1, p2) = (corner(tri[0]), corner(tri[1]), corner(tri[2]));
                let outward = (p1 - p0).cross(p2 - p0).dot(normal) > 0.0;
                let tri = if outward {
                    tri
                } else {
                    [tri[0], tri[2], tri[1]]
                };
                out[n..n + 3].copy_from_slice(&tri);
                n += 3;
            }
        }
    }
    out
}

/// What the fragment shader of a box proxy computes.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum ProxyShader {
    /// Sphere tracing of the ellipsoid's SDF with these settings.
    Sdf(SdfSettings),
    /// Exact ray–ellipsoid intersection.
    Analytic,
    /// The proxy alone, flat colour.
    Bare,
    /// Superquadrics from the ellipsoid records, edge sharpness γ × 100.
    Superquadric {
        /// γ × 100.
        gamma_x100: u32,
    },
    /// The edge pass of antialiasing by coverage (`aa=coverage`, render::edge_blend): each
    /// ellipsoid's partly covered pixels, blended over what is drawn; always in quads.
    Edge,
    /// Uncertainty cones (their own records and vertex shader), sphere-traced with these
    /// steps and hit epsilon.
    Cone {
        /// Most sphere-tracing steps per pixel.
        max_steps: u32,
        /// Hit when the distance falls below this, in units of min(s, s·tan θ).
        hit_eps: f32,
    },
}

impl ProxyShader {
    /// The shader and its settings as result files name them (`sdf[...]`, `cones[...]`).
    pub fn label(&self) -> String {
        match self {
            ProxyShader::Sdf(s) => format!("sdf[{}]", s.march_label()),
            ProxyShader::Analytic => "analytic".into(),
            ProxyShader::Bare => "boxes".into(),
            ProxyShader::Edge => "coverage edges".into(),
            ProxyShader::Superquadric { gamma_x100 } => {
                format!("superquadric[gamma={}]", *gamma_x100 as f64 / 100.0)
            }
            ProxyShader::Cone { max_steps, hit_eps } => {
                format!("cones[steps={max_steps},eps={hit_eps:e}]")
            }
        }
    }
}

/// The two triangles of a quad whose corner `c` is at (c&1, c>>1&1); drawn without culling.
pub(crate) const QUAD_INDICES: [u16; 6] = [0, 1, 2, 2, 1, 3];

/// Lavapipe's draw module cuts an indexed draw into segments of 1,024 indices and shades each
/// segment's vertices on their own, so a proxy across a segment's end has its shared corners
/// shaded twice (58 more vertex invocations than corners on the 10,000-glyph grid in draws of
/// 16,384 quads); in draws of whole segments none is. Proxies per draw when the records are
/// pulled, and the index pattern of that many: quads 170 (1,020 indices), boxes 28 (1,008).
fn pulled_chunk(proxy: Proxy) -> u32 {
    1024 / indices_per_proxy(proxy)
}

/// The index pattern of one proxy: its corners 0..4 (quad) or 0..8 (box).
fn proxy_indices(proxy: Proxy) -> Vec<u16> {
    match proxy {
        Proxy::Box => box_indices().to_vec(),
        Proxy::Quad => QUAD_INDICES.to_vec(),
    }
}

/// The length of [`proxy_indices`] (per draw, without building it).
fn indices_per_proxy(proxy: Proxy) -> u32 {
    match proxy {
        Proxy::Box => 36,
        Proxy::Quad => QUAD_INDICES.len() as u32,
    }
}

/// Corners per proxy.
fn proxy_corners(proxy: Proxy) -> u32 {
    match proxy {
        Proxy::Box => 8,
        Proxy::Quad => 4,
    }
}

/// [`proxy_indices`] for [`pulled_chunk`] consecutive proxies, proxy q's corners at
/// q·corners and on.
fn pulled_indices(proxy: Proxy) -> Vec<u16> {
    let one = proxy_indices(proxy);
    let corners = proxy_corners(proxy) as u16;
    (0..pulled_chunk(proxy) as u16)
        .flat_map(|q| one.iter().map(move |&i| corners * q + i))
        .collect()
}

/// How a proxy pass's vertex shader gets its glyphs' records.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum RecordSource {
    /// One instance per glyph, its record as instance-rate vertex input.
    Instances,
    /// Occlusion culling's listed copies as instances, each one's record index in a second
    /// vertex stream (effects under occlusion culling).
    ListedOrigins,
    /// Pulled from the records' buffer by vertex index, many proxies per draw
    /// ([`ProxyPass::pulls`] says where).
    Pulled,
}

/// One box- or quad-proxy pipeline: its shader and its proxy's index buffer.
pub struct ProxyPass {
    pipeline: Pipeline,
    indices: Buffer,
    index_count: u32,
    /// What its fragment shader computes.
    pub shader: ProxyShader,
    /// The rasterised proxy (box or quad).
    pub proxy: Proxy,
    /// The effects its shaders apply (ambient occlusion, shadows, antialiasing; cones: only
    /// antialiasing).
    pub effects: Effects,
    /// Where its vertex shader gets the records: instances, occlusion culling's listed
    /// copies with their record indices beside them (only with effects: without, the listed
    /// copies are plain instances), or pulled from the records' buffer.
    pub records: RecordSource,
}

impl ProxyPass {
    /// `proxy` applies to ellipsoids; cones always draw their boxes. The shaders are
    /// specialised for `projection`, and read the effect maps for `effects` (sdf and analytic
    /// only: the caller checks); `listed_origins`: the instances are occlusion culling's
    /// listed copies, each one's record index in a second vertex buffer (with effects only).
    pub fn new(
        ctx: &Arc<Context>,
        shader: ProxyShader,
        proxy: Proxy,
        attachments: Attachments,
        projection: Projection,
        effects: Effects,
        records: RecordSource,
    ) -> Result<Self> {
        let pulled = records == RecordSource::Pulled;
        debug_assert!(!pulled || Self::pulls(shader, effects, true));
        let mut bindings = vec![ellipsoid_binding(0)];
        let mut attributes = ellipsoid_attributes(0, 0).to_vec();
        let mut proxy = proxy;
        let mut vertex_shader = match proxy {
            Proxy::Box => "ellipsoid_box.vert",
            Proxy::Quad => "ellipsoid_quad.vert",
        };
        let (fragment_shader, spec) = match shader {
            ProxyShader::Sdf(s) => ("ellipsoid_sdf.frag", SdfConstants::from(s).values()),
            ProxyShader::Analytic => ("ellipsoid_analytic.frag", Vec::new()),
            ProxyShader::Bare => ("box_flat.frag", Vec::new()),
            ProxyShader::Edge => {
                proxy = Proxy::Quad;
                vertex_shader = "ellipsoid_quad.vert";
                ("ellipsoid_edge.frag", Vec::new())
            }
            ProxyShader::Superquadric { gamma_x100 } => (
                "superquadric_sdf.frag",
                SuperquadricConstants::with_gamma(gamma_x100 as f32 / 100.0).values(),
            ),
            ProxyShader::Cone { max_steps, hit_eps } => {
                vertex_shader = "cone_box.vert";
                proxy = Proxy::Box;
                bindings[0].stride = crate::scene::CONE_INSTANCE_BYTES as u32;
                attributes = cone_attributes().to_vec();
                (
                    "cone_sdf.frag",
                    ConeConstants { max_steps, hit_eps }.values(),
                )
            }
        };
        let mut defines = attachments.defines().to_vec();
        if proxy == Proxy::Quad && shader != ProxyShader::Edge {
            defines.push(("QUAD_PROXY", "1"));
            if matches!(shader, ProxyShader::Superquadric { .. }) {
                defines.push(("QUAD_BOUNDS_BOX", "1"));
            }
        }
        defines.extend(effects.shader_defines());
        if shader == ProxyShader::Edge {
            defines.push(("AA_EDGE", "1"));
        }
        // Antialiasing by coverage in quads: the glyph pass blends its own edge pixels
        // (render::edge_blend); boxes leave them to the edge pass.
        let one_pass = effects.aa_coverage()
            && proxy == Proxy::Quad
            && matches!(shader, ProxyShader::Sdf(_) | ProxyShader::Analytic);
        if one_pass {
            defines.push(("AA_ONE_PASS", "1"));
        }
        let records = match records {
            RecordSource::ListedOrigins if !effects.any() => RecordSource::Instances,
            other => other,
        };
        let listed_origins = records == RecordSource::ListedOrigins;
        if listed_origins {
            defines.push(("LISTED_ORIGINS", "1"));
            let (binding, attribute) = record_index_stream(1, 5);
            bindings.push(binding);
            attributes.push(attribute);
        }
        if pulled {
            defines.push(("PULLED_RECORDS", "1"));
            bindings.clear();
            attributes.clear();
        }
        let push_constant_size = match pulled {
            true => EffectFrameConstants::push_size(effects)
                .max(EffectFrameConstants::records_offset(effects) + 8),
            false => EffectFrameConstants::push_size(effects),
        };
        let listed = if listed_origins { ", listed" } else { "" };
        let pulled_name = if pulled { " (pulled)" } else { "" };
        let name = match effects.any() {
            true => format!(
                "{} proxies{pulled_name}: {} with {effects}{listed}",
                proxy.name(),
                shader.label()
            ),
            false => format!("{} proxies{pulled_name}: {}", proxy.name(), shader.label()),
        };
        let pipeline = Pipeline::graphics(
            ctx,
            &GraphicsPipelineDesc {
                name: &name,
                vertex_shader,
                fragment_shader,
                defines: &defines,
                bindings: &bindings,
                attributes: &attributes,
                // The box is closed: its back faces are never needed (a mirrored box shows its
                // far faces as front faces). The quad is the glyph's only surface.
                cull: match proxy {
                    Proxy::Box => vk::CullModeFlags::BACK,
                    Proxy::Quad => vk::CullModeFlags::NONE,
                },
                front_face: FRONT_FACE,
                depth_compare: vk::CompareOp::GREATER,
                color_formats: attachments.formats(),
                depth_format: DEPTH_FORMAT,
                push_constant_size,
                specialization: &spec,
                orthographic: projection == Projection::Orthographic,
                overlay: shader == ProxyShader::Edge,
                blended: one_pass,
            },
        )?;
        let index_data = match pulled {
            true => pulled_indices(proxy),
            false => proxy_indices(proxy),
        };
        let index_data: &[u16] = &index_data;
        let indices = upload_device_local(
            ctx,
            &format!("{} proxy indices", proxy.name()),
            bytemuck::cast_slice(index_data),
            vk::BufferUsageFlags::INDEX_BUFFER,
        )?;
        Ok(ProxyPass {
            pipeline,
            indices,
            index_count: index_data.len() as u32,
            shader,
            proxy,
            effects,
            records,
        })
    }

    /// Whether a pass of `shader` for `effects` pulls its records, where the caller
    /// `allows` it (the device has buffer addresses; not occlusion culling's lists, drawn as
    /// instances): ellipsoids' quads and boxes, not where the push constants' last slot holds
    /// antialiasing's visibility words (`aa`) or the depth the edge pass compares with.
    pub fn pulls(shader: ProxyShader, effects: Effects, allows: bool) -> bool {
        allows
            && !matches!(shader, ProxyShader::Edge | ProxyShader::Cone { .. })
            && !effects.aa_recast()
    }

    /// Draws the `ranges` (first, count) of `glyphs` inside the target's rendering; `frame` is
    /// a [`FrameConstants`](crate::scene::FrameConstants) or, with effects, an
    /// [`EffectFrameConstants`].
    pub fn draw<F: bytemuck::Pod>(
        &self,
        pass: &mut RenderPass<'_, '_>,
        frame: &F,
        glyphs: &InstanceBuffer,
        ranges: &[(u32, u32)],
    ) {
        if self.records == RecordSource::Pulled {
            let offset = EffectFrameConstants::records_offset(self.effects);
            debug_assert_eq!(
                std::mem::size_of::<F>() as u32,
                EffectFrameConstants::push_size(self.effects)
            );
            let address = glyphs.buffer.device_address();
            pass.bind_pipeline_with_address(&self.pipeline, frame, address, offset)
                .indexed_pulled(
                    (&self.indices, vk::IndexType::UINT16),
                    indices_per_proxy(self.proxy),
                    proxy_corners(self.proxy),
                    pulled_chunk(self.proxy),
                    ranges,
                );
            return;
        }
        pass.bind_pipeline(&self.pipeline, frame).indexed_instanced(
            &[&glyphs.buffer],
            (&self.indices, vk::IndexType::UINT16),
            self.index_count,
            ranges,
        );
    }

    /// Indices per proxy (the indirect draws' index count).
    pub fn index_count(&self) -> u32 {
        self.index_count
    }

    /// Draws the records in `list` that the indirect command at `args` names (occlusion
    /// culling's early or late pass); `frame` as in `draw`. A pass built with
    /// [`RecordSource::ListedOrigins`] also reads the records' indices, `origins` (the same
    /// slots).
    pub fn draw_listed<F: bytemuck::Pod>(
        &self,
        pass: &mut RenderPass<'_, '_>,
        frame: &F,
        list: &Buffer,
        origins: Option<&Buffer>,
        args: (&Buffer, u64),
    ) {
        let both;
        let listed_origins = self.records == RecordSource::ListedOrigins;
        let streams: &[&Buffer] = match origins.filter(|_| listed_origins) {
            Some(origins) => {
                both = [list, origins];
                &both
            }
            None => std::slice::from_ref(&list),
        };
        pass.bind_pipeline(&self.pipeline, frame)
            .indexed_indirect_instanced(streams, (&self.indices, vk::IndexType::UINT16), args);
    }
}

#[cfg(test)]
mod tests {
    #[test]
    fn box_is_closed_and_outward() {
        let idx = super::box_indices();
        let mut edges = std::collections::HashMap::new();
        for t in idx.chunks(3) {
            for k in 0..3 {
                *edges.entry((t[k], t[(k + 1) % 3])).or_insert(0) += 1;
            }
        }
        // Every directed edge once, and its reverse once: closed and consistently wound.
        for (&(a, b), &n) in &edges {
            assert_eq!(n, 1);
            assert_eq!(edges.get(&(b, a)), Some(&1));
        }
        assert_eq!(edges.len(), 36);
    }
}
