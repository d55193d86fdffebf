//! The one descriptor the engine needs: a storage image for a compute shader to write
//! (everything else reaches shaders through buffer device addresses in push constants, and
//! images have no addresses). A set layout, a pool of one set and the set, destroyed together.

use std::sync::Arc;

use ash::vk;

use super::{Context, Image};
use crate::error::{Result, VkResultExt};

/// One `layout(set = 0, binding = 0) uniform image2D` for the compute stage, pointed at one
/// image (in the GENERAL layout while a dispatch writes it).
pub struct StorageImageSet {
    ctx: Arc<Context>,
    pub(crate) layout: vk::DescriptorSetLayout,
    pool: vk::DescriptorPool,
    pub(crate) set: vk::DescriptorSet,
}

impl StorageImageSet {
    /// The layout and a set pointing at `image` (created with STORAGE usage).
    pub fn new(ctx: &Arc<Context>, name: &str, image: &Image) -> Result<Self> {
        let binding = [vk::DescriptorSetLayoutBinding::default()
            .binding(0)
            .descriptor_type(vk::DescriptorType::STORAGE_IMAGE)
            .descriptor_count(1)
            .stage_flags(vk::ShaderStageFlags::COMPUTE)];
        let layout_info = vk::DescriptorSetLayoutCreateInfo::default().bindings(&binding);
        // SAFETY: valid create info; owned by the returned value (destroyed on its drop).
        let layout = unsafe { ctx.device.create_descriptor_set_layout(&layout_info, None) }
            .vk_call("vkCreateDescriptorSetLayout")?;
        let sizes = [vk::DescriptorPoolSize {
            ty: vk::DescriptorType::STORAGE_IMAGE,
            descriptor_count: 1,
        }];
        let pool_info = vk::DescriptorPoolCreateInfo::default()
            .max_sets(1)
            .pool_sizes(&sizes);
        // SAFETY: valid create info; owned by the returned value.
        let pool = match unsafe { ctx.device.create_descriptor_pool(&pool_info, None) } {
            Ok(pool) => pool,
            Err(e) => {
                // SAFETY: the layout was created above and nothing uses it yet.
                unsafe { ctx.device.destroy_descriptor_set_layout(layout, None) };
                return Err(e).vk_call("vkCreateDescriptorPool");
            }
        };
        let mut value = StorageImageSet {
            ctx: ctx.clone(),
            layout,
            pool,
            set: vk::DescriptorSet::null(),
        };
        let layouts = [layout];
        let alloc = vk::DescriptorSetAllocateInfo::default()
            .descriptor_pool(pool)
            .set_layouts(&layouts);
        // SAFETY: the pool holds one storage-image set of this layout; freed with the pool.
        value.set = unsafe { ctx.device.allocate_descriptor_sets(&alloc) }
            .vk_call("vkAllocateDescriptorSets")?[0];
        ctx.set_name(layout, &format!("{name} set layout"));
        ctx.set_name(pool, &format!("{name} pool"));
        ctx.set_name(value.set, name);
        value.point_at(image);
        Ok(value)
    }

    /// Points the set at `image` (the device must be done with frames that used the set).
    pub fn point_at(&mut self, image: &Image) {
        let info = [vk::DescriptorImageInfo::default()
            .image_view(image.view)
            .image_layout(vk::ImageLayout::GENERAL)];
        let write = [vk::WriteDescriptorSet::default()
            .dst_set(self.set)
            .dst_binding(0)
            .descriptor_type(vk::DescriptorType::STORAGE_IMAGE)
            .image_info(&info)];
        // SAFETY: the set is live and not in use by pending commands (callers wait first);
        // the view is live.
        unsafe { self.ctx.device.update_descriptor_sets(&write, &[]) };
    }
}

impl Drop for StorageImageSet {
    fn drop(&mut self) {
        // SAFETY: owners drop the set only after the frames using it have finished; the pool
        // frees its set.
        unsafe {
            self.ctx.device.destroy_descriptor_pool(self.pool, None);
            self.ctx
                .device
                .destroy_descriptor_set_layout(self.layout, None);
        }
    }
}
