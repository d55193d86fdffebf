//! Command recording helpers: one-shot submissions and image barriers (synchronization2).

use std::sync::Arc;

use ash::vk;

use super::resource::subresource_range;
use super::Context;
use crate::error::{Result, VkResultExt};

/// Records `record` into a fresh command buffer, submits it and waits for it to finish.
/// For uploads and read-backs outside the frame loop, where a stall is what we want.
pub fn submit_once<R>(
    ctx: &Arc<Context>,
    name: &str,
    record: impl FnOnce(vk::CommandBuffer) -> R,
) -> Result<R> {
    let device = &ctx.device;
    let pool_info = vk::CommandPoolCreateInfo::default()
        .queue_family_index(ctx.queue_family)
        .flags(vk::CommandPoolCreateFlags::TRANSIENT);
    // SAFETY: pool on our own queue family; destroyed at the end of this function.
    let pool =
        unsafe { device.create_command_pool(&pool_info, None) }.vk_call("vkCreateCommandPool")?;
    let guard = PoolGuard { ctx, pool };
    ctx.set_name(pool, &format!("{name} pool"));
    let alloc = vk::CommandBufferAllocateInfo::default()
        .command_pool(pool)
        .level(vk::CommandBufferLevel::PRIMARY)
        .command_buffer_count(1);
    // SAFETY: one primary buffer from the pool above.
    let cmd =
        unsafe { device.allocate_command_buffers(&alloc) }.vk_call("vkAllocateCommandBuffers")?[0];
    ctx.set_name(cmd, name);
    let begin =
        vk::CommandBufferBeginInfo::default().flags(vk::CommandBufferUsageFlags::ONE_TIME_SUBMIT);
    // SAFETY: fresh command buffer, recorded once.
    unsafe { device.begin_command_buffer(cmd, &begin) }.vk_call("vkBeginCommandBuffer")?;
    ctx.begin_label(cmd, name);
    let out = record(cmd);
    ctx.end_label(cmd);
    // SAFETY: ends the recording begun above.
    unsafe { device.end_command_buffer(cmd) }.vk_call("vkEndCommandBuffer")?;
    // SAFETY: unsignalled fence, destroyed below.
    let fence = unsafe { device.create_fence(&vk::FenceCreateInfo::default(), None) }
        .vk_call("vkCreateFence")?;
    let cmds = [cmd];
    let submit = vk::SubmitInfo::default().command_buffers(&cmds);
    // SAFETY: with_queue holds the queue's lock (external synchronization); the fence tracks
    // completion.
    let submitted = ctx
        .with_queue(|q| unsafe { device.queue_submit(q, &[submit], fence) })
        .vk_call("vkQueueSubmit")
        // SAFETY: waiting on the fence submitted just above.
        .and_then(|_| {
            unsafe { device.wait_for_fences(&[fence], true, u64::MAX) }.vk_call("vkWaitForFences")
        });
    // SAFETY: the work is finished (or never started) before the fence is destroyed.
    unsafe { device.destroy_fence(fence, None) };
    drop(guard);
    submitted.map(|_| out)
}

struct PoolGuard<'a> {
    ctx: &'a Context,
    pool: vk::CommandPool,
}

impl Drop for PoolGuard<'_> {
    fn drop(&mut self) {
        // SAFETY: the pool's buffers are finished: this runs after the fence wait or on a path
        // where nothing was submitted. A failed submit may leave work in flight; wait for it.
        unsafe {
            let _ = self.ctx.with_queue(|q| self.ctx.device.queue_wait_idle(q));
            self.ctx.device.destroy_command_pool(self.pool, None);
        }
    }
}

/// One image layout transition with explicit stages and accesses.
#[derive(Clone, Copy)]
pub struct ImageTransition {
    pub image: vk::Image,
    pub aspect: vk::ImageAspectFlags,
    pub from: vk::ImageLayout,
    pub to: vk::ImageLayout,
    pub src_stage: vk::PipelineStageFlags2,
    pub src_access: vk::AccessFlags2,
    pub dst_stage: vk::PipelineStageFlags2,
    pub dst_access: vk::AccessFlags2,
}

