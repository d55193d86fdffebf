//! Command recording, typed: an [`Encoder`] is a command buffer known to be recording, handed
//! out only by [`FrameRing::begin`](super::frame::FrameRing::begin) (through its
//! [`Recording`](super::frame::Recording)) and [`submit_once`]; a [`RenderPass`] borrows it
//! for one dynamic rendering and ends it when dropped; draws exist only on the [`Draws`] a
//! bound graphics pipeline returns inside a pass, and dispatches only outside one. So "the
//! buffer is recording", "begin/end rendering pair up", "draw inside rendering with a pipeline
//! bound" and "transfers and dispatches outside rendering" are what the types allow, not
//! comments. Image layouts are named by the caller ([`TransferImage::layout`]) and checked by
//! the validation layer the tests run with.

use std::marker::PhantomData;
use std::sync::Arc;

use ash::vk;

use super::descriptor::StorageImageSet;
use super::pipeline::Pipeline;
use super::resource::subresource_range;
use super::{Buffer, Context, Image};
use crate::error::{Result, VkResultExt};

/// Records into a fresh command buffer, submits it and waits for it to finish: for uploads and
/// read-backs outside the frame loop, where a stall is what we want.
pub fn submit_once<R>(
    ctx: &Arc<Context>,
    name: &str,
    record: impl FnOnce(&mut Encoder<'_>) -> R,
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
    let out = {
        let mut encoder = Encoder::new(ctx, cmd);
        let mut labelled = encoder.label(name);
        record(&mut labelled)
    };
    // SAFETY: ends the recording begun above (the encoder, and with it every pass, is gone).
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
    /// The image (a whole single-level, single-layer image).
    pub image: vk::Image,
    /// Colour or depth.
    pub aspect: vk::ImageAspectFlags,
    /// Its layout before (UNDEFINED discards the contents).
    pub from: vk::ImageLayout,
    /// Its layout after.
    pub to: vk::ImageLayout,
    /// The stages whose work on the image must finish first.
    pub src_stage: vk::PipelineStageFlags2,
    /// The writes of those stages made available.
    pub src_access: vk::AccessFlags2,
    /// The stages that wait for the transition.
    pub dst_stage: vk::PipelineStageFlags2,
    /// The accesses of those stages the image is made visible to.
    pub dst_access: vk::AccessFlags2,
}

impl ImageTransition {
    /// `image`'s transition `layouts` (from, to) after the `src` (stages, accesses) and
    /// before the `dst` ones.
    pub fn new(
        image: vk::Image,
        aspect: vk::ImageAspectFlags,
        layouts: (vk::ImageLayout, vk::ImageLayout),
        src: (vk::PipelineStageFlags2, vk::AccessFlags2),
        dst: (vk::PipelineStageFlags2, vk::AccessFlags2),
    ) -> Self {
        ImageTransition {
            image,
            aspect,
            from: layouts.0,
            to: layouts.1,
            src_stage: src.0,
            src_access: src.1,
            dst_stage: dst.0,
            dst_access: dst.1,
        }
    }
}

/// A whole 2-D image as the source or destination of a transfer, in the layout the caller's
/// last transition left it in (TRANSFER_SRC_OPTIMAL or TRANSFER_DST_OPTIMAL).
#[derive(Clone, Copy)]
pub struct TransferImage {
    /// The image.
    pub image: vk::Image,
    /// Its size in texels.
    pub extent: vk::Extent2D,
    /// Colour or depth.
    pub aspect: vk::ImageAspectFlags,
    /// The layout it is in when the transfer runs.
    pub layout: vk::ImageLayout,
}

impl Image {
    /// This image as a transfer source or destination in `layout`.
    pub fn in_layout(
        &self,
        aspect: vk::ImageAspectFlags,
        layout: vk::ImageLayout,
    ) -> TransferImage {
        TransferImage {
            image: self.raw,
            extent: self.extent,
            aspect,
            layout,
        }
    }
}

impl TransferImage {
    fn layers(&self) -> vk::ImageSubresourceLayers {
        vk::ImageSubresourceLayers {
            aspect_mask: self.aspect,
            mip_level: 0,
            base_array_layer: 0,
            layer_count: 1,
        }
    }

    fn extent_3d(&self) -> vk::Extent3D {
        vk::Extent3D {
            width: self.extent.width,
            height: self.extent.height,
            depth: 1,
        }
    }
}

/// What every recording type holds: the device and a command buffer in the recording state.
#[derive(Clone, Copy)]
struct Raw<'a> {
    ctx: &'a Context,
    cmd: vk::CommandBuffer,
}

