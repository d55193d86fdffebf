//! Antialiasing by coverage (`--effects aa=coverage`; README, "Antialiasing"): the cheaper,
//! less exact alternative to recasting the silhouette pixels (`aa`, render::antialias).
//!
//! Each ellipsoid's vertex shader finds its exact outline on screen, an ellipse
//! (shaders/common/screen_ellipse.glsl). Every pixel of the glyph's footprint is then either
//! inside (its square wholly covered: drawn opaque, as without antialiasing) or an edge pixel
//! (partly covered: the glyph shaded once, exactly, at the covered part's centroid and blended
//! over what lies behind by the pixel's coverage, in closed form: the slab between the
//! outline's tangents, less what the outline's curvature takes off it;
//! shaders/common/coverage.glsl).
//!
//! In screen-space quads (the default proxy) that is one pass: the glyph pass draws in a
//! rectangle of each outline (the screen-aligned one, or the outline's own along the ellipse's
//! axes where that is much smaller) grown by the pixel square's half-extent along its axes
//! (½ to √2/2 pixel), which reaches every pixel the outline crosses, with premultiplied
//! blending, and writes the edge pixels' depth too. Its
//! fragment shaders run one intersection for both kinds of pixel, without branches (a CPU
//! rasterizer runs every branch of a shader for every pixel). Nothing here is built for it.
//! What an edge blends over is what was drawn before it: exact over the background and over
//! glyphs drawn earlier; a glyph drawn later behind an edge pixel fails the depth test there,
//! so that pixel keeps the background's share (mean error against the two-pass form, measured
//! at 02819d7: 1.24 → 1.29/255 on the FURY ROI, 4.65 → 4.74 on the 10,000 grid; README).
//!
//! In box proxies, whose faces do not reach the pixels just outside the silhouette, the glyph
//! pass draws only the inside pixels; after every glyph is drawn the depth is copied here
//! ([`EdgeDepth`]) and an edge pass draws each glyph again in its outline's rectangle. Its quads
//! lie at each glyph's nearest depth and are tested early against the depth drawn; each
//! surviving fragment then compares its own exact depth, at the centroid point, with the copy
//! (it writes no depth, so that what it blends over stays testable). So an edge blends over
//! the background and over other glyphs alike, in any order.
//!
//! Nothing of it exists without `aa=coverage`: no copy, no edge pipeline, no test in the glyph
//! shaders. Where two glyphs cut each other, their crossing is blended by a pass of its own
//! (render::crossings), only in scenes with such pairs. Not antialiased by it: cones
//! (refused: `aa` antialiases them); edges of two glyphs in one pixel blend in draw
//! order, which is why it is refused under occlusion culling (its lists' order is not the
//! bricks', so the image would not be the frustum-culled one).

use std::sync::Arc;

use ash::vk;
use gpu_allocator::MemoryLocation;

use super::target::RenderTarget;
use crate::error::Result;
use crate::vk::command::Encoder;
use crate::vk::{Buffer, Context};

/// The depth drawn by the glyph pass, copied for the edge pass's exact test.
pub struct EdgeDepth {
    depth: Buffer,
    size: (u32, u32),
}

impl EdgeDepth {
    /// A copy buffer for a target of `size` pixels (4 bytes each).
    pub fn new(ctx: &Arc<Context>, size: (u32, u32)) -> Result<Self> {
        use vk::BufferUsageFlags as U;
        let depth = Buffer::new(
            ctx,
            "coverage antialiasing: depth drawn",
            size.0 as u64 * size.1 as u64 * 4,
            U::STORAGE_BUFFER | U::SHADER_DEVICE_ADDRESS | U::TRANSFER_DST,
            MemoryLocation::GpuOnly,
        )?;
        Ok(EdgeDepth { depth, size })
    }

    /// The same for a new target size; nothing when unchanged.
    pub fn resize(&mut self, ctx: &Arc<Context>, size: (u32, u32)) -> Result<()> {
        if size != self.size {
            *self = EdgeDepth::new(ctx, size)?;
        }
        Ok(())
    }

    /// Copies `target`'s depth between two renderings (the caller ends one and resumes after)
    /// and makes the copy visible to the edge pass's fragment shader; after the previous
    /// frame's edge pass has read the last copy.
    pub fn record_copy(&self, enc: &mut Encoder<'_>, target: &RenderTarget) {
        use vk::{AccessFlags2 as A, PipelineStageFlags2 as S};
        enc.memory_barrier(
            (S::FRAGMENT_SHADER, A::SHADER_STORAGE_READ),
            (S::COPY, A::TRANSFER_WRITE),
        );
        target.copy_depth(enc, &self.depth);
        enc.memory_barrier(
            (S::COPY, A::TRANSFER_WRITE),
            (S::FRAGMENT_SHADER, A::SHADER_STORAGE_READ),
        );
    }

    /// Device address of the copy (the edge pass's push constants).
    pub fn address(&self) -> u64 {
        self.depth.device_address()
    }
}
