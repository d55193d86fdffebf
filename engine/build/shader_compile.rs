//! GLSL → SPIR-V with shaderc (glslang): the one compile step, shared by the build script
//! (which compiles every variant the engine uses into the binary) and the engine's tests (which
//! check that errors name the file and line).

/// Compiles the shader `name` (a path under the shader folder: `ellipsoid_sdf.frag`) from `text`
/// with `defines` for a Vulkan environment (`vulkan_1_3`: SPIR-V 1.6, else 1.2's SPIR-V 1.5).
/// `#include "common/x.glsl"` is resolved by `include`. Errors read
/// `shaders/x.frag:12: error: ...`, as glslang prints them.
pub fn compile_glsl(
    name: &str,
    text: &str,
    defines: &[(&str, &str)],
    vulkan_1_3: bool,
    include: &dyn Fn(&str) -> Option<String>,
) -> Result<Vec<u32>, String> {
    let kind = if name.ends_with(".vert") {
        shaderc::ShaderKind::Vertex
    } else if name.ends_with(".frag") {
        shaderc::ShaderKind::Fragment
    } else if name.ends_with(".comp") {
        shaderc::ShaderKind::Compute
    } else {
        return Err(format!(
            "shaders/{name}: unknown shader stage (want .vert, .frag or .comp)"
        ));
    };
    let compiler = shaderc::Compiler::new().map_err(|e| e.to_string())?;
    let mut options = shaderc::CompileOptions::new().map_err(|e| e.to_string())?;
    let env = if vulkan_1_3 {
        shaderc::EnvVersion::Vulkan1_3
    } else {
        shaderc::EnvVersion::Vulkan1_2
    };
    options.set_target_env(shaderc::TargetEnv::Vulkan, env as u32);
    options.set_optimization_level(shaderc::OptimizationLevel::Performance);
    for (k, v) in defines {
        options.add_macro_definition(k, Some(v));
    }
    options.set_include_callback(|requested, _kind, _from, _depth| {
        let path = requested.trim_start_matches("./");
        include(path)
            .map(|content| shaderc::ResolvedInclude {
                resolved_name: format!("shaders/{path}"),
                content,
            })
            .ok_or_else(|| format!("include \"{requested}\" not found under shaders/"))
    });
    // glslang prefixes messages with this name, so errors read "shaders/x.frag:12: error: ...".
    let display = format!("shaders/{name}");
    let artifact = compiler
        .compile_into_spirv(text, kind, &display, "main", Some(&options))
        .map_err(|e| e.to_string())?;
    Ok(artifact.as_binary().to_vec())
}
