//! Nothing to call: this crate exists for its build script, which adds glslang's and
//! SPIRV-Tools' static archives to the link of whatever uses the `shaderc` crate beside it,
//! where the system's `libshaderc_combined.a` holds only shaderc's own objects (Debian and
//! Ubuntu package it so). Everywhere else (the LunarG SDK's complete archive through
//! `VULKAN_SDK`, a shared `libshaderc`, shaderc built from source) it adds nothing.
//!
//! A crate that links shaderc names this one with `use glyphmarch_glslang_link as _;` so that
//! rustc loads it and its native libraries reach the link.