impl Raw<'_> {
    fn barrier(&self, dependency: &vk::DependencyInfo<'_>) {
        // SAFETY: cmd is recording (the only way to hold a Raw); every resource the barriers
        // name is live (the engine's own images and buffers, or the swapchain's images).
        unsafe {
            self.ctx
                .commands13
                .pipeline_barrier2(&self.ctx.device, self.cmd, dependency)
        };
    }

    fn push_constants<T: bytemuck::Pod>(
        &self,
        pipeline: &Pipeline,
        stages: vk::ShaderStageFlags,
        constants: &T,
    ) {
        // SAFETY: cmd is recording; the pipeline's layout has a push-constant range for
        // `stages` of at least size_of::<T>() (every glyph pipeline uses FrameConstants, every
        // compute pipeline its own push block: Pipeline::compute sizes it).
        unsafe {
            self.ctx.device.cmd_push_constants(
                self.cmd,
                pipeline.layout,
                stages,
                0,
                bytemuck::bytes_of(constants),
            )
        };
    }
}

/// A command buffer in the recording state, borrowed for as long as commands go into it.
/// Everything recorded outside a render pass goes through here.
pub struct Encoder<'a> {
    raw: Raw<'a>,
}

impl<'a> Encoder<'a> {
    /// Only the frame ring and `submit_once`, which began the command buffer, make one.
    pub(super) fn new(ctx: &'a Context, cmd: vk::CommandBuffer) -> Self {
        Encoder {
            raw: Raw { ctx, cmd },
        }
    }

    /// A debug label region (shown in captures) around what is recorded through the returned
    /// guard; it ends when the guard is dropped.
    pub fn label(&mut self, name: &str) -> Labelled<'_, 'a> {
        self.raw.ctx.begin_label(self.raw.cmd, name);
        Labelled { encoder: self }
    }

    /// Image layout transitions, one `vkCmdPipelineBarrier2`.
    pub fn transition_images(&mut self, transitions: &[ImageTransition]) {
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
        self.raw
            .barrier(&vk::DependencyInfo::default().image_memory_barriers(&barriers));
    }

    /// A global memory dependency (`vkCmdPipelineBarrier2` with one memory barrier).
    pub fn memory_barrier(
        &mut self,
        src: (vk::PipelineStageFlags2, vk::AccessFlags2),
        dst: (vk::PipelineStageFlags2, vk::AccessFlags2),
    ) {
        let barrier = [vk::MemoryBarrier2::default()
            .src_stage_mask(src.0)
            .src_access_mask(src.1)
            .dst_stage_mask(dst.0)
            .dst_access_mask(dst.1)];
        self.raw
            .barrier(&vk::DependencyInfo::default().memory_barriers(&barrier));
    }

    /// Copies the first `size` bytes of `src` into `dst`.
    pub fn copy_buffer(&mut self, src: &Buffer, dst: &Buffer, size: u64) {
        let region = vk::BufferCopy {
            src_offset: 0,
            dst_offset: 0,
            size: size.min(src.size).min(dst.size),
        };
        // SAFETY: recording outside rendering; both buffers are live and at least
        // `region.size` long.
        unsafe {
            self.raw
                .ctx
                .device
                .cmd_copy_buffer(self.raw.cmd, src.raw, dst.raw, &[region])
        };
    }

