//! From a scene to pixels: the glyph buffers, one pass per method (built only when asked for),
//! and the offscreen target they draw into.

pub mod antialias;
pub mod box_proxy;
pub mod crossings;
pub mod culling;
pub mod edge_blend;
pub mod effect_maps;
pub mod instances;
pub mod label_overlay;
pub mod labels;
pub mod mesh;
pub mod method;
pub mod occlusion;
pub mod spec_constants;
pub mod splat;
pub mod target;
pub mod underlay;

use std::collections::HashMap;
use std::sync::Arc;

use ash::vk;
use glam::DVec3;

pub use method::{
    poly_level, DistanceBound, Method, NormalMethod, Proxy, SdfSettings, SplatMarch, SplatSettings,
    POLY_LEVELS,
};
pub use occlusion::Culling;
pub use target::{Attachments, RenderTarget, RenderedImage};

use crate::error::Result;
use crate::scene::camera::{DepthMap, Projection};
use crate::scene::effects::{cone_bounding_radius, EffectParams, Effects};
use crate::scene::{Camera, EllipsoidInstance, FrameConstants, Scene};
use crate::vk::command::{submit_once, Encoder, RenderPass};
use crate::vk::{Context, Image};
use antialias::AntialiasPass;
use box_proxy::{ProxyPass, ProxyShader, RecordSource};
use crossings::CrossingPass;
use culling::{visible_ranges, Brick, BrickSorter, Frustum};
use edge_blend::EdgeDepth;
use effect_maps::{EffectFrameConstants, EffectMaps};
use instances::InstanceBuffer;
use label_overlay::LabelPass;
use mesh::MeshPass;
use occlusion::{OcclusionCuller, LATE_DRAW};
use splat::SplatPass;
use underlay::UnderlayPass;

/// Triangles wound counter-clockwise seen from outside face the camera. The projection negates
/// clip y and Vulkan's framebuffer y points down; the two flips cancel, so outward
/// counter-clockwise triangles keep Vulkan's COUNTER_CLOCKWISE orientation.
pub(crate) const FRONT_FACE: vk::FrontFace = vk::FrontFace::COUNTER_CLOCKWISE;

/// Cone settings: more steps than ellipsoids need, since f_C is only a lower bound of the
/// distance near the rim and the apex.
const CONE_SHADER: ProxyShader = ProxyShader::Cone {
    max_steps: 160,
    hit_eps: 1e-4,
};

/// The proxy fragment shader a method uses and the proxy it draws, if it draws proxies.
fn proxy_shader(method: Method) -> Option<(ProxyShader, Proxy)> {
    let shader = match method {
        Method::Sdf(s) => ProxyShader::Sdf(SdfSettings {
            proxy: Proxy::default(),
            ..s
        }),
        Method::Analytic(_) => ProxyShader::Analytic,
        Method::Boxes(_) => ProxyShader::Bare,
        Method::Superquadric { gamma_x100, .. } => ProxyShader::Superquadric { gamma_x100 },
        Method::Poly(_) | Method::PolyAuto | Method::Splat(_) => return None,
    };
    Some((shader, method.proxy()?))
}

/// Whether antialiasing by coverage draws `method`'s edge pixels in a pass of their own: in
/// box proxies, whose faces do not reach the pixels just outside the silhouette (a quad's
/// glyph pass blends its own: render::edge_blend).
pub(crate) fn coverage_edge_pass(method: Method, effects: Effects) -> bool {
    effects.aa_coverage() && proxy_shader(method).is_some_and(|(_, proxy)| proxy == Proxy::Box)
}

/// Renders one scene with any method, into one offscreen target.
pub struct Renderer {
    ctx: Arc<Context>,
    target: RenderTarget,
    /// World position that GPU coordinates are relative to (the scene's centre).
    origin: DVec3,
    radius: f64,
    /// Distance from `origin` to the farthest thing drawn (glyphs and underlays): the
    /// orthographic far plane lies beyond it.
    reach: f64,
    /// The projection the pipelines are built for ([`Renderer::set_projection`]).
    projection: Projection,
    background: [f32; 3],
    ellipsoids: Option<InstanceBuffer>,
    cones: Option<InstanceBuffer>,
    proxies: Vec<ProxyPass>,
    /// The polygon passes by sphere vertices, effects variant and listed origins.
    poly: HashMap<(u32, Effects, bool), MeshPass>,
    splats: Vec<SplatPass>,
    /// Whether `record` draws the cones (a viewer toggles them).
    show_cones: bool,
    /// Whether `record` draws the orientation letters.
    show_labels: bool,
    /// The ellipsoid instances in spatial bricks, for culling and level of detail.
    bricks: Vec<Brick>,
    /// Which glyphs are skipped (default: bricks outside the view frustum).
    culling: Culling,
    /// The per-glyph occlusion culler, built when occlusion culling is first used.
    occlusion: Option<OcclusionCuller>,
    /// The slices' underlays, when the scene has any.
    underlay: Option<UnderlayPass>,
    /// The orientation letters, when asked for ([`Renderer::set_orientation_labels`]).
    labels: Option<LabelPass>,
    /// The effects frames are drawn with ([`Renderer::set_effects`]).
    effects: Effects,
    /// Their per-glyph maps (both effects, one per resolution asked for), built when an effect
    /// is first asked for: switching between ao, shadows and both rebuilds nothing.
    effect_maps: Vec<EffectMaps>,
    /// The scene's effect parameters, read once (its glyphs and light do not change).
    effect_params: Option<EffectParams>,
    /// Antialiasing's visibility words, listing and shading passes, built when `aa` is first drawn.
    antialias: Option<AntialiasPass>,
    /// Antialiasing by coverage's copy of the depth drawn, built when `aa=coverage` is first
    /// drawn.
    edge_depth: Option<EdgeDepth>,
    /// The pairs of glyphs that cut each other (render::crossings), found when `aa=coverage`
    /// is first asked for.
    crossing_pairs: Option<Vec<crossings::CrossingPair>>,
    /// Their pass, built for the effects it shades with, when a scene has any.
    crossings: Vec<CrossingPass>,
}

