//! Decides whether the shaderc crate's link needs glslang's archives beside it.
//!
//! The shaderc crate (`shaderc-sys`, with `prefer-static-linking`) links `libshaderc_combined.a`
//! from `SHADERC_LIB_DIR`, the LunarG SDK (`VULKAN_SDK`), pkg-config's folder or the system's
//! library folder. The SDK's archive is complete; Debian's and Ubuntu's hold only shaderc's own
//! ten objects and leave every glslang and SPIRV-Tools symbol undefined. So: find the archive the
//! same way, read its symbol table, and only when glslang is missing from it link the glslang
//! and SPIRV-Tools archives found beside it — those that exist (glslang 14 dropped
//! `OGLCompiler` and `HLSL`), plus the C++ runtime. Nothing here names a distribution's path
//! unconditionally: the system folders are only searched where shaderc-sys searches them too.

use std::path::{Path, PathBuf};

/// glslang's and SPIRV-Tools' static archives in link order (a library before those it uses).
const GLSLANG_ARCHIVES: &[&str] = &[
    "glslang",
    "MachineIndependent",
    "GenericCodeGen",
    "OSDependent",
    "OGLCompiler",
    "HLSL",
    "SPIRV",
    "glslang-default-resource-limits",
    "SPIRV-Tools-opt",
    "SPIRV-Tools",
];

/// A symbol every complete archive defines (`glslang::InitializeProcess()`).
const GLSLANG_SYMBOL: &[u8] = b"_ZN7glslang17InitializeProcessEv\0";

fn main() {
    for var in [
        "SHADERC_LIB_DIR",
        "VULKAN_SDK",
        "GLYPHMARCH_GLSLANG_LIB_DIR",
    ] {
        println!("cargo:rerun-if-env-changed={var}");
    }
    println!("cargo:rerun-if-changed=build.rs");
    if std::env::var_os("CARGO_FEATURE_SHADERC_FROM_SOURCE").is_some() {
        return;
    }
    let Some(dir) = shaderc_folder() else {
        return;
    };
    let combined = dir.join("libshaderc_combined.a");
    let Ok(bytes) = std::fs::read(&combined) else {
        // No static archive: shaderc-sys links a shared libshaderc (complete) or builds shaderc.
        return;
    };
    if symbol_table_defines(&bytes, GLSLANG_SYMBOL) {
        return;
    }
    // glslang's archives usually sit beside shaderc's; a packager may put them elsewhere.
    let glslang_dir = std::env::var_os("GLYPHMARCH_GLSLANG_LIB_DIR")
        .map(PathBuf::from)
        .unwrap_or_else(|| dir.clone());
    let found: Vec<&str> = GLSLANG_ARCHIVES
        .iter()
        .copied()
        .filter(|name| glslang_dir.join(format!("lib{name}.a")).exists())
        .collect();
    if !found.contains(&"glslang") || !found.contains(&"SPIRV-Tools") {
        println!(
            "cargo:warning={} lacks glslang and no libglslang.a/libSPIRV-Tools.a is in {}: \
             install glslang-dev and spirv-tools (Debian, Ubuntu), set \
             GLYPHMARCH_GLSLANG_LIB_DIR, point VULKAN_SDK at the LunarG SDK, or enable \
             shaderc's build-from-source feature (see the README, \"Building elsewhere\")",
            combined.display(),
            glslang_dir.display()
        );
        return;
    }
    println!("cargo:rustc-link-search=native={}", glslang_dir.display());
    for name in found {
        println!("cargo:rustc-link-lib=static={name}");
    }
    let target = std::env::var("TARGET").unwrap_or_default();
    if target.contains("apple") || target.contains("freebsd") {
        println!("cargo:rustc-link-lib=dylib=c++");
    } else if !target.contains("msvc") {
        println!("cargo:rustc-link-lib=dylib=stdc++");
    }
}

/// The folder shaderc-sys takes `libshaderc_combined.a` from, searched in its order.
fn shaderc_folder() -> Option<PathBuf> {
    if let Some(dir) = std::env::var_os("SHADERC_LIB_DIR") {
        return Some(PathBuf::from(dir));
    }
    if let Some(sdk) = std::env::var_os("VULKAN_SDK") {
        return Some(Path::new(&sdk).join("lib"));
    }
    if std::env::var("CARGO_CFG_TARGET_OS").ok()? != "linux" {
        return None;
    }
    // pkg-config's answer, as shaderc-sys asks it (libdir of `shaderc`).
    if let Some(dir) = std::process::Command::new("pkg-config")
        .args(["--variable=libdir", "shaderc"])
        .output()
        .ok()
        .filter(|o| o.status.success())
        .map(|o| String::from_utf8_lossy(&o.stdout).trim().to_string())
        .filter(|d| !d.is_empty())
    {
        return Some(PathBuf::from(dir));
    }
    let arch = std::env::var("CARGO_CFG_TARGET_ARCH").ok()?;
    let arch = if arch == "x86" {
        "i386".to_string()
    } else {
        arch
    };
    [
        format!("/usr/lib/{arch}-linux-gnu"),
        "/usr/lib64".to_string(),
        "/usr/lib".to_string(),
    ]
    .into_iter()
    .map(PathBuf::from)
    .find(|p| p.is_dir())
}

/// Whether a System V (GNU) `ar` archive's symbol table lists `symbol` (NUL-terminated) as
/// defined. The table is the archive's first member, named `/`; object files inside name the
/// symbols they only use too, so the rest of the archive is not searched.
fn symbol_table_defines(archive: &[u8], symbol: &[u8]) -> bool {
    const MAGIC: &[u8] = b"!<arch>\n";
    const HEADER: usize = 60;
    if !archive.starts_with(MAGIC) || archive.len() < MAGIC.len() + HEADER {
        return false;
    }
    let header = &archive[MAGIC.len()..MAGIC.len() + HEADER];
    let name = &header[..16];
    if !(name.starts_with(b"/ ") || name.starts_with(b"/SYM64/")) {
        return false;
    }
    let size: usize = match std::str::from_utf8(&header[48..58])
        .ok()
        .and_then(|s| s.trim().parse().ok())
    {
        Some(s) => s,
        None => return false,
    };
    let start = MAGIC.len() + HEADER;
    let table = &archive[start..archive.len().min(start + size)];
    table.windows(symbol.len()).any(|w| w == symbol)
}
