//! A window's frame loop on the engine: acquire → record the [`Renderer`] into its offscreen
//! target → copy that into the swapchain image → present.
//!
//! Frames in flight come from a [`FrameRing`] (fences, timestamps); each frame slot has its
//! own acquire semaphore (safe to reuse once the slot's fence has signalled) and each swapchain
//! image its own present semaphore (safe to reuse once the image is acquired again). The
//! swapchain is recreated, after the device has gone idle, when the window is resized or an
//! acquire or present says OUT_OF_DATE or SUBOPTIMAL; the renderer's target follows its size.
//! While the window has zero area (minimised) frames are skipped, nothing is acquired.

use std::collections::HashSet;
use std::sync::Arc;

use ash::vk;
use gpu_allocator::MemoryLocation;

use crate::error::Result;
use crate::render::target::COLOR_FORMAT;
use crate::render::{Method, RenderedImage, Renderer};
use crate::scene::Camera;
use crate::vk::frame::{FinishedFrame, FrameRing};
use crate::vk::surface::{Acquired, BinarySemaphore, PresentMode, Presented, Surface, Swapchain};
use crate::vk::{Buffer, Context};

mod swapchain_copy;
use swapchain_copy::record_copy_to_swapchain;

/// Why a frame drew nothing.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Skip {
    /// The window (or its surface) has zero area.
    ZeroSize,
    /// The acquire said the swapchain is out of date; it is recreated before the next frame.
    OutOfDate,
}

/// A swapchain as (re)created, for the user.
#[derive(Debug, Clone)]
pub struct SwapchainInfo {
    /// Image size in pixels (width, height): the surface's current extent.
    pub size: (u32, u32),
    /// The present mode in use (the wanted one, or a fallback named in `notes`).
    pub present_mode: PresentMode,
    /// Pixel format of the swapchain images.
    pub format: vk::Format,
    /// Number of swapchain images the driver gave.
    pub images: usize,
    /// Why it was made: `start`, `resize`, `out of date`, `suboptimal`.
    pub reason: &'static str,
    /// Compromises made (fallback present mode or format).
    pub notes: Vec<String>,
}

/// What one call of [`Presenter::frame`] did.
#[derive(Debug, Default)]
pub struct FrameReport {
    /// `None` when a frame was drawn and presented.
    pub skipped: Option<Skip>,
    /// Earlier frames that finished meanwhile, with their GPU measurements (frames that drew
    /// nothing are left out).
    pub finished: Vec<FinishedFrame>,
    /// Set when the swapchain was (re)created for this frame.
    pub recreated: Option<SwapchainInfo>,
    /// With `screenshot`: the pixels of the presented image (RGBA8, row 0 at the top).
    pub screenshot: Option<RenderedImage>,
}

/// A window's frame loop: swapchain, per-slot acquire semaphores and the frame ring, recreated
/// as the window changes (module docs).
pub struct Presenter {
    ctx: Arc<Context>,
    surface: Arc<Surface>,
    wanted: PresentMode,
    swapchain: Option<Swapchain>,
    /// One per frame slot.
    acquire: Vec<BinarySemaphore>,
    ring: FrameRing,
    window_size: (u32, u32),
    /// Recreate the swapchain before the next frame, and why.
    stale: Option<&'static str>,
    /// Ids of submitted frames that drew nothing: their measurements are not reported.
    empty: HashSet<u64>,
}

impl Presenter {
    /// A presenter for `surface` with `frames_in_flight` frame slots (at least 2 are used).
    /// The swapchain is made at the first frame.
    pub fn new(
        ctx: &Arc<Context>,
        surface: Arc<Surface>,
        present_mode: PresentMode,
        window_size: (u32, u32),
        frames_in_flight: usize,
    ) -> Result<Self> {
        let frames = frames_in_flight.max(2);
        let ring = FrameRing::new(ctx, frames, "window")?;
        let acquire = (0..frames)
            .map(|i| BinarySemaphore::new(ctx, &format!("window frame {i} acquire semaphore")))
            .collect::<Result<Vec<_>>>()?;
        Ok(Presenter {
            ctx: ctx.clone(),
            surface,
            wanted: present_mode,
            swapchain: None,
            acquire,
            ring,
            window_size,
            stale: Some("start"),
            empty: HashSet::new(),
        })
    }

    /// Number of frame slots (at least 2).
    pub fn frames_in_flight(&self) -> usize {
        self.ring.frames_in_flight()
    }

    /// The present mode in use (`None` before the first swapchain).
    pub fn present_mode(&self) -> Option<PresentMode> {
        self.swapchain.as_ref().map(|s| s.present_mode)
    }

    /// Size of the swapchain images (`None` while there is none).
    pub fn size(&self) -> Option<(u32, u32)> {
        self.swapchain
            .as_ref()
            .map(|s| (s.extent.width, s.extent.height))
    }

    /// The window's new inner size in pixels; (0, 0) or any zero side means minimised.
    /// The swapchain is recreated at the next frame when the size differs from its own.
    pub fn set_window_size(&mut self, size: (u32, u32)) {
        if size != self.window_size {
            self.window_size = size;
            let drawable = size.0 > 0 && size.1 > 0;
            if drawable && self.stale.is_none() && self.size() != Some(size) {
                self.stale = Some("resize");
            }
        }
    }