impl Renderer {
    /// A renderer for `scene` drawing into a colour + depth target of `size` (width, height).
    pub fn new(ctx: &Arc<Context>, scene: &Scene, size: (u32, u32)) -> Result<Self> {
        Self::with_attachments(ctx, scene, size, Attachments::Color)
    }

    /// A renderer whose target (and pipelines) also write the debug attachment.
    pub fn with_attachments(
        ctx: &Arc<Context>,
        scene: &Scene,
        size: (u32, u32),
        attachments: Attachments,
    ) -> Result<Self> {
        let target = RenderTarget::new(ctx, size.0, size.1, attachments)?;
        let (origin, radius) = scene.bounding_sphere();
        // Stored in brick order (a visible brick is one range of the instance buffer), packed
        // straight into upload memory as the scene streams its glyphs: the host never holds
        // all of them (README, "Memory").
        let mut bricks = Vec::new();
        let ellipsoids = match BrickSorter::new(|| scene.ellipsoid_centers()) {
            None => None,
            Some(mut sorter) => {
                let buffer =
                    InstanceBuffer::ellipsoids_with(ctx, scene.ellipsoid_count(), |records| {
                        for e in scene.ellipsoids() {
                            let slot = sorter.place(&e);
                            records[slot] = EllipsoidInstance::pack(&e, origin);
                        }
                        Ok(())
                    })?;
                bricks = sorter.finish();
                buffer
            }
        };
        let cones = InstanceBuffer::cones(ctx, &scene.cones, origin)?;
        let underlays: Vec<_> = scene
            .fields
            .iter()
            .filter_map(|f| f.underlay.clone())
            .collect();
        let reach = underlays
            .iter()
            .flat_map(|u| {
                let c = u.corner;
                [c, c + u.edge_u, c + u.edge_v, c + u.edge_u + u.edge_v]
            })
            .map(|p| (p - origin).length())
            .fold(radius, f64::max);
        let underlay = match underlays.is_empty() {
            true => None,
            false => Some(UnderlayPass::new(ctx, &underlays, attachments)?),
        };
        Ok(Renderer {
            ctx: ctx.clone(),
            target,
            origin,
            radius,
            reach,
            projection: scene.camera_or_default().projection,
            background: scene.background,
            ellipsoids,
            cones,
            proxies: Vec::new(),
            poly: HashMap::new(),
            splats: Vec::new(),
            show_cones: true,
            show_labels: false,
            bricks,
            culling: Culling::Frustum,
            occlusion: None,
            underlay,
            labels: None,
            effects: Effects::NONE,
            effect_maps: Vec::new(),
            effect_params: None,
            antialias: None,
            edge_depth: None,
            crossing_pairs: None,
            crossings: Vec::new(),
        })
    }

    /// The device it renders on.
    pub fn context(&self) -> &Arc<Context> {
        &self.ctx
    }

    /// The target's size (width, height) in pixels.
    pub fn size(&self) -> (u32, u32) {
        let e = self.target.extent();
        (e.width, e.height)
    }

    /// Number of ellipsoid glyphs on the device.
    pub fn glyph_count(&self) -> u32 {
        self.ellipsoids.as_ref().map_or(0, |e| e.count)
    }

    /// How many of the proxy pipelines built so far pull their records (quads drawn many per
    /// draw: render::box_proxy::RecordSource::Pulled) rather than take them as instances.
    pub fn pulled_pipelines(&self) -> usize {
        self.proxies
            .iter()
            .filter(|p| p.records == RecordSource::Pulled)
            .count()
    }

    /// Names of the pipelines built so far (what "model only what the scene requires" means
    /// in practice: a scene without ellipsoids builds none).
    pub fn built_pipelines(&self) -> Vec<String> {
        let mut v: Vec<String> = self
            .proxies
            .iter()
            .map(|p| {
                // Cones always draw boxes; for ellipsoids the default proxy goes unsaid.
                let name = if p.proxy == Proxy::default() || p.shader == CONE_SHADER {
                    p.shader.label()
                } else {
                    format!("{} ({} proxies)", p.shader.label(), p.proxy.name())
                };
                match (p.effects.any(), p.records == RecordSource::ListedOrigins) {
                    (true, true) => format!("{name} with {}, listed", p.effects),
                    (true, false) => format!("{name} with {}", p.effects),
                    (false, _) => name,
                }
            })
            .collect();
        v.extend(self.splats.iter().map(|p| match p.effects.any() {
            false => format!("splat[{}]", p.settings.label()),
            true => format!("splat[{}, effects {}]", p.settings.label(), p.effects),
        }));
        if let Some(a) = &self.antialias {
            v.extend(a.pipeline_names());
        }
        v.extend(
            self.crossings
                .iter()
                .map(|c| format!("crossings with {}", c.effects)),
        );
        let mut polys: Vec<(u32, String)> = self
            .poly
            .iter()
            .map(|(&(n, effects, listed), _)| {
                let listed = if listed { ", listed" } else { "" };
                match effects.any() {
                    false => (n, format!("poly{n}")),
                    true => (n, format!("poly{n}[effects {effects}{listed}]")),
                }
            })
            .collect();
        polys.sort_unstable();
        v.extend(polys.into_iter().map(|(_, name)| name));
        v
    }