pub fn transition_images(ctx: &Context, cmd: vk::CommandBuffer, transitions: &[ImageTransition]) {
    let barriers: Vec<vk::ImageMemoryBarrier2> = transitions
        .iter()
        .map(|t| {
            vk::ImageMemoryBarrier2::default()
                .image(t.image)
                .subresource_range(subresource_range(t.aspect))
                .old_layout(t.from)
                .new_layout(t.to)
                .src_stage_mask(t.src_stage)
                .src_access_mask(t.src_access)
                .dst_stage_mask(t.dst_stage)
                .dst_access_mask(t.dst_access)
                .src_queue_family_index(vk::QUEUE_FAMILY_IGNORED)
                .dst_queue_family_index(vk::QUEUE_FAMILY_IGNORED)
        })
        .collect();
    let dep = vk::DependencyInfo::default().image_memory_barriers(&barriers);
    // SAFETY: cmd is recording; the barriers reference live images.
    unsafe { ctx.commands13.pipeline_barrier2(&ctx.device, cmd, &dep) };
}

// Safe recording wrappers: the rest of the engine records through these, so that `unsafe`
// stays in this layer. Each takes the engine's own resource types, which own live handles;
// the command buffer must be recording (the frame ring and `submit_once` guarantee it).

/// A global memory dependency (`vkCmdPipelineBarrier2` with one memory barrier).
pub fn memory_barrier(
    ctx: &Context,
    cmd: vk::CommandBuffer,
    src: (vk::PipelineStageFlags2, vk::AccessFlags2),
    dst: (vk::PipelineStageFlags2, vk::AccessFlags2),
) {
    let barrier = [vk::MemoryBarrier2::default()
        .src_stage_mask(src.0)
        .src_access_mask(src.1)
        .dst_stage_mask(dst.0)
        .dst_access_mask(dst.1)];
    let dep = vk::DependencyInfo::default().memory_barriers(&barrier);
    // SAFETY: cmd is recording; a memory barrier references no resource.
    unsafe { ctx.commands13.pipeline_barrier2(&ctx.device, cmd, &dep) };
}

/// Copies the first `size` bytes of `src` into `dst`.
pub fn copy_buffer(
    ctx: &Context,
    cmd: vk::CommandBuffer,
    src: &super::Buffer,
    dst: &super::Buffer,
    size: u64,
) {
    let region = vk::BufferCopy {
        src_offset: 0,
        dst_offset: 0,
        size: size.min(src.size).min(dst.size),
    };
    // SAFETY: both buffers are live and at least `region.size` long.
    unsafe { ctx.device.cmd_copy_buffer(cmd, src.raw, dst.raw, &[region]) };
}

/// Copies a whole 2-D image (in TRANSFER_SRC_OPTIMAL) into a tightly packed buffer.
pub fn copy_image_to_buffer(
    ctx: &Context,
    cmd: vk::CommandBuffer,
    image: &super::Image,
    aspect: vk::ImageAspectFlags,
    buffer: &super::Buffer,
) {
    let region = vk::BufferImageCopy {
        buffer_offset: 0,
        buffer_row_length: 0,
        buffer_image_height: 0,
        image_subresource: vk::ImageSubresourceLayers {
            aspect_mask: aspect,
            mip_level: 0,
            base_array_layer: 0,
            layer_count: 1,
        },
        image_offset: vk::Offset3D::default(),
        image_extent: vk::Extent3D {
            width: image.extent.width,
            height: image.extent.height,
            depth: 1,
        },
    };
    // SAFETY: the image is live and in TRANSFER_SRC layout (callers transition it first); the
    // buffer was sized for the whole image.
    unsafe {
        ctx.device.cmd_copy_image_to_buffer(
            cmd,
            image.raw,
            vk::ImageLayout::TRANSFER_SRC_OPTIMAL,
            buffer.raw,
            &[region],
        )
    };
}

/// Begins dynamic rendering with a viewport and scissor covering `area`.
pub fn begin_rendering(ctx: &Context, cmd: vk::CommandBuffer, info: &vk::RenderingInfo<'_>) {
    let area = info.render_area;
    let viewport = vk::Viewport {
        x: area.offset.x as f32,
        y: area.offset.y as f32,
        width: area.extent.width as f32,
        height: area.extent.height as f32,
        min_depth: 0.0,
        max_depth: 1.0,
    };
    // SAFETY: cmd is recording outside a render pass; the attachments' views are live and in
    // the layouts `info` names (callers transition them first).
    unsafe {
        ctx.commands13.begin_rendering(&ctx.device, cmd, info);
        ctx.device.cmd_set_viewport(cmd, 0, &[viewport]);
        ctx.device.cmd_set_scissor(cmd, 0, &[area]);
    }
}

