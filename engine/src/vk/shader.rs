//! GLSL → SPIR-V with shaderc (glslang), at run time from sources embedded in the binary.
//!
//! Run-time compilation lets a method add `#define`s without a rebuild and keeps one source of
//! truth in `shaders/`; errors come back with the file and line glslang reports.

use std::collections::HashMap;
use std::sync::{Arc, Mutex, OnceLock};

use ash::vk;

use super::api_path::ApiPath;
use super::Context;
use crate::error::{Error, Result, VkResultExt};

/// `(path under shaders/, its text)`, embedded at build time.
macro_rules! embed {
    ($($name:literal),* $(,)?) => {
        &[$(($name, include_str!(concat!("../../../shaders/", $name)))),*]
    };
}

/// Every shader file, by its path under `shaders/`.
const SOURCES: &[(&str, &str)] = embed!(
    "common/config.glsl",
    "common/frame.glsl",
    "common/glyph.glsl",
    "common/box_ray.glsl",
    "common/shading.glsl",
    "common/splat.glsl",
    "common/cull.glsl",
    "ellipsoid_box.vert",
    "ellipsoid_quad.vert",
    "ellipsoid_sdf.frag",
    "ellipsoid_analytic.frag",
    "box_flat.frag",
    "superquadric_sdf.frag",
    "cone_box.vert",
    "cone_sdf.frag",
    "ellipsoid_mesh.vert",
    "glyph_mesh.frag",
    "ellipsoid_splat.comp",
    "splat_resolve.vert",
    "splat_resolve.frag",
    "occlusion_cull.comp",
    "depth_pyramid.comp",
);

fn source(name: &str) -> Option<&'static str> {
    SOURCES.iter().find(|(n, _)| *n == name).map(|(_, s)| *s)
}

/// Names of all embedded shader entry files (not the includes), for tests that compile all.
pub fn shader_files() -> impl Iterator<Item = &'static str> {
    SOURCES
        .iter()
        .map(|(n, _)| *n)
        .filter(|n| !n.starts_with("common/"))
}

type Cache = Mutex<HashMap<(String, Vec<(String, String)>, &'static str), Arc<Vec<u32>>>>;

/// Compiles `name` with `defines` for an API path's SPIR-V version, caching the result for the
/// life of the process.
pub fn compile(name: &str, defines: &[(&str, &str)], path: ApiPath) -> Result<Arc<Vec<u32>>> {
    static CACHE: OnceLock<Cache> = OnceLock::new();
    let key = (
        name.to_string(),
        defines
            .iter()
            .map(|(k, v)| (k.to_string(), v.to_string()))
            .collect::<Vec<_>>(),
        path.as_str(),
    );
    let cache = CACHE.get_or_init(Default::default);
    if let Some(hit) = cache.lock().ok().and_then(|c| c.get(&key).cloned()) {
        return Ok(hit);
    }
    let words = Arc::new(compile_uncached(name, defines, path)?);
    if let Ok(mut c) = cache.lock() {
        c.insert(key, words.clone());
    }
    Ok(words)
}

/// Compiles GLSL text that is not one of the embedded files (tests use it to check that errors
/// name the file and line).
pub fn compile_source(name: &str, text: &str) -> Result<Vec<u32>> {
    compile_text(name, text, &[], ApiPath::V1_3)
}

fn compile_uncached(name: &str, defines: &[(&str, &str)], path: ApiPath) -> Result<Vec<u32>> {
    let text = source(name).ok_or_else(|| Error::Shader {
        file: name.to_string(),
        message: "no such embedded shader".into(),
    })?;
    compile_text(name, text, defines, path)
}

fn compile_text(
    name: &str,
    text: &str,
    defines: &[(&str, &str)],
    path: ApiPath,
) -> Result<Vec<u32>> {
    let err = |message: String| Error::Shader {
        file: format!("shaders/{name}"),
        message,
    };
    let kind = if name.ends_with(".vert") {
        shaderc::ShaderKind::Vertex
    } else if name.ends_with(".frag") {
        shaderc::ShaderKind::Fragment
    } else if name.ends_with(".comp") {
        shaderc::ShaderKind::Compute
    } else {
        return Err(err(
            "unknown shader stage (want .vert, .frag or .comp)".into()
        ));
    };
    let compiler = shaderc::Compiler::new().map_err(|e| err(e.to_string()))?;
    let mut options = shaderc::CompileOptions::new().map_err(|e| err(e.to_string()))?;
    options.set_target_env(shaderc::TargetEnv::Vulkan, path.shader_env() as u32);
    options.set_optimization_level(shaderc::OptimizationLevel::Performance);
    for (k, v) in defines {
        options.add_macro_definition(k, Some(v));
    }
    options.set_include_callback(|requested, _kind, _from, _depth| {
        let path = requested.trim_start_matches("./");
        source(path)
            .map(|content| shaderc::ResolvedInclude {
                resolved_name: format!("shaders/{path}"),
                content: content.to_string(),
            })
            .ok_or_else(|| format!("include \"{requested}\" not found under shaders/"))
    });
    // glslang prefixes messages with this name, so errors read "shaders/x.frag:12: error: ...".
    let display = format!("shaders/{name}");
    let artifact = compiler
        .compile_into_spirv(text, kind, &display, "main", Some(&options))
        .map_err(|e| err(e.to_string()))?;
    Ok(artifact.as_binary().to_vec())
}

/// A compiled shader module, destroyed on drop.
pub struct ShaderModule {
    ctx: Arc<Context>,
    pub(crate) raw: vk::ShaderModule,
}

impl ShaderModule {
    pub fn new(ctx: &Arc<Context>, name: &str, defines: &[(&str, &str)]) -> Result<Self> {
        let words = compile(name, defines, ctx.api_path())?;
        let info = vk::ShaderModuleCreateInfo::default().code(&words);
        // SAFETY: the code is SPIR-V from glslang for the device's API path.
        let raw = unsafe { ctx.device.create_shader_module(&info, None) }
            .vk_call("vkCreateShaderModule")?;
        ctx.set_name(raw, name);
        Ok(ShaderModule {
            ctx: ctx.clone(),
            raw,
        })
    }
}

impl Drop for ShaderModule {
    fn drop(&mut self) {
        // SAFETY: modules are only needed during pipeline creation, which has finished.
        unsafe { self.ctx.device.destroy_shader_module(self.raw, None) };
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_embedded_shader_compiles() {
        for name in shader_files() {
            for path in [ApiPath::V1_3, ApiPath::V1_2] {
                compile_uncached(name, &[], path).unwrap_or_else(|e| panic!("{e}"));
                compile_uncached(name, &[("DEBUG_OUTPUTS", "1")], path)
                    .unwrap_or_else(|e| panic!("{e}"));
            }
        }
    }

    #[test]
    fn errors_name_the_file_and_line() {
        let err = compile_source("broken.frag", "#version 450\nvoid main() {\n  x = 1;\n}\n")
            .unwrap_err()
            .to_string();
        assert!(err.contains("shaders/broken.frag:3"), "{err}");
        assert!(err.contains("'x'"), "{err}");
    }
}