    /// Whether the scene has any glyphs on the device (an empty scene draws only background).
    pub fn has_instance_buffer(&self) -> bool {
        self.ellipsoids.is_some() || self.cones.is_some()
    }

    /// Number of cone glyphs on the device.
    pub fn cone_count(&self) -> u32 {
        self.cones.as_ref().map_or(0, |c| c.count)
    }

    /// Chooses how glyphs are culled (frustum culling of bricks by default). Occlusion culling
    /// needs buffer device addresses and `drawIndirectFirstInstance`; it applies to the raster
    /// methods (proxies and `polyN`), the others keep frustum culling.
    pub fn set_culling(&mut self, culling: Culling) -> Result<()> {
        if culling == Culling::Occlusion && !self.ctx.info.occlusion_culling {
            return Err(crate::error::Error::MissingFeature(format!(
                "--cull occlusion needs bufferDeviceAddress and drawIndirectFirstInstance \
                 (device {})",
                self.ctx.info.name
            )));
        }
        self.culling = culling;
        Ok(())
    }

    /// How glyphs are culled now.
    pub fn culling(&self) -> Culling {
        self.culling
    }

    /// With occlusion culling: the glyphs the early and the late pass drew in the last
    /// finished frame (read from the device; call after the frame's fence).
    pub fn occlusion_drawn(&self) -> Result<Option<(u32, u32)>> {
        self.occlusion.as_ref().map(|o| o.drawn()).transpose()
    }

    /// Draws frames with `effects` from now on (README, "Effects"). The first time an effect is
    /// asked for at a map resolution every glyph's map (ellipsoids and cones) is computed, both
    /// effects at once, from `scene`'s glyphs (the scene this renderer was made from) and its
    /// light, read the first time; with no effect nothing is built. Switching between effects
    /// whose maps exist builds nothing. They apply to the `sdf`, `analytic` and `splat`
    /// methods, ambient occlusion and shadows also to the polygons, with any culling; the
    /// scene's cones are drawn with the frame's effects.
    pub fn set_effects(&mut self, scene: &Scene, effects: Effects) -> Result<()> {
        if self.cones.is_some() && effects.aa_coverage() {
            return Err(crate::error::Error::Usage(format!(
                "--effects {effects}: antialiasing by coverage (aa=coverage) has no edge pass \
                 for cones, and this scene has {} (aa or aa=N antialias cones)",
                self.cone_count()
            )));
        }
        if effects.maps() {
            let params = *self
                .effect_params
                .get_or_insert_with(|| scene.effect_params());
            let resolution = self.map_resolution(effects);
            let current = self.effect_maps.iter().any(|m| m.resolution == resolution);
            if !current && self.has_instance_buffer() {
                let spheres = self.instance_spheres(scene);
                let cones = self.cone_count() as usize;
                if spheres.len() != self.glyph_count() as usize + cones {
                    return Err(crate::error::Error::Internal(format!(
                        "set_effects: the scene has {} glyphs, the renderer {}",
                        spheres.len(),
                        self.glyph_count() as usize + cones
                    )));
                }
                self.effect_maps.push(EffectMaps::build(
                    &self.ctx,
                    self.ellipsoids.as_ref(),
                    self.cones.as_ref(),
                    &spheres,
                    params,
                    resolution,
                )?);
            }
        }
        if effects.aa_coverage() && self.crossing_pairs.is_none() {
            self.crossing_pairs = Some(crossings::crossing_pairs(scene, self.origin));
        }
        if effects.aa_recast() && !self.target.storage {
            // Antialiasing's shading pass writes the colour image from a compute shader.
            let size = self.size();
            self.target = RenderTarget::with_storage(
                &self.ctx,
                size.0,
                size.1,
                self.target.attachments,
                true,
            )?;
        }
        self.effects = effects;
        Ok(())
    }

    /// The effects frames are drawn with.
    pub fn effects(&self) -> Effects {
        self.effects
    }

    /// The map resolution `effects` are drawn with in this renderer's scene (the default
    /// depends on whether it has cones: [`Effects::map_resolution`]).
    pub fn map_resolution(&self, effects: Effects) -> u32 {
        effects.map_resolution(self.cone_count() > 0)
    }

    /// The effect maps the current effects read, once built.
    pub fn effect_maps(&self) -> Option<&EffectMaps> {
        let resolution = self.map_resolution(self.effects);
        self.effect_maps
            .iter()
            .find(|m| m.resolution == resolution)
            .filter(|_| self.effects.maps())
    }

    /// Every ellipsoid's bounding sphere (centre, largest radius) in instance order, then every
    /// cone's: the brick sort run again over the scene (it is deterministic), so that no slot
    /// table is kept for scenes without effects.
    fn instance_spheres(&self, scene: &Scene) -> Vec<(DVec3, f64)> {
        let mut spheres = vec![(DVec3::ZERO, 0.0); scene.ellipsoid_count()];
        if let Some(mut sorter) = BrickSorter::new(|| scene.ellipsoid_centers()) {
            for e in scene.ellipsoids() {
                let slot = sorter.place(&e);
                spheres[slot] = (e.center, e.radii.max_element());
            }
        }
        spheres.extend(scene.cones.iter().map(|c| {
            let cos = c.half_angle_deg.to_radians().cos();
            (c.center, cone_bounding_radius(c.half_size, cos))
        }));
        spheres
    }