    /// Copies a whole image into a tightly packed buffer (at least width·height·texel bytes).
    pub fn copy_image_to_buffer(&mut self, image: TransferImage, buffer: &Buffer) {
        let region = vk::BufferImageCopy {
            buffer_offset: 0,
            buffer_row_length: 0,
            buffer_image_height: 0,
            image_subresource: image.layers(),
            image_offset: vk::Offset3D::default(),
            image_extent: image.extent_3d(),
        };
        // SAFETY: recording outside rendering; the image is live and in `image.layout` (the
        // caller's transition; validation checks it); the buffer was sized for the image.
        unsafe {
            self.raw.ctx.device.cmd_copy_image_to_buffer(
                self.raw.cmd,
                image.image,
                image.layout,
                buffer.raw,
                &[region],
            )
        };
    }

    /// Scales `src` onto all of `dst` (nearest texel): formats that support BLIT_SRC/BLIT_DST.
    pub fn blit_image(&mut self, src: TransferImage, dst: TransferImage) {
        let corner = |e: vk::Extent2D| vk::Offset3D {
            x: e.width as i32,
            y: e.height as i32,
            z: 1,
        };
        let region = vk::ImageBlit {
            src_subresource: src.layers(),
            src_offsets: [vk::Offset3D::default(), corner(src.extent)],
            dst_subresource: dst.layers(),
            dst_offsets: [vk::Offset3D::default(), corner(dst.extent)],
        };
        // SAFETY: recording outside rendering; both images live, in the layouts named; the
        // caller checked the formats' blit support (Swapchain::new).
        unsafe {
            self.raw.ctx.device.cmd_blit_image(
                self.raw.cmd,
                src.image,
                src.layout,
                dst.image,
                dst.layout,
                &[region],
                vk::Filter::NEAREST,
            )
        };
    }

    /// Copies the texels the two images have in common (same format, no scaling).
    pub fn copy_image(&mut self, src: TransferImage, dst: TransferImage) {
        let region = vk::ImageCopy {
            src_subresource: src.layers(),
            src_offset: vk::Offset3D::default(),
            dst_subresource: dst.layers(),
            dst_offset: vk::Offset3D::default(),
            extent: vk::Extent3D {
                width: src.extent.width.min(dst.extent.width),
                height: src.extent.height.min(dst.extent.height),
                depth: 1,
            },
        };
        // SAFETY: recording outside rendering; both images live, in the layouts named, of the
        // same format (the caller's check); the region lies within both.
        unsafe {
            self.raw.ctx.device.cmd_copy_image(
                self.raw.cmd,
                src.image,
                src.layout,
                dst.image,
                dst.layout,
                &[region],
            )
        };
    }

    /// Fills a whole buffer with a repeated 32-bit value.
    pub fn fill_buffer(&mut self, buffer: &Buffer, value: u32) {
        // SAFETY: recording outside rendering; a live buffer created with TRANSFER_DST usage;
        // WHOLE_SIZE rounds down to 4 B.
        unsafe {
            self.raw
                .ctx
                .device
                .cmd_fill_buffer(self.raw.cmd, buffer.raw, 0, vk::WHOLE_SIZE, value)
        };
    }

    /// Writes `data` (a multiple of 4 bytes, at most 65,536) into a buffer from the command
    /// stream: per-frame parameters that need no host-visible memory or per-frame copies.
    pub fn update_buffer(&mut self, buffer: &Buffer, data: &[u8]) {
        debug_assert!(data.len() & 3 == 0 && data.len() <= 65_536);
        debug_assert!(data.len() as u64 <= buffer.size);
        // SAFETY: recording outside rendering; a live buffer with TRANSFER_DST usage, at least
        // data.len() bytes long; the size is a multiple of 4 within vkCmdUpdateBuffer's 64 KiB.
        unsafe {
            self.raw
                .ctx
                .device
                .cmd_update_buffer(self.raw.cmd, buffer.raw, 0, data)
        };
    }

