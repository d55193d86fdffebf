//! The Vulkan layer: the only place with `unsafe`. One concept per file, in the order a frame
//! needs them: init (instance, device) → resource (buffers, images) → shader → pipeline →
//! descriptor (the one storage image) → command (submits, barriers) → query (timestamps, statistics) → frame (frames in flight).
//! `api_path` says which Vulkan version's commands the device gets (1.3 core or 1.2 + KHR).

pub mod api_path;
pub mod command;
pub mod debug;
pub mod descriptor;
pub mod frame;
pub mod init;
pub mod pipeline;
pub mod query;
pub mod resource;
pub mod shader;
pub mod surface;

pub use debug::ValidationLog;
pub use init::{Context, ContextOptions, DeviceInfo, ListedDevice};
pub use resource::{Buffer, Image};
