//! Every (shader file, `#define`s) the engine creates a pipeline from: the build script compiles
//! exactly these, for both API paths, into the binary. A pipeline asking for a pair not listed
//! here fails with an error naming it and this file (the GPU tests create every pipeline).
//!
//! Defines are the switches the GLSL reads (`#ifdef`): each pipeline below lists its own.

/// The map effects' defines (effects.glsl): EFFECT_MAPS with either, and each one's own.
fn map_defines(ao: bool, shadows: bool) -> Vec<(&'static str, &'static str)> {
    let mut d = Vec::new();
    if ao || shadows {
        d.push(("EFFECT_MAPS", "1"));
    }
    if ao {
        d.push(("EFFECT_AO", "1"));
    }
    if shadows {
        d.push(("EFFECT_SHADOWS", "1"));
    }
    d
}

/// `(file under shaders/, defines)`; duplicates are removed by the caller.
pub fn shader_variants() -> Vec<(&'static str, Vec<(&'static str, &'static str)>)> {
    let mut out = Vec::new();
    // Each pipeline exists with and without the debug attachment (normal, steps, size), used by
    // `accuracy` and the stability tests.
    for debug in [false, true] {
        let base: Vec<(&str, &str)> = if debug {
            vec![("DEBUG_OUTPUTS", "1")]
        } else {
            Vec::new()
        };
        let with = |extra: &[(&'static str, &'static str)]| {
            let mut d = base.clone();
            d.extend_from_slice(extra);
            d
        };
        let mut add = |files: &[&'static str], defines: Vec<(&'static str, &'static str)>| {
            for f in files {
                out.push((*f, defines.clone()));
            }
        };
        // Polygon glyphs (render/mesh.rs), also with each non-empty subset of the map effects
        // (ao, shadows), drawn whole or from occlusion culling's list.
        add(&["ellipsoid_mesh.vert", "glyph_mesh.frag"], with(&[]));
        for set in 1..4u32 {
            let mut maps = with(&map_defines(set & 1 != 0, set & 2 != 0));
            add(&["ellipsoid_mesh.vert", "glyph_mesh.frag"], maps.clone());
            maps.push(("LISTED_ORIGINS", "1"));
            add(&["ellipsoid_mesh.vert", "glyph_mesh.frag"], maps);
        }
        // Proxies (render/box_proxy.rs): boxes and tight quads around each glyph.
        let fragments = [
            "ellipsoid_sdf.frag",
            "ellipsoid_analytic.frag",
            "box_flat.frag",
            "superquadric_sdf.frag",
        ];
        add(&["ellipsoid_box.vert"], with(&[]));
        add(&fragments, with(&[]));
        add(&["ellipsoid_quad.vert"], with(&[("QUAD_PROXY", "1")]));
        add(&fragments, with(&[("QUAD_PROXY", "1")]));
        add(
            &["ellipsoid_quad.vert", "superquadric_sdf.frag"],
            with(&[("QUAD_PROXY", "1"), ("QUAD_BOUNDS_BOX", "1")]),
        );
        add(&["cone_box.vert", "cone_sdf.frag"], with(&[]));
        // Cones with every non-empty subset of the effects: their maps (render/effect_maps.rs)
        // and recording their ids for antialiasing (render/antialias.rs).
        for set in 1..8u32 {
            let mut effects = map_defines(set & 1 != 0, set & 2 != 0);
            if set & 4 != 0 {
                effects.push(("EFFECT_AA", "1"));
            }
            add(&["cone_box.vert", "cone_sdf.frag"], with(&effects));
        }
        // Ambient occlusion and shadows (render/effect_maps.rs) and antialiasing
        // (render/antialias.rs) in the sdf and analytic proxies: every non-empty subset of the
        // three (antialiasing's compute passes are listed below).
        for set in 1..8u32 {
            let mut effects = map_defines(set & 1 != 0, set & 2 != 0);
            if set & 4 != 0 {
                effects.push(("EFFECT_AA", "1"));
            }
            let files = ["ellipsoid_sdf.frag", "ellipsoid_analytic.frag"];
            add(&["ellipsoid_box.vert"], with(&effects));
            add(&files, with(&effects));
            let mut quad = with(&effects);
            quad.push(("QUAD_PROXY", "1"));
            add(&["ellipsoid_quad.vert"], quad.clone());
            add(&files, quad.clone());
            // The same under occlusion culling: its listed copies with their record indices.
            let mut listed = with(&effects);
            listed.push(("LISTED_ORIGINS", "1"));
            add(&["ellipsoid_box.vert"], listed.clone());
            add(&files, listed);
            quad.push(("LISTED_ORIGINS", "1"));
            add(&["ellipsoid_quad.vert"], quad.clone());
            add(&files, quad);
        }
        // Antialiasing by coverage (render/edge_blend.rs) with each subset of the map effects:
        // in boxes the glyph pass (sdf and analytic) drawing the inside pixels and the edge
        // pass in quads around them; in quads the glyph pass drawing both (AA_ONE_PASS). Not
        // under occlusion culling: refused.
        for set in 0..4u32 {
            let mut glyph = with(&map_defines(set & 1 != 0, set & 2 != 0));
            glyph.push(("AA_COVERAGE", "1"));
            let files = ["ellipsoid_sdf.frag", "ellipsoid_analytic.frag"];
            add(&["ellipsoid_box.vert"], glyph.clone());
            add(&files, glyph.clone());
            let mut edge = glyph.clone();
            edge.push(("AA_EDGE", "1"));
            add(&["ellipsoid_quad.vert", "ellipsoid_edge.frag"], edge);
            glyph.push(("QUAD_PROXY", "1"));
            glyph.push(("AA_ONE_PASS", "1"));
            add(&["ellipsoid_quad.vert"], glyph.clone());
            add(&files, glyph);
        }
        // The compute splat (render/splat.rs): its march, the resolve pass, and the raster half
        // for the glyphs too large to splat, in quads.
        let marches: [(&str, Vec<(&'static str, &'static str)>); 3] = [
            ("ellipsoid_analytic.frag", vec![]),
            (
                "ellipsoid_sdf.frag",
                vec![("SPLAT_MARCH_SDF", "1"), ("SPLAT_MARCH_BOUND", "0")],
            ),
            (
                "ellipsoid_sdf.frag",
                vec![("SPLAT_MARCH_SDF", "1"), ("SPLAT_MARCH_BOUND", "2")],
            ),
        ];
        // Each also with every non-empty subset of the effects (ao, shadows, aa).
        for (raster_fragment, march) in marches {
            for set in 0..8u32 {
                let mut splat = with(&march);
                splat.extend(map_defines(set & 1 != 0, set & 2 != 0));
                if set & 4 != 0 {
                    splat.push(("EFFECT_AA", "1"));
                }
                add(
                    &[
                        "ellipsoid_splat.comp",
                        "splat_resolve.vert",
                        "splat_resolve.frag",
                    ],
                    splat.clone(),
                );
                let mut raster = splat;
                raster.extend_from_slice(&[
                    ("SPLAT_PARAMS", "1"),
                    ("LISTED_INSTANCES", "1"),
                    ("QUAD_PROXY", "1"),
                ]);
                add(&["ellipsoid_quad.vert", raster_fragment], raster);
            }
        }
        // The slice underlay (render/underlay.rs).
        add(&["underlay.vert", "underlay.frag"], with(&[]));
        // Orientation letters (render/label_overlay.rs).
        add(&["label.vert", "label.frag"], with(&[]));
    }
    // Every proxy glyph pipeline but occlusion culling's, the splat's raster half, the edge
    // pass and those with `aa` also pulls its records (render/box_proxy.rs, `pulls`): the same
    // shaders with PULLED_RECORDS.
    let pulled: Vec<_> = out
        .iter()
        .filter(|(f, d)| {
            let has = |k: &str| d.iter().any(|(name, _)| *name == k);
            let proxy_files = [
                "ellipsoid_box.vert",
                "ellipsoid_quad.vert",
                "ellipsoid_sdf.frag",
                "ellipsoid_analytic.frag",
                "box_flat.frag",
                "superquadric_sdf.frag",
            ];
            proxy_files.contains(f)
                && !has("EFFECT_AA")
                && !has("AA_EDGE")
                && !has("LISTED_ORIGINS")
                && !has("LISTED_INSTANCES")
                && !has("SPLAT_PARAMS")
        })
        .map(|(f, d)| {
            let mut d = d.clone();
            d.push(("PULLED_RECORDS", "1"));
            (*f, d)
        })
        .collect();
    out.extend(pulled);
    // Antialiasing by coverage's crossings (render/crossings.rs), with each subset of the map
    // effects, with and without the debug attachment.
    for debug in [false, true] {
        for set in 0..4u32 {
            let mut d = map_defines(set & 1 != 0, set & 2 != 0);
            if debug {
                d.push(("DEBUG_OUTPUTS", "1"));
            }
            d.extend([
                ("AA_COVERAGE", "1"),
                ("QUAD_PROXY", "1"),
                ("AA_ONE_PASS", "1"),
                ("PULLED_RECORDS", "1"),
                ("AA_CROSSINGS", "1"),
            ]);
            out.push(("ellipsoid_quad.vert", d.clone()));
            out.push(("ellipsoid_crossing.frag", d));
        }
    }
    // Occlusion culling (render/occlusion.rs).
    out.push(("occlusion_cull.comp", Vec::new()));
    out.push(("depth_pyramid.comp", Vec::new()));
    // The effect maps, once per scene (render/effect_maps.rs).
    out.push(("effect_maps.comp", Vec::new()));
    // Antialiasing (render/antialias.rs): the silhouette listing, and the shading for each
    // subset of the map effects it shades with, with and without the scene's cones.
    out.push(("antialias_classify.comp", Vec::new()));
    for set in 0..8u32 {
        let mut maps = map_defines(set & 1 != 0, set & 2 != 0);
        if set & 4 != 0 {
            maps.push(("AA_CONES", "1"));
        }
        out.push(("antialias_shade.comp", maps));
    }
    out
}

/// The lookup key of a define set: sorted by name, `A=1,B=2`, so that the order a pipeline
/// pushes its defines in does not matter.
pub fn defines_key(defines: &[(&str, &str)]) -> String {
    let mut d: Vec<String> = defines.iter().map(|(k, v)| format!("{k}={v}")).collect();
    d.sort();
    d.join(",")
}