    /// Binds a compute pipeline, pushes its constants and dispatches `groups` workgroups
    /// (linearly numbered; nothing is dispatched for 0).
    pub fn dispatch<T: bytemuck::Pod>(&mut self, pipeline: &Pipeline, constants: &T, groups: u32) {
        // SAFETY: recording outside rendering; the pipeline is live and a compute pipeline
        // (Pipeline::compute), whose layout has a compute push-constant range of size_of::<T>().
        unsafe {
            self.raw.ctx.device.cmd_bind_pipeline(
                self.raw.cmd,
                vk::PipelineBindPoint::COMPUTE,
                pipeline.raw,
            )
        };
        self.raw
            .push_constants(pipeline, vk::ShaderStageFlags::COMPUTE, constants);
        if groups == 0 {
            return;
        }
        // Every device takes 65,535 groups per dimension (the spec's minimum of
        // maxComputeWorkGroupCount); more go into rows of that many, and the shaders number the
        // groups as x + y·65535 (common/config.glsl: linear_group) and skip those past the end.
        let (x, y) = dispatch_grid(groups);
        // SAFETY: recording outside rendering with the compute pipeline just bound.
        unsafe { self.raw.ctx.device.cmd_dispatch(self.raw.cmd, x, y, 1) };
    }

    /// Binds a compute pipeline built with `image`'s set ([`Pipeline::compute_with_image`]),
    /// the set, its constants, and dispatches the group counts the device finds in the first
    /// 12 bytes of `args` (a buffer with INDIRECT_BUFFER usage, written by an earlier pass).
    pub fn dispatch_indirect<T: bytemuck::Pod>(
        &mut self,
        pipeline: &Pipeline,
        constants: &T,
        image: &StorageImageSet,
        args: &Buffer,
    ) {
        let device = &self.raw.ctx.device;
        // SAFETY: recording outside rendering; the pipeline is live, a compute pipeline whose
        // layout has `image`'s set layout at set 0 and a compute push-constant range of
        // size_of::<T>(); the set is live and points at a live image.
        unsafe {
            device.cmd_bind_pipeline(self.raw.cmd, vk::PipelineBindPoint::COMPUTE, pipeline.raw);
            device.cmd_bind_descriptor_sets(
                self.raw.cmd,
                vk::PipelineBindPoint::COMPUTE,
                pipeline.layout,
                0,
                &[image.set],
                &[],
            );
        }
        self.raw
            .push_constants(pipeline, vk::ShaderStageFlags::COMPUTE, constants);
        // SAFETY: recording outside rendering with the compute pipeline just bound; `args`
        // holds at least 12 bytes with INDIRECT_BUFFER usage.
        unsafe { device.cmd_dispatch_indirect(self.raw.cmd, args.raw, 0) };
    }

    /// Begins dynamic rendering with a viewport and scissor covering `info`'s render area; the
    /// returned pass ends it when dropped. The attachments must be in the layouts `info` names
    /// (the caller's transitions; validation checks it).
    pub fn begin_rendering(&mut self, info: &vk::RenderingInfo<'_>) -> RenderPass<'_, 'a> {
        let area = info.render_area;
        let viewport = vk::Viewport {
            x: area.offset.x as f32,
            y: area.offset.y as f32,
            width: area.extent.width as f32,
            height: area.extent.height as f32,
            min_depth: 0.0,
            max_depth: 1.0,
        };
        let Raw { ctx, cmd } = self.raw;
        // SAFETY: recording outside rendering (a pass borrows the encoder, so none is open);
        // the attachments' views are live.
        unsafe {
            ctx.commands13.begin_rendering(&ctx.device, cmd, info);
            ctx.device.cmd_set_viewport(cmd, 0, &[viewport]);
            ctx.device.cmd_set_scissor(cmd, 0, &[area]);
        }
        RenderPass {
            raw: self.raw,
            _encoder: PhantomData,
        }
    }
}

/// An encoder inside a debug label region, which ends when this is dropped.
pub struct Labelled<'e, 'a> {
    encoder: &'e mut Encoder<'a>,
}

impl<'a> std::ops::Deref for Labelled<'_, 'a> {
    type Target = Encoder<'a>;
    fn deref(&self) -> &Encoder<'a> {
        self.encoder
    }
}

impl<'a> std::ops::DerefMut for Labelled<'_, 'a> {
    fn deref_mut(&mut self) -> &mut Encoder<'a> {
        self.encoder
    }
}

impl Drop for Labelled<'_, '_> {
    fn drop(&mut self) {
        self.encoder.raw.ctx.end_label(self.encoder.raw.cmd);
    }
}