    /// Whether `method` can be drawn with some effect: sdf and analytic (box or quad proxies)
    /// and splat have all three, the polygon methods ambient occlusion and shadows.
    pub fn has_effects(method: Method) -> bool {
        matches!(
            method,
            Method::Sdf(_)
                | Method::Analytic(_)
                | Method::Splat(_)
                | Method::Poly(_)
                | Method::PolyAuto
        )
    }

    /// Whether `method` can be drawn with all of `effects`.
    pub fn supports_effects(method: Method, effects: Effects) -> bool {
        match method {
            Method::Poly(_) | Method::PolyAuto => effects.aa.is_none(),
            // Antialiasing by coverage: the ellipsoids' raster methods (render::edge_blend).
            Method::Splat(_) if effects.aa_coverage() => false,
            _ => Self::has_effects(method) || !effects.any(),
        }
    }

    /// Why `method` cannot be drawn with `effects` (the error's text), or None where it can.
    pub fn effects_refusal(method: Method, effects: Effects) -> Option<String> {
        if Self::supports_effects(method, effects) {
            return None;
        }
        Some(match method {
            Method::Splat(_) => format!(
                "--effects {effects}: antialiasing by coverage (aa=coverage) applies to the sdf \
                 and analytic methods, not {method} (splat has aa and aa=N)"
            ),
            Method::Poly(_) | Method::PolyAuto => format!(
                "--effects {effects}: antialiasing (aa) applies to the sdf, analytic and splat \
                 methods, not {method} (polygon glyphs have ao and shadows)"
            ),
            _ => format!(
                "--effects {effects} applies to the sdf and analytic methods, splat and the \
                 polygons (ao and shadows), not {method}"
            ),
        })
    }

    /// The effects `method` is drawn with: the renderer's for the methods that have them.
    fn effects_for(&self, method: Method) -> Effects {
        match Self::supports_effects(method, self.effects) {
            true => self.effects,
            false => Effects::NONE,
        }
    }

    /// The effects the cones are drawn with in frames of `method`: the frame's (the
    /// ellipsoids' method's, or in a scene of cones alone the renderer's).
    fn cone_effects(&self, method: Method) -> Effects {
        match self.ellipsoids {
            Some(_) => self.effects_for(method),
            None => self.effects,
        }
    }

    /// The effects a frame of `method` is drawn with: the ellipsoids', or in a scene of cones
    /// alone the cones'.
    fn frame_effects(&self, method: Method) -> Effects {
        match self.ellipsoids {
            Some(_) => self.effects_for(method),
            None => self.cone_effects(method),
        }
    }

    /// Whether `method` is drawn with occlusion culling under the current setting.
    fn occlusion_culls(&self, method: Method) -> bool {
        self.culling == Culling::Occlusion
            && matches!(
                method,
                Method::Sdf(_)
                    | Method::Analytic(_)
                    | Method::Boxes(_)
                    | Method::Superquadric { .. }
                    | Method::Poly(_)
            )
    }

    /// The projection every camera is drawn with: the scene camera's when the renderer was made,
    /// or the last [`Renderer::set_projection`]'s (a camera's own `projection` field is not
    /// consulted per frame, since the pipelines are specialised for one).
    pub fn projection(&self) -> Projection {
        self.projection
    }

    /// Draws with `projection` from now on: the passes built for the other one are dropped
    /// (the device must be done with them: wait for the frames in flight first) and rebuilt
    /// by the next `prepare`.
    pub fn set_projection(&mut self, projection: Projection) {
        if projection != self.projection {
            self.projection = projection;
            self.proxies.clear();
            self.poly.clear();
            self.splats.clear();
            self.occlusion = None;
            self.antialias = None;
            self.crossings.clear();
        }
    }

    /// `camera` as this renderer draws it (with its projection).
    pub fn drawn_camera(&self, camera: &Camera) -> Camera {
        camera.with_projection(self.projection)
    }

    /// Draws the orientation letters (R/L/A/P/S/I, [`labels`]) over frames recorded from now
    /// on, or stops; the pipeline is built the first time they are asked for.
    pub fn set_orientation_labels(&mut self, shown: bool) -> Result<()> {
        if shown && self.labels.is_none() {
            self.labels = Some(LabelPass::new(&self.ctx, self.target.attachments)?);
        }
        self.show_labels = shown;
        Ok(())
    }

    /// Whether frames get the orientation letters.
    pub fn orientation_labels(&self) -> bool {
        self.show_labels
    }

    /// Shows or hides the cones in frames recorded from now on (shown by default).
    pub fn set_cones_visible(&mut self, visible: bool) {
        self.show_cones = visible;
    }

    /// The offscreen colour image (RGBA8 UNORM), in COLOR_ATTACHMENT_OPTIMAL after `record`:
    /// what a window copies to its swapchain image.
    pub fn color_image(&self) -> &Image {
        &self.target.color
    }

    /// Replaces the offscreen target with one of `size` (a window resize); nothing when the
    /// size is unchanged. The device must be done with the old target (wait for the frames in
    /// flight first).
    pub fn resize(&mut self, size: (u32, u32)) -> Result<()> {
        if self.size() != size {
            self.target = RenderTarget::with_storage(
                &self.ctx,
                size.0,
                size.1,
                self.target.attachments,
                self.target.storage,
            )?;
            for p in &mut self.splats {
                p.resize(&self.ctx, size)?;
            }
            if let Some(o) = &mut self.occlusion {
                o.resize(&self.ctx, size)?;
            }
            if let Some(a) = &mut self.antialias {
                a.resize(&self.ctx, size, &self.target.color)?;
            }
            if let Some(d) = &mut self.edge_depth {
                d.resize(&self.ctx, size)?;
            }
        }
        Ok(())
    }