pub fn end_rendering(ctx: &Context, cmd: vk::CommandBuffer) {
    // SAFETY: pairs with `begin_rendering` on the same command buffer.
    unsafe { ctx.commands13.end_rendering(&ctx.device, cmd) };
}

/// Binds a graphics pipeline and pushes its constants (vertex + fragment stages).
pub fn bind_pipeline<T: bytemuck::Pod>(
    ctx: &Context,
    cmd: vk::CommandBuffer,
    pipeline: &super::pipeline::Pipeline,
    constants: &T,
) {
    // SAFETY: the pipeline is live; its layout has a push-constant range for both stages of
    // at least size_of::<T>() (every glyph pipeline uses FrameConstants).
    unsafe {
        ctx.device
            .cmd_bind_pipeline(cmd, vk::PipelineBindPoint::GRAPHICS, pipeline.raw);
        ctx.device.cmd_push_constants(
            cmd,
            pipeline.layout,
            vk::ShaderStageFlags::VERTEX | vk::ShaderStageFlags::FRAGMENT,
            0,
            bytemuck::bytes_of(constants),
        );
    }
}

/// Binds `vertex_buffers` from binding 0 on and the index buffer, for the indexed draws below.
fn bind_vertices_and_indices(
    ctx: &Context,
    cmd: vk::CommandBuffer,
    vertex_buffers: &[&super::Buffer],
    indices: (&super::Buffer, vk::IndexType),
) {
    // At most two vertex buffers (mesh vertices + instances): no allocation per draw.
    debug_assert!(
        vertex_buffers.len() <= 2,
        "more vertex buffers than bindings used"
    );
    let mut raws = [vk::Buffer::null(); 2];
    let n = vertex_buffers.len().min(raws.len());
    for (raw, b) in raws.iter_mut().zip(vertex_buffers) {
        *raw = b.raw;
    }
    let (raws, offsets) = (&raws[..n], &[0u64; 2][..n]);
    // SAFETY: cmd is recording; the buffers are live and owned by the caller until the frame
    // has finished (vertex and index usage: the engine creates them so).
    unsafe {
        ctx.device.cmd_bind_vertex_buffers(cmd, 0, raws, offsets);
        ctx.device
            .cmd_bind_index_buffer(cmd, indices.0.raw, 0, indices.1);
    }
}

/// Instanced, indexed draws of `instances` ranges (first, count): `vertex_buffers` bound from
/// binding 0 on.
pub fn draw_indexed_instanced(
    ctx: &Context,
    cmd: vk::CommandBuffer,
    vertex_buffers: &[&super::Buffer],
    indices: (&super::Buffer, vk::IndexType),
    index_count: u32,
    instances: &[(u32, u32)],
) {
    bind_vertices_and_indices(ctx, cmd, vertex_buffers, indices);
    for &(first, count) in instances {
        // SAFETY: inside a dynamic-rendering pass with a bound pipeline whose vertex input
        // matches the buffers just bound.
        unsafe {
            ctx.device
                .cmd_draw_indexed(cmd, index_count, count, 0, 0, first)
        };
    }
}

/// Binds a compute pipeline and pushes its constants.
pub fn bind_compute<T: bytemuck::Pod>(
    ctx: &Context,
    cmd: vk::CommandBuffer,
    pipeline: &super::pipeline::Pipeline,
    constants: &T,
) {
    // SAFETY: the pipeline is live and a compute pipeline (Pipeline::compute), whose layout
    // has a compute push-constant range of size_of::<T>().
    unsafe {
        ctx.device
            .cmd_bind_pipeline(cmd, vk::PipelineBindPoint::COMPUTE, pipeline.raw);
        ctx.device.cmd_push_constants(
            cmd,
            pipeline.layout,
            vk::ShaderStageFlags::COMPUTE,
            0,
            bytemuck::bytes_of(constants),
        );
    }
}

/// `vkCmdDispatch` of `groups` workgroups (x only); nothing for 0.
pub fn dispatch(ctx: &Context, cmd: vk::CommandBuffer, groups: u32) {
    if groups == 0 {
        return;
    }
    // Every device takes 65,535 groups per dimension (the spec's minimum of
    // maxComputeWorkGroupCount); more go into rows of that many, and the shaders number the
    // groups as x + y·65535 (common/config.glsl: linear_group) and skip those past the end.
    let (x, y) = dispatch_grid(groups);
    // SAFETY: cmd is recording outside a render pass with a compute pipeline bound.
    unsafe { ctx.device.cmd_dispatch(cmd, x, y, 1) };
}