    /// Draws one frame of `method` seen by `camera` and presents it; see [`FrameReport`].
    pub fn frame(
        &mut self,
        renderer: &mut Renderer,
        method: Method,
        camera: &Camera,
        screenshot: bool,
    ) -> Result<FrameReport> {
        let mut report = FrameReport::default();
        renderer.prepare(method)?;
        if self.window_size.0 == 0 || self.window_size.1 == 0 {
            report.skipped = Some(Skip::ZeroSize);
            return Ok(report);
        }
        if let Some(reason) = self.stale.or(self.swapchain.is_none().then_some("start")) {
            match self.recreate(renderer, reason)? {
                Some(info) => report.recreated = Some(info),
                None => {
                    report.skipped = Some(Skip::ZeroSize);
                    return Ok(report);
                }
            }
        }
        let Some(swapchain) = &self.swapchain else {
            report.skipped = Some(Skip::ZeroSize);
            return Ok(report);
        };

        let (mut recording, finished) = self.ring.begin()?;
        keep_drawn(&mut self.empty, finished, &mut report.finished);
        let acquire = &self.acquire[recording.slot()];
        let index = match swapchain.acquire(acquire)? {
            Acquired::OutOfDate => {
                // Nothing to draw into: submit the (empty) frame so the ring stays in step.
                self.stale = Some("out of date");
                let id = recording.submit()?;
                self.empty.insert(id);
                report.skipped = Some(Skip::OutOfDate);
                return Ok(report);
            }
            Acquired::Image { index, suboptimal } => {
                if suboptimal {
                    self.stale = Some("suboptimal");
                }
                index
            }
        };

        let mut enc = recording.encoder();
        renderer.record(&mut enc, method, camera);
        let extent = swapchain.extent;
        let readback = if screenshot && swapchain.readable {
            Some(Buffer::new(
                &self.ctx,
                "screenshot read-back",
                extent.width as u64 * extent.height as u64 * 4,
                vk::BufferUsageFlags::TRANSFER_DST,
                MemoryLocation::GpuToCpu,
            )?)
        } else {
            None
        };
        record_copy_to_swapchain(
            &mut enc,
            swapchain,
            index,
            renderer.color_image(),
            readback.as_ref(),
        );
        let waits = [(acquire.raw, vk::PipelineStageFlags::TRANSFER)];
        let signals = [swapchain.present_semaphore(index).raw];
        recording.submit_with(&waits, &signals)?;
        match swapchain.present(index)? {
            Presented::Optimal => {}
            Presented::Suboptimal => self.stale = Some("suboptimal"),
            Presented::OutOfDate => self.stale = Some("out of date"),
        }

        if screenshot {
            let bgra = swapchain.is_bgra();
            let done = self.ring.drain()?;
            keep_drawn(&mut self.empty, done, &mut report.finished);
            report.screenshot = Some(match readback {
                Some(buffer) => {
                    let mut rgba = buffer.read()?.to_vec();
                    if bgra {
                        for p in rgba.chunks_exact_mut(4) {
                            p.swap(0, 2);
                        }
                    }
                    RenderedImage {
                        width: extent.width,
                        height: extent.height,
                        rgba,
                        depth: Vec::new(),
                        depth_map: renderer.depth_map(camera),
                        debug: None,
                    }
                }
                // Swapchain images that cannot be read: render the same frame offscreen.
                None => renderer.render(method, camera)?,
            });
        }
        Ok(report)
    }

    /// Waits for every frame in flight; their measurements (frames that drew something).
    pub fn finish(&mut self) -> Result<Vec<FinishedFrame>> {
        let mut out = Vec::new();
        let done = self.ring.drain()?;
        keep_drawn(&mut self.empty, done, &mut out);
        Ok(out)
    }

    /// A new swapchain for the current window size, the old one retired into it, and the
    /// renderer's target resized to match. `None` when the surface has zero area.
    fn recreate(
        &mut self,
        renderer: &mut Renderer,
        reason: &'static str,
    ) -> Result<Option<SwapchainInfo>> {
        // Nothing may still use the old swapchain's images and semaphores, nor the old target.
        self.ctx.wait_idle()?;
        let old = self.swapchain.take();
        let new = Swapchain::new(
            &self.ctx,
            &self.surface,
            self.window_size,
            self.wanted,
            COLOR_FORMAT,
            old.as_ref(),
        )?;
        drop(old);
        let Some(swapchain) = new else {
            return Ok(None);
        };
        renderer.resize((swapchain.extent.width, swapchain.extent.height))?;
        let info = SwapchainInfo {
            size: (swapchain.extent.width, swapchain.extent.height),
            present_mode: swapchain.present_mode,
            format: swapchain.format.format,
            images: swapchain.image_count(),
            reason,
            notes: swapchain.notes.clone(),
        };
        self.swapchain = Some(swapchain);
        self.stale = None;
        Ok(Some(info))
    }
}

impl Drop for Presenter {
    fn drop(&mut self) {
        // The swapchain's semaphores and images may still be used by a present or a frame.
        let _ = self.ctx.wait_idle();
        self.swapchain = None;
    }
}

/// Moves the finished frames that drew something into `out`.
fn keep_drawn(
    empty: &mut HashSet<u64>,
    frames: impl IntoIterator<Item = FinishedFrame>,
    out: &mut Vec<FinishedFrame>,
) {
    for f in frames {
        if !empty.remove(&f.id) {
            out.push(f);
        }
    }
}