    /// Builds what `method` needs, once; nothing for glyph kinds the scene does not have.
    pub fn prepare(&mut self, method: Method) -> Result<()> {
        if let (Some(_), Some(why)) = (
            &self.ellipsoids,
            Self::effects_refusal(method, self.effects),
        ) {
            return Err(crate::error::Error::Usage(why));
        }
        if self.occlusion_culls(method) && self.effects_for(method).aa_coverage() {
            // Its edges blend in draw order, and occlusion culling's two lists draw the glyphs in
            // another order than the bricks: not the frustum-culled image where several glyphs'
            // edges share a pixel (thousands of pixels in tests/occlusion.rs's dense grid).
            return Err(crate::error::Error::Usage(format!(
                "--effects {}: antialiasing by coverage (aa=coverage) is not drawn under \
                 occlusion culling (--cull occlusion); use --cull frustum or aa",
                self.effects
            )));
        }
        let cone_variant = self.cone_effects(method).shader_variant();
        if self.cones.is_some()
            && !self
                .proxies
                .iter()
                .any(|p| p.shader == CONE_SHADER && p.effects == cone_variant)
        {
            self.proxies.push(ProxyPass::new(
                &self.ctx,
                CONE_SHADER,
                Proxy::Box,
                self.target.attachments,
                self.projection,
                cone_variant,
                RecordSource::Instances,
            )?);
        }
        let effects = self.frame_effects(method);
        if coverage_edge_pass(method, effects)
            && self.ellipsoids.is_some()
            && self.edge_depth.is_none()
        {
            self.edge_depth = Some(EdgeDepth::new(&self.ctx, self.size())?);
        }
        if effects.aa_recast() {
            if self.antialias.is_none() {
                self.antialias = Some(AntialiasPass::new(
                    &self.ctx,
                    self.size(),
                    &self.target.color,
                    self.projection,
                    self.underlay.is_some(),
                    self.cones.is_some(),
                )?);
            }
            if let Some(a) = &mut self.antialias {
                a.prepare(&self.ctx, effects)?;
            }
        }
        if self.ellipsoids.is_none() {
            return Ok(());
        }
        if self.crosses(method, effects) {
            let variant = effects.shader_variant();
            let pairs = self.crossing_pairs.as_deref().unwrap_or(&[]);
            if !self.crossings.iter().any(|c| c.effects == variant) {
                if let Some(pass) = CrossingPass::new(
                    &self.ctx,
                    pairs,
                    self.target.attachments,
                    self.projection,
                    variant,
                )? {
                    self.crossings.push(pass);
                }
            }
        }
        if self.occlusion_culls(method) && self.occlusion.is_none() {
            let size = self.size();
            self.occlusion = Some(OcclusionCuller::new(
                &self.ctx,
                self.glyph_count(),
                size,
                self.projection,
            )?);
        }
        // Effects under occlusion culling: the listed copies carry their record indices.
        let listed = self.occlusion_culls(method) && effects.any();
        if let (true, Some(occ)) = (listed, &mut self.occlusion) {
            occ.keep_origins(&self.ctx)?;
        }
        // Proxies pull their records (many per draw) where the device has buffer addresses,
        // except under occlusion culling, whose lists are drawn as instances.
        let pulled = !self.occlusion_culls(method) && self.ctx.info.buffer_device_address;
        if let Some((shader, proxy)) = proxy_shader(method) {
            let variant = effects.shader_variant();
            let mut passes = vec![(shader, proxy)];
            if coverage_edge_pass(method, effects) {
                passes.push((ProxyShader::Edge, Proxy::Quad));
            }
            for (shader, proxy) in passes {
                let records = if listed {
                    RecordSource::ListedOrigins
                } else if ProxyPass::pulls(shader, variant, pulled) {
                    RecordSource::Pulled
                } else {
                    RecordSource::Instances
                };
                if !self.proxies.iter().any(|p| {
                    p.shader == shader
                        && p.proxy == proxy
                        && p.effects == variant
                        && p.records == records
                }) {
                    self.proxies.push(ProxyPass::new(
                        &self.ctx,
                        shader,
                        proxy,
                        self.target.attachments,
                        self.projection,
                        variant,
                        records,
                    )?);
                }
            }
        }
        match method {
            Method::Sdf(_)
            | Method::Analytic(_)
            | Method::Boxes(_)
            | Method::Superquadric { .. } => {}
            Method::Splat(settings) => {
                let variant = effects.shader_variant();
                if !self
                    .splats
                    .iter()
                    .any(|p| p.settings == settings && p.effects == variant)
                {
                    let count = self.glyph_count();
                    let pass = SplatPass::new(
                        &self.ctx,
                        settings,
                        variant,
                        self.target.attachments,
                        self.size(),
                        count,
                        self.projection,
                    )?;
                    self.splats.push(pass);
                }
            }
            Method::Poly(n) => self.prepare_mesh(n, effects.shader_variant(), listed)?,
            Method::PolyAuto => {
                for n in POLY_LEVELS {
                    self.prepare_mesh(n, effects.shader_variant(), false)?;
                }
            }
        }
        Ok(())
    }

    fn prepare_mesh(&mut self, n: u32, effects: Effects, listed: bool) -> Result<()> {
        let key = (n, effects, listed && effects.any());
        if !self.poly.contains_key(&key) {
            let pass = MeshPass::new(
                &self.ctx,
                n,
                self.target.attachments,
                self.projection,
                effects,
                listed,
            )?;
            self.poly.insert(key, pass);
        }
        Ok(())
    }