/// Groups per dimension for `groups` linearly numbered work groups: at most
/// [`MAX_GROUPS_PER_DIMENSION`] in x, as many rows as needed in y.
pub fn dispatch_grid(groups: u32) -> (u32, u32) {
    (
        groups.min(MAX_GROUPS_PER_DIMENSION),
        groups.div_ceil(MAX_GROUPS_PER_DIMENSION),
    )
}

/// What every Vulkan device supports per dispatch dimension (maxComputeWorkGroupCount's
/// required minimum); `shaders/common/config.glsl` uses the same number.
pub const MAX_GROUPS_PER_DIMENSION: u32 = 65_535;

/// Fills a whole buffer with a repeated 32-bit value (outside a render pass).
pub fn fill_buffer(ctx: &Context, cmd: vk::CommandBuffer, buffer: &super::Buffer, value: u32) {
    // SAFETY: a live buffer created with TRANSFER_DST usage; WHOLE_SIZE rounds down to 4 B.
    unsafe {
        ctx.device
            .cmd_fill_buffer(cmd, buffer.raw, 0, vk::WHOLE_SIZE, value)
    };
}

/// Writes `data` (a multiple of 4 bytes, at most 65,536) into a buffer from the command
/// stream: per-frame parameters that need no host-visible memory or per-frame copies.
pub fn update_buffer(ctx: &Context, cmd: vk::CommandBuffer, buffer: &super::Buffer, data: &[u8]) {
    debug_assert!(data.len() & 3 == 0 && data.len() <= 65_536);
    debug_assert!(data.len() as u64 <= buffer.size);
    // SAFETY: a live buffer with TRANSFER_DST usage, at least data.len() bytes long; the size
    // is a multiple of 4 and within vkCmdUpdateBuffer's 64 KiB limit.
    unsafe { ctx.device.cmd_update_buffer(cmd, buffer.raw, 0, data) };
}

/// One indexed draw whose parameters (`VkDrawIndexedIndirectCommand`) the device wrote.
pub fn draw_indexed_indirect(
    ctx: &Context,
    cmd: vk::CommandBuffer,
    indices: (&super::Buffer, vk::IndexType),
    args: &super::Buffer,
) {
    // SAFETY: inside a dynamic-rendering pass with a bound pipeline without vertex input; the
    // index buffer and the argument buffer (INDIRECT_BUFFER usage, 20 bytes) are live.
    unsafe {
        ctx.device
            .cmd_bind_index_buffer(cmd, indices.0.raw, 0, indices.1);
        ctx.device
            .cmd_draw_indexed_indirect(cmd, args.raw, 0, 1, 20);
    }
}

/// One indexed, instanced draw whose counts the device wrote: the `VkDrawIndexedIndirectCommand`
/// at byte `offset` of `args`, with vertex buffers bound as for `draw_indexed_instanced`.
pub fn draw_indexed_indirect_instanced(
    ctx: &Context,
    cmd: vk::CommandBuffer,
    vertex_buffers: &[&super::Buffer],
    indices: (&super::Buffer, vk::IndexType),
    args: (&super::Buffer, u64),
) {
    bind_vertices_and_indices(ctx, cmd, vertex_buffers, indices);
    // SAFETY: inside a dynamic-rendering pass with a bound pipeline whose vertex input matches;
    // the argument buffer has INDIRECT_BUFFER usage and 20 bytes at `offset`, and its instance
    // range lies within the instance buffer (the cull pass sizes it).
    unsafe {
        ctx.device
            .cmd_draw_indexed_indirect(cmd, args.0.raw, args.1, 1, 20)
    };
}

/// A non-indexed, instanced draw without vertex buffers (the vertex shader makes its positions
/// from the vertex and instance indices).
pub fn draw_vertices_instanced(
    ctx: &Context,
    cmd: vk::CommandBuffer,
    vertices: u32,
    instances: u32,
) {
    // SAFETY: inside a dynamic-rendering pass with a bound pipeline without vertex input.
    unsafe { ctx.device.cmd_draw(cmd, vertices, instances, 0, 0) };
}
