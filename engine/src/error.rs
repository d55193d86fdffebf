//! One error type for the whole engine, so the CLI can print any failure as one clear line.
//!
//! Vulkan failures keep the name of the call and the `VkResult`; out-of-memory and device-lost
//! are distinct variants because a caller reacts to them differently (shrink the scene / give
//! up) than to a bug-shaped error.

use std::path::PathBuf;

use ash::vk;

pub type Result<T, E = Error> = std::result::Result<T, E>;

#[derive(Debug, thiserror::Error)]
pub enum Error {
    #[error("the Vulkan loader could not be loaded ({0}); install libvulkan1 and a driver such as mesa-vulkan-drivers")]
    Loader(String),

    #[error("{call} failed: {result:?}")]
    Vulkan {
        call: &'static str,
        result: vk::Result,
    },

    #[error("{call}: the device ran out of {kind} memory")]
    OutOfMemory {
        call: &'static str,
        kind: &'static str,
    },

    #[error("{call}: the device was lost (driver crash or reset)")]
    DeviceLost { call: &'static str },

    #[error("memory allocation for {what} failed: {message}")]
    Allocation { what: String, message: String },

    #[error("no usable Vulkan device{}: {found}", .wanted.as_ref().map(|w| format!(" matching \"{w}\"")).unwrap_or_default())]
    NoDevice {
        wanted: Option<String>,
        found: String,
    },

    #[error("the device lacks {0}")]
    MissingFeature(String),

    #[error("the Khronos validation layer (VK_LAYER_KHRONOS_validation) was requested but is not installed; install vulkan-validationlayers")]
    NoValidationLayer,

    #[error("shader {file}: {message}")]
    Shader { file: String, message: String },

    #[error("scene: {0}")]
    Scene(String),

    #[error("{path}: {message}")]
    Input { path: PathBuf, message: String },

    /// A malformed or out-of-range argument, option or setting (exit status 2).
    #[error("{0}")]
    Usage(String),

    /// A file that was read but whose contents cannot be used for what was asked (a baseline
    /// that cannot gate anything, results that are not comparable; exit status 1).
    #[error("{0}")]
    Invalid(String),

    /// What the environment could not do: no window system, a window that failed, a helper
    /// program missing or failing (exit status 1).
    #[error("{0}")]
    Environment(String),

    /// A broken internal invariant: a bug in glyphmarch, worth a report (exit status 1).
    #[error("internal error: {0}")]
    Internal(String),

    /// The Khronos validation layer reported errors in a run that counts them (exit status 1).
    #[error("the validation layer reported {0} error(s)")]
    Validation(u32),

    /// The perf gate found a regression (the CLI exits with status 3).
    #[error("performance regression: {0}")]
    Regression(String),

    #[error("{path}: {source}")]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
}

impl Error {
    /// Maps a `VkResult` from `call` to the matching variant: the documented out-of-memory and
    /// device-lost codes get their own variants, everything else keeps the raw code.
    pub fn vk(call: &'static str, result: vk::Result) -> Self {
        match result {
            vk::Result::ERROR_OUT_OF_HOST_MEMORY => Error::OutOfMemory { call, kind: "host" },
            vk::Result::ERROR_OUT_OF_DEVICE_MEMORY => Error::OutOfMemory {
                call,
                kind: "device",
            },
            vk::Result::ERROR_DEVICE_LOST => Error::DeviceLost { call },
            result => Error::Vulkan { call, result },
        }
    }

    /// The process exit status for this error, the one rule for the CLI: 2 for a malformed
    /// or out-of-range argument, 3 for a performance regression, 1 for everything else (bad
    /// files, devices, the environment, internal errors).
    pub fn exit_code(&self) -> u8 {
        match self {
            Error::Usage(_) => 2,
            Error::Regression(_) => 3,
            _ => 1,
        }
    }

    pub fn io(path: impl Into<PathBuf>, source: std::io::Error) -> Self {
        Error::Io {
            path: path.into(),
            source,
        }
    }

    pub fn input(path: impl Into<PathBuf>, message: impl Into<String>) -> Self {
        Error::Input {
            path: path.into(),
            message: message.into(),
        }
    }
}

/// `result.vk_call("vkFoo")?` turns an ash result into an engine error naming the call.
pub trait VkResultExt<T> {
    fn vk_call(self, call: &'static str) -> Result<T>;
}

impl<T> VkResultExt<T> for std::result::Result<T, vk::Result> {
    fn vk_call(self, call: &'static str) -> Result<T> {
        self.map_err(|r| Error::vk(call, r))
    }
}