    /// The polygon pass of `poly{n}` for the current effects (`listed`: occlusion culling's).
    fn mesh(&self, n: u32, listed: bool) -> Option<&MeshPass> {
        let effects = self.effects_for(Method::Poly(n)).shader_variant();
        self.poly.get(&(n, effects, listed && effects.any()))
    }

    /// `frame` with the effect maps, for a polygon pass built with effects.
    fn mesh_draw(
        &self,
        mesh: &MeshPass,
        pass: &mut RenderPass<'_, '_>,
        frame: &FrameConstants,
        glyphs: &InstanceBuffer,
        ranges: &[(u32, u32)],
    ) {
        match mesh.effects.any() {
            true => {
                let push =
                    EffectFrameConstants::new(frame, self.effect_maps(), None, self.size().0);
                mesh.draw(pass, &push, glyphs, ranges);
            }
            false => mesh.draw(pass, frame, glyphs, ranges),
        }
    }

    /// Near-plane distance for a camera: a small fraction of the distance to the far side of
    /// the scene. Reversed-Z f32 depth keeps relative precision, so it can be tiny.
    pub fn near_plane(&self, camera: &Camera) -> f64 {
        ((camera.eye - self.origin).length() + self.radius) * 1e-5
    }

    /// How depth encodes view depth for `camera` as drawn: near / z, or (orthographic) affine
    /// between the near plane and a far plane beyond everything the scene draws.
    pub fn depth_map(&self, camera: &Camera) -> DepthMap {
        let camera = self.drawn_camera(camera);
        let near = self.near_plane(&camera);
        // Proxies reach past the glyphs (a box corner lies up to √3·1.02 radii from the centre,
        // every centre within `reach` of the origin and every radius below it), and a proxy
        // beyond the far plane would be clipped away: 3·reach bounds them all.
        let farthest = camera.view_depth(self.origin) + 3.0 * self.reach;
        let far = farthest.max(near) * (1.0 + 1e-3) + near;
        camera.depth_map(near, far)
    }

    /// The push constants every glyph pipeline gets for `camera` (camera.glsl's block).
    pub fn frame_constants(&self, camera: &Camera) -> FrameConstants {
        FrameConstants::new(
            &self.drawn_camera(camera),
            self.origin,
            self.depth_map(camera),
            self.size(),
            self.background,
        )
    }

    /// Records one frame (clear + draw) through `enc`. `prepare(method)` must have run.
    pub fn record(&self, enc: &mut Encoder<'_>, method: Method, camera: &Camera) {
        let camera = &self.drawn_camera(camera);
        let frame = self.frame_constants(camera);
        let mut enc = enc.label(&format!("draw {method}"));
        // The compute half of `splat` runs before rendering begins.
        let effects = self.frame_effects(method);
        let antialias = self.antialias.as_ref().filter(|_| effects.aa_recast());
        if let Some(aa) = antialias {
            // The listing and shading passes read what every glyph fragment (and the splat)
            // recorded: a rendering of its own, then compute, then rendering again.
            aa.record_clear(&mut enc);
        }
        let splat = match method {
            Method::Splat(settings) => {
                let variant = self.effects_for(method).shader_variant();
                self.splats
                    .iter()
                    .find(|p| p.settings == settings && p.effects == variant)
            }
            _ => None,
        };
        if let (Some(p), Some(glyphs)) = (splat, &self.ellipsoids) {
            let aa_words = antialias.map(|a| a.visibility_address());
            p.record_compute(&mut enc, &frame, glyphs, self.effect_maps(), aa_words);
        }
        let occlusion = self
            .occlusion
            .as_ref()
            .filter(|_| self.occlusion_culls(method));
        // The glyph ranges drawn (the visible bricks; none under occlusion culling's lists).
        let (mut pass, drawn) = if let (Some(occ), Some(glyphs)) = (occlusion, &self.ellipsoids) {
            let pass =
                self.record_occlusion_culled(&mut enc, method, &frame, glyphs, occ, antialias);
            (pass, Vec::new())
        } else {
            let mut pass = self.begin_frame_pass(&mut enc, &frame, antialias);
            let drawn = self.record_ellipsoids(&mut pass, method, camera, &frame, splat);
            (pass, drawn)
        };
        let edge_pass = coverage_edge_pass(method, effects);
        if let (true, Some(depth)) = (edge_pass, &self.edge_depth) {
            drop(pass);
            depth.record_copy(&mut enc, &self.target);
            pass = self.target.resume(&mut enc);
            self.record_coverage_edges(&mut pass, method, &frame, depth, &drawn);
        }
        self.record_crossings(&mut pass, method, &frame);
        self.record_cones(&mut pass, method, &frame, antialias);
        if let Some(aa) = antialias {
            drop(pass);
            aa.record_resolve(
                &mut enc,
                camera,
                &frame,
                self.ellipsoids.as_ref(),
                self.cones.as_ref(),
                effects,
                self.effect_maps(),
                &self.target.color,
            );
            pass = self.target.resume(&mut enc);
        }
        if let Some(labels) = self.labels.as_ref().filter(|_| self.show_labels) {
            labels.draw(&mut pass, camera, self.size());
        }
    }

    /// Whether frames of `method` with `effects` draw antialiasing by coverage's crossings
    /// (render::crossings): `aa=coverage` in the sdf and analytic methods, where the device
    /// has buffer addresses (the pass pulls its records) and the scene has glyphs that cut
    /// each other.
    fn crosses(&self, method: Method, effects: Effects) -> bool {
        effects.aa_coverage()
            && matches!(method, Method::Sdf(_) | Method::Analytic(_))
            && self.ctx.info.buffer_device_address
            && self.crossing_pairs.as_ref().is_some_and(|p| !p.is_empty())
    }

