//! Glyph records → device-local instance buffers (one per glyph kind), shared by every method
//! that draws them.

use std::sync::Arc;

use ash::vk;
use glam::DVec3;
use gpu_allocator::MemoryLocation;

use crate::error::{Error, Result};
use crate::scene::{Cone, ConeInstance, Ellipsoid, EllipsoidInstance};
use crate::vk::command::submit_once;
use crate::vk::{Buffer, Context};

/// One kind of glyph on the device: its packed records and how many there are.
pub struct InstanceBuffer {
    /// The packed records (vertex/instance input, storage where the device has addresses).
    pub buffer: Buffer,
    /// Number of records.
    pub count: u32,
}

impl InstanceBuffer {
    /// Packs and uploads `ellipsoids` with centres relative to `origin`. `None` when empty:
    /// a scene without ellipsoids gets no buffer.
    pub fn ellipsoids(
        ctx: &Arc<Context>,
        ellipsoids: &[Ellipsoid],
        origin: DVec3,
    ) -> Result<Option<Self>> {
        let records: Vec<EllipsoidInstance> = ellipsoids
            .iter()
            .map(|e| EllipsoidInstance::pack(e, origin))
            .collect();
        Self::upload(ctx, "ellipsoid instances", &records)
    }

    /// `count` ellipsoid records written by `fill` (each slot exactly once) straight into
    /// upload memory: the device buffer itself on unified memory (lavapipe, integrated GPUs),
    /// else a staging buffer copied to device-local memory. No host-side vector of records, so
    /// a scene streams into the GPU through a bounded working set. `None` when `count` is 0.
    pub fn ellipsoids_with(
        ctx: &Arc<Context>,
        count: usize,
        fill: impl FnOnce(&mut [EllipsoidInstance]) -> Result<()>,
    ) -> Result<Option<Self>> {
        if count == 0 {
            return Ok(None);
        }
        let name = "ellipsoid instances";
        let bytes = (count as u64)
            .checked_mul(crate::scene::ELLIPSOID_INSTANCE_BYTES as u64)
            .ok_or_else(|| Error::Internal(format!("{count} instances overflow a buffer")))?;
        let usage = instance_usage(ctx);
        let fill_bytes = |b: &mut [u8]| -> Result<()> {
            let records = bytemuck::try_cast_slice_mut::<u8, EllipsoidInstance>(b)
                .map_err(|e| Error::Internal(format!("mapped instance memory: {e}")))?;
            fill(records)
        };
        let buffer = if ctx.info.unified_memory() {
            let mut buffer = Buffer::new(ctx, name, bytes, usage, MemoryLocation::CpuToGpu)?;
            fill_bytes(buffer.mapped_mut()?)?;
            buffer
        } else {
            upload_device_local_with(ctx, name, bytes, usage, fill_bytes)?
        };
        Ok(Some(InstanceBuffer {
            buffer,
            count: count as u32,
        }))
    }

    /// Packs and uploads `cones`; `None` when there are none.
    pub fn cones(ctx: &Arc<Context>, cones: &[Cone], origin: DVec3) -> Result<Option<Self>> {
        let records: Vec<ConeInstance> = cones
            .iter()
            .map(|c| ConeInstance::pack(c, origin))
            .collect();
        Self::upload(ctx, "cone instances", &records)
    }

    fn upload<T: bytemuck::Pod>(
        ctx: &Arc<Context>,
        name: &str,
        records: &[T],
    ) -> Result<Option<Self>> {
        if records.is_empty() {
            return Ok(None);
        }
        let buffer = upload_device_local(
            ctx,
            name,
            bytemuck::cast_slice(records),
            instance_usage(ctx),
        )?;
        Ok(Some(InstanceBuffer {
            buffer,
            count: records.len() as u32,
        }))
    }
}

/// How instance records are used: vertex input, and where the device has buffer device
/// addresses also a storage buffer (the compute visibility path, `splat`, and the occlusion
/// test read them that way).
fn instance_usage(ctx: &Context) -> vk::BufferUsageFlags {
    if ctx.info.buffer_device_address {
        vk::BufferUsageFlags::VERTEX_BUFFER
            | vk::BufferUsageFlags::STORAGE_BUFFER
            | vk::BufferUsageFlags::SHADER_DEVICE_ADDRESS
    } else {
        vk::BufferUsageFlags::VERTEX_BUFFER
    }
}

/// A device-local buffer filled through a staging copy (on unified-memory devices such as
/// lavapipe both live in the same heap; on discrete GPUs the data then sits in VRAM).
pub fn upload_device_local(
    ctx: &Arc<Context>,
    name: &str,
    bytes: &[u8],
    usage: vk::BufferUsageFlags,
) -> Result<Buffer> {
    upload_device_local_with(ctx, name, bytes.len() as u64, usage, |b| {
        b.copy_from_slice(bytes);
        Ok(())
    })
}