/// Dynamic rendering in progress on a borrowed encoder; dropping it ends the rendering.
/// Nothing but pipeline binds and draws can be recorded while it lives.
pub struct RenderPass<'e, 'a> {
    raw: Raw<'a>,
    _encoder: PhantomData<&'e mut Encoder<'a>>,
}

impl<'a> RenderPass<'_, 'a> {
    /// Binds a graphics pipeline and pushes its constants (vertex + fragment stages); the
    /// draws go through the returned [`Draws`].
    pub fn bind_pipeline<T: bytemuck::Pod>(
        &mut self,
        pipeline: &Pipeline,
        constants: &T,
    ) -> Draws<'_, 'a> {
        // SAFETY: inside rendering; the pipeline is live and a graphics pipeline.
        unsafe {
            self.raw.ctx.device.cmd_bind_pipeline(
                self.raw.cmd,
                vk::PipelineBindPoint::GRAPHICS,
                pipeline.raw,
            )
        };
        self.raw.push_constants(
            pipeline,
            vk::ShaderStageFlags::VERTEX | vk::ShaderStageFlags::FRAGMENT,
            constants,
        );
        Draws {
            raw: self.raw,
            _pass: PhantomData,
        }
    }

    /// [`bind_pipeline`](Self::bind_pipeline), then `address` (a buffer device address)
    /// pushed at byte `offset` (a vertex-pulling pipeline's records: after `constants`, or in
    /// a slot of theirs its shaders do not read).
    pub fn bind_pipeline_with_address<T: bytemuck::Pod>(
        &mut self,
        pipeline: &Pipeline,
        constants: &T,
        address: u64,
        offset: u32,
    ) -> Draws<'_, 'a> {
        let draws = self.bind_pipeline(pipeline, constants);
        // SAFETY: recording; the pipeline's layout has a push-constant range for both stages
        // reaching offset + 8 bytes (ProxyPass sizes it so for pulled records).
        unsafe {
            draws.raw.ctx.device.cmd_push_constants(
                draws.raw.cmd,
                pipeline.layout,
                vk::ShaderStageFlags::VERTEX | vk::ShaderStageFlags::FRAGMENT,
                offset,
                bytemuck::bytes_of(&address),
            )
        };
        draws
    }
}

impl Drop for RenderPass<'_, '_> {
    fn drop(&mut self) {
        // SAFETY: pairs with the begin in Encoder::begin_rendering on the same command buffer.
        unsafe {
            self.raw
                .ctx
                .commands13
                .end_rendering(&self.raw.ctx.device, self.raw.cmd)
        };
    }
}

/// Draws with the graphics pipeline just bound inside a render pass.
pub struct Draws<'p, 'a> {
    raw: Raw<'a>,
    _pass: PhantomData<&'p mut ()>,
}

impl Draws<'_, '_> {
    /// Binds `vertex_buffers` from binding 0 on and the index buffer, for the indexed draws.
    fn bind_vertices_and_indices(
        &mut self,
        vertex_buffers: &[&Buffer],
        indices: (&Buffer, vk::IndexType),
    ) {
        // At most three vertex buffers (mesh vertices + instances + occlusion culling's record
        // indices): no allocation per draw.
        debug_assert!(
            vertex_buffers.len() <= 3,
            "more vertex buffers than bindings used"
        );
        let mut raws = [vk::Buffer::null(); 3];
        let n = vertex_buffers.len().min(raws.len());
        for (raw, b) in raws.iter_mut().zip(vertex_buffers) {
            *raw = b.raw;
        }
        let (raws, offsets) = (&raws[..n], &[0u64; 3][..n]);
        let Raw { ctx, cmd } = self.raw;
        // SAFETY: recording; the buffers are live and owned by the caller until the frame has
        // finished (vertex and index usage: the engine creates them so).
        unsafe {
            ctx.device.cmd_bind_vertex_buffers(cmd, 0, raws, offsets);
            ctx.device
                .cmd_bind_index_buffer(cmd, indices.0.raw, 0, indices.1);
        }
    }