    /// Pairs of glyphs that cut each other in the scene, once `aa=coverage` has been asked
    /// for (render::crossings; None before).
    pub fn crossing_pair_count(&self) -> Option<usize> {
        self.crossing_pairs.as_ref().map(Vec::len)
    }

    /// Antialiasing by coverage's crossings, after the glyph pass (and the boxes' edge pass).
    fn record_crossings(
        &self,
        pass: &mut RenderPass<'_, '_>,
        method: Method,
        frame: &FrameConstants,
    ) {
        let effects = self.effects_for(method);
        let Some(glyphs) = self
            .ellipsoids
            .as_ref()
            .filter(|_| self.crosses(method, effects))
        else {
            return;
        };
        let variant = effects.shader_variant();
        let Some(c) = self.crossings.iter().find(|c| c.effects == variant) else {
            return;
        };
        let maps = self.effect_maps().filter(|_| effects.maps());
        let push = EffectFrameConstants::new(frame, maps, None, self.size().0);
        c.draw(pass, &push, glyphs);
    }

    /// Antialiasing by coverage (`aa=coverage`): after every ellipsoid is drawn and the depth
    /// copied (`depth`), their edge pass (render::edge_blend) over the same glyph `ranges` the
    /// glyph pass drew (never under occlusion culling: `prepare` refuses it).
    fn record_coverage_edges(
        &self,
        pass: &mut RenderPass<'_, '_>,
        method: Method,
        frame: &FrameConstants,
        depth: &EdgeDepth,
        ranges: &[(u32, u32)],
    ) {
        let effects = self.effects_for(method);
        let Some(glyphs) = self.ellipsoids.as_ref().filter(|_| effects.aa_coverage()) else {
            return;
        };
        let Some(p) = self.proxies.iter().find(|p| {
            p.shader == ProxyShader::Edge
                && p.effects == effects.shader_variant()
                && p.records != RecordSource::ListedOrigins
        }) else {
            return;
        };
        let maps = self.effect_maps().filter(|_| effects.maps());
        let push = EffectFrameConstants::new(frame, maps, Some(depth.address()), self.size().0);
        p.draw(pass, &push, glyphs, ranges);
    }

    /// The cones' draw in a frame of `method`, shown or not (a viewer toggles them), with the
    /// frame's effects: their maps, and `aa`, the frame's antialiasing, whose visibility words
    /// they record themselves in (the cone pass built for it).
    /// Cones are always sphere-traced, whatever the ellipsoids' method; both write true depth,
    /// so they cut each other correctly.
    fn record_cones(
        &self,
        pass: &mut RenderPass<'_, '_>,
        method: Method,
        frame: &FrameConstants,
        aa: Option<&AntialiasPass>,
    ) {
        let Some(cones) = self.cones.as_ref().filter(|_| self.show_cones) else {
            return;
        };
        let effects = self.cone_effects(method);
        let variant = effects.shader_variant();
        let Some(p) = self
            .proxies
            .iter()
            .find(|p| p.shader == CONE_SHADER && p.effects == variant)
        else {
            return;
        };
        let all = [(0, cones.count)];
        let maps = self.effect_maps().filter(|_| effects.maps());
        let visibility = aa.map(|a| a.visibility_address());
        match effects.any() {
            true => {
                let push = EffectFrameConstants::new(frame, maps, visibility, self.size().0);
                p.draw(pass, &push, cones, &all);
            }
            false => p.draw(pass, frame, cones, &all),
        }
    }

    /// `begin_pass`, and with antialiasing over a slice underlay the underlay as drawn copied
    /// for the samples that hit no glyph.
    fn begin_frame_pass<'e, 'a>(
        &self,
        enc: &'e mut Encoder<'a>,
        frame: &FrameConstants,
        aa: Option<&AntialiasPass>,
    ) -> RenderPass<'e, 'a> {
        match aa.and_then(|a| a.behind()) {
            Some(behind) => {
                drop(self.begin_pass(enc, frame));
                self.target.copy_color(enc, behind);
                self.target.resume(enc)
            }
            None => self.begin_pass(enc, frame),
        }
    }

    /// Starts the frame's rendering on the cleared target, the underlays drawn first.
    fn begin_pass<'e, 'a>(
        &self,
        enc: &'e mut Encoder<'a>,
        frame: &FrameConstants,
    ) -> RenderPass<'e, 'a> {
        let mut pass = self.target.begin(enc, self.background);
        if let Some(u) = &self.underlay {
            u.draw(&mut pass, frame, self.origin);
        }
        pass
    }