/// [`upload_device_local`] of `size` bytes that `fill` writes into the staging buffer.
pub fn upload_device_local_with(
    ctx: &Arc<Context>,
    name: &str,
    size: u64,
    usage: vk::BufferUsageFlags,
    fill: impl FnOnce(&mut [u8]) -> Result<()>,
) -> Result<Buffer> {
    let mut staging = Buffer::new(
        ctx,
        &format!("{name} staging"),
        size,
        vk::BufferUsageFlags::TRANSFER_SRC,
        MemoryLocation::CpuToGpu,
    )?;
    fill(staging.mapped_mut()?)?;
    let buffer = Buffer::new(
        ctx,
        name,
        size,
        usage | vk::BufferUsageFlags::TRANSFER_DST,
        MemoryLocation::GpuOnly,
    )?;
    submit_once(ctx, &format!("upload {name}"), |enc| {
        enc.copy_buffer(&staging, &buffer, size);
        // The copy must land before vertex fetch in any later submission.
        enc.memory_barrier(
            (
                vk::PipelineStageFlags2::COPY,
                vk::AccessFlags2::TRANSFER_WRITE,
            ),
            (
                vk::PipelineStageFlags2::VERTEX_INPUT | vk::PipelineStageFlags2::ALL_COMMANDS,
                vk::AccessFlags2::VERTEX_ATTRIBUTE_READ
                    | vk::AccessFlags2::INDEX_READ
                    | vk::AccessFlags2::SHADER_STORAGE_READ,
            ),
        );
    })?;
    Ok(buffer)
}

/// Vertex-input description of [`EllipsoidInstance`] at `binding`, locations from `first`.
pub fn ellipsoid_attributes(binding: u32, first: u32) -> [vk::VertexInputAttributeDescription; 5] {
    let a = |i: u32, format, offset| vk::VertexInputAttributeDescription {
        location: first + i,
        binding,
        format,
        offset,
    };
    // Offsets from the record itself, so the layout has one source.
    use std::mem::offset_of;
    type E = EllipsoidInstance;
    [
        a(
            0,
            vk::Format::R32G32B32_SFLOAT,
            offset_of!(E, center) as u32,
        ),
        a(1, vk::Format::R32_SFLOAT, offset_of!(E, radius) as u32),
        a(2, vk::Format::R16G16_UINT, offset_of!(E, ratios) as u32),
        a(3, vk::Format::R32G32_UINT, offset_of!(E, rotation) as u32),
        a(4, vk::Format::R8G8B8A8_UNORM, offset_of!(E, color) as u32),
    ]
}

/// Vertex-input description of [`ConeInstance`] at binding 0.
pub fn cone_attributes() -> [vk::VertexInputAttributeDescription; 5] {
    let a = |location: u32, format, offset| vk::VertexInputAttributeDescription {
        location,
        binding: 0,
        format,
        offset,
    };
    use std::mem::offset_of;
    type C = ConeInstance;
    [
        a(
            0,
            vk::Format::R32G32B32_SFLOAT,
            offset_of!(C, center) as u32,
        ),
        a(1, vk::Format::R32_SFLOAT, offset_of!(C, half_size) as u32),
        a(2, vk::Format::R32G32_UINT, offset_of!(C, rotation) as u32),
        a(3, vk::Format::R32_SFLOAT, offset_of!(C, half_angle) as u32),
        a(4, vk::Format::R8G8B8A8_UNORM, offset_of!(C, color) as u32),
    ]
}

/// Vertex-input binding of [`EllipsoidInstance`] records at `binding`, one per instance.
pub fn ellipsoid_binding(binding: u32) -> vk::VertexInputBindingDescription {
    vk::VertexInputBindingDescription {
        binding,
        stride: crate::scene::ELLIPSOID_INSTANCE_BYTES as u32,
        input_rate: vk::VertexInputRate::INSTANCE,
    }
}

/// Occlusion culling's record indices (render::occlusion, `origins`: one u32 per listed copy)
/// as a per-instance vertex stream at `binding`, read at `location` (`in_record`, with
/// `LISTED_ORIGINS`).
pub fn record_index_stream(
    binding: u32,
    location: u32,
) -> (
    vk::VertexInputBindingDescription,
    vk::VertexInputAttributeDescription,
) {
    (
        vk::VertexInputBindingDescription {
            binding,
            stride: 4,
            input_rate: vk::VertexInputRate::INSTANCE,
        },
        vk::VertexInputAttributeDescription {
            location,
            binding,
            format: vk::Format::R32_UINT,
            offset: 0,
        },
    )
}