    /// Instanced, indexed draws of `instances` ranges (first, count): `vertex_buffers` bound
    /// from binding 0 on.
    pub fn indexed_instanced(
        &mut self,
        vertex_buffers: &[&Buffer],
        indices: (&Buffer, vk::IndexType),
        index_count: u32,
        instances: &[(u32, u32)],
    ) {
        self.bind_vertices_and_indices(vertex_buffers, indices);
        for &(first, count) in instances {
            // SAFETY: inside rendering with a bound pipeline whose vertex input matches the
            // buffers just bound.
            unsafe {
                self.raw
                    .ctx
                    .device
                    .cmd_draw_indexed(self.raw.cmd, index_count, count, 0, 0, first)
            };
        }
    }

    /// Non-instanced, indexed draws of `ranges` (first, count) of primitives that each take
    /// `vertices` consecutive vertex indices (the vertex shader pulls its record from
    /// gl_VertexIndex / vertices): `indices` holds the index pattern of `chunk` such
    /// primitives, drawn as many times as a range needs, each time from the range's first
    /// vertex (vertexOffset).
    pub fn indexed_pulled(
        &mut self,
        indices: (&Buffer, vk::IndexType),
        indices_per_primitive: u32,
        vertices: u32,
        chunk: u32,
        ranges: &[(u32, u32)],
    ) {
        let Raw { ctx, cmd } = self.raw;
        // SAFETY: recording, inside rendering with a bound pipeline without vertex input; the
        // index buffer is live.
        unsafe {
            ctx.device
                .cmd_bind_index_buffer(cmd, indices.0.raw, 0, indices.1)
        };
        for &(first, count) in ranges {
            let mut done = 0;
            while done < count {
                let n = (count - done).min(chunk);
                let vertex_offset = ((first + done) as u64 * vertices as u64) as i32;
                // SAFETY: as above; the indices stay within the buffer's `chunk` primitives.
                unsafe {
                    ctx.device.cmd_draw_indexed(
                        cmd,
                        n * indices_per_primitive,
                        1,
                        0,
                        vertex_offset,
                        0,
                    )
                };
                done += n;
            }
        }
    }

    /// One indexed draw whose parameters (`VkDrawIndexedIndirectCommand`) the device wrote.
    pub fn indexed_indirect(&mut self, indices: (&Buffer, vk::IndexType), args: &Buffer) {
        let Raw { ctx, cmd } = self.raw;
        // SAFETY: inside rendering with a bound pipeline without vertex input; the index
        // buffer and the argument buffer (INDIRECT_BUFFER usage, 20 bytes) are live.
        unsafe {
            ctx.device
                .cmd_bind_index_buffer(cmd, indices.0.raw, 0, indices.1);
            ctx.device
                .cmd_draw_indexed_indirect(cmd, args.raw, 0, 1, 20);
        }
    }

    /// One indexed, instanced draw whose counts the device wrote: the
    /// `VkDrawIndexedIndirectCommand` at byte `offset` of `args`, with vertex buffers bound as
    /// for [`indexed_instanced`](Self::indexed_instanced).
    pub fn indexed_indirect_instanced(
        &mut self,
        vertex_buffers: &[&Buffer],
        indices: (&Buffer, vk::IndexType),
        args: (&Buffer, u64),
    ) {
        self.bind_vertices_and_indices(vertex_buffers, indices);
        // SAFETY: inside rendering with a bound pipeline whose vertex input matches; the
        // argument buffer has INDIRECT_BUFFER usage and 20 bytes at `offset`, and its instance
        // range lies within the instance buffer (the cull pass sizes it).
        unsafe {
            self.raw
                .ctx
                .device
                .cmd_draw_indexed_indirect(self.raw.cmd, args.0.raw, args.1, 1, 20)
        };
    }

    /// A non-indexed, instanced draw without vertex buffers (the vertex shader makes its
    /// positions from the vertex and instance indices).
    pub fn vertices_instanced(&mut self, vertices: u32, instances: u32) {
        // SAFETY: inside rendering with a bound pipeline without vertex input.
        unsafe {
            self.raw
                .ctx
                .device
                .cmd_draw(self.raw.cmd, vertices, instances, 0, 0)
        };
    }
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