    /// The ellipsoids' draws inside the target's rendering, culled by bricks or not at all.
    /// Returns the ranges (first, count) of the visible bricks, empty without ellipsoids.
    fn record_ellipsoids(
        &self,
        pass: &mut RenderPass<'_, '_>,
        method: Method,
        camera: &Camera,
        frame: &FrameConstants,
        splat: Option<&SplatPass>,
    ) -> Vec<(u32, u32)> {
        let frame = *frame;
        let mut drawn = Vec::new();
        if let Some(glyphs) = &self.ellipsoids {
            let (w, h) = self.size();
            let frustum = Frustum::new(camera, w as f64 / h as f64, self.near_plane(camera));
            let ranges = if self.culling != Culling::None {
                visible_ranges(&self.bricks, &frustum)
            } else {
                vec![(0, glyphs.count)]
            };
            if let Some((shader, proxy)) = proxy_shader(method) {
                let effects = self.effects_for(method);
                if let Some(p) = self.proxies.iter().find(|p| {
                    p.shader == shader
                        && p.proxy == proxy
                        && p.effects == effects.shader_variant()
                        && p.records != RecordSource::ListedOrigins
                }) {
                    if effects.any() {
                        let maps = self.effect_maps().filter(|_| effects.maps());
                        let aa = self
                            .antialias
                            .as_ref()
                            .filter(|_| effects.aa_recast())
                            .map(|a| a.visibility_address());
                        let push = EffectFrameConstants::new(&frame, maps, aa, w);
                        p.draw(pass, &push, glyphs, &ranges);
                    } else {
                        p.draw(pass, &frame, glyphs, &ranges);
                    }
                }
            } else if let Method::Poly(n) = method {
                if let Some(p) = self.mesh(n, false) {
                    self.mesh_draw(p, pass, &frame, glyphs, &ranges);
                }
            } else if method == Method::PolyAuto {
                self.record_poly_auto(pass, &frame, glyphs, camera, &frustum);
            } else if let Some(p) = splat {
                p.record_draw(pass, &frame, glyphs, self.effect_maps());
            }
            drawn = ranges;
        }
        drawn
    }

    /// A raster method's ellipsoids with two-phase occlusion culling (see `occlusion`): the
    /// early draw, the depth pyramid and late cull between two renderings, the late draw;
    /// with the method's effects (their maps found, and antialiasing's words written, by each
    /// listed copy's record index). Returns the second rendering, still open.
    fn record_occlusion_culled<'e, 'a>(
        &self,
        enc: &'e mut Encoder<'a>,
        method: Method,
        frame: &FrameConstants,
        glyphs: &InstanceBuffer,
        occ: &OcclusionCuller,
        aa: Option<&AntialiasPass>,
    ) -> RenderPass<'e, 'a> {
        let effects = self.effects_for(method);
        let proxy = proxy_shader(method).and_then(|(shader, proxy)| {
            self.proxies.iter().find(|p| {
                p.shader == shader
                    && p.proxy == proxy
                    && p.effects == effects.shader_variant()
                    && p.records
                        == match effects.any() {
                            true => RecordSource::ListedOrigins,
                            false => RecordSource::Instances,
                        }
            })
        });
        let maps = self.effect_maps().filter(|_| effects.maps());
        let aa_words = aa.map(|a| a.visibility_address());
        let effect_frame = EffectFrameConstants::new(frame, maps, aa_words, self.size().0);
        let mesh = match method {
            Method::Poly(n) => self.mesh(n, true),
            _ => None,
        };
        let index_count = match (proxy, mesh) {
            (Some(p), _) => p.index_count(),
            (None, Some(m)) => m.index_count(),
            (None, None) => 0,
        };
        let draw = |pass: &mut RenderPass<'_, '_>, offset: u64| {
            let args = (&occ.draws, offset);
            match (proxy, mesh) {
                (Some(p), _) if effects.any() => {
                    p.draw_listed(pass, &effect_frame, &occ.list, occ.origins(), args)
                }
                (Some(p), _) => p.draw_listed(pass, frame, &occ.list, None, args),
                (None, Some(m)) if effects.any() => {
                    m.draw_listed(pass, &effect_frame, &occ.list, occ.origins(), args)
                }
                (None, Some(m)) => m.draw_listed(pass, frame, &occ.list, None, args),
                (None, None) => {}
            }
        };
        occ.record_early(enc, frame, glyphs, index_count);
        draw(&mut self.begin_frame_pass(enc, frame, aa), 0);
        self.target.copy_depth(enc, occ.depth_buffer());
        let box_bounds = matches!(method, Method::Boxes(_) | Method::Superquadric { .. });
        occ.record_late(enc, box_bounds);
        let mut pass = self.target.resume(enc);
        draw(&mut pass, LATE_DRAW);
        pass
    }

    /// `polyauto`: each visible brick drawn with the sphere resolution its largest glyph needs
    /// at the brick's nearest distance (a conservative, per-brick level of detail).
    fn record_poly_auto(
        &self,
        pass: &mut RenderPass<'_, '_>,
        frame: &FrameConstants,
        glyphs: &InstanceBuffer,
        camera: &Camera,
        frustum: &Frustum,
    ) {
        let (_, h) = self.size();
        let near = self.near_plane(camera);
        let mut by_level: HashMap<u32, Vec<(u32, u32)>> = HashMap::new();
        for b in &self.bricks {
            if self.culling != Culling::None && !frustum.sphere_visible(b.center, b.radius) {
                continue;
            }
            let dist = frustum.distance(b.center, b.radius).max(near);
            let level = poly_level(b.max_glyph_radius * camera.pixels_per_unit(dist, h));
            let ranges = by_level.entry(level).or_default();
            match ranges.last_mut() {
                Some((first, count)) if *first + *count == b.first => *count += b.count,
                _ => ranges.push((b.first, b.count)),
            }
        }
        for (&n, ranges) in &by_level {
            if let Some(p) = self.mesh(n, false) {
                self.mesh_draw(p, pass, frame, glyphs, ranges);
            }
        }
    }

    /// Renders one frame and reads colour and depth back.
    pub fn render(&mut self, method: Method, camera: &Camera) -> Result<RenderedImage> {
        self.prepare(method)?;
        submit_once(&self.ctx, "render one frame", |enc| {
            self.record(enc, method, camera);
            self.target.record_readback(enc);
        })?;
        self.target.read(self.depth_map(camera))
    }
}
