//! `glyphmarch view --preset`: the demos a person would show on a laptop, ready-made — a field
//! of a whole brain's size or FURY's real ROI, drawn with the fastest method, turning, with the
//! frame rate in the title.

use std::path::PathBuf;

use glyphmarch::vk::surface::PresentMode;
use glyphmarch::{Error, Scene};

/// A named demo: its scene and the viewer settings it starts with. Options given beside it
/// (`--method`, `--present`, `--size`, `--cull`) win.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum ViewPreset {
    /// 184,000 generated tensor glyphs: the voxel count of a whole-brain DTI field at 2 mm.
    BrainGrid,
    /// FURY's DTI region of interest (30×30×30 voxels, 22,202 glyphs), read from
    /// `$GLYPHMARCH_DATA/fury-dmri/roi_{evals,evecs}.nii.gz` (default `../shared/data`).
    Roi,
}

/// Glyphs in the brain-sized grid (a 2 mm whole-brain mask holds about this many voxels).
pub const BRAIN_GRID_GLYPHS: u64 = 184_000;

impl ViewPreset {
    pub fn scene(self) -> Result<Scene, Error> {
        let glyphs = match self {
            ViewPreset::BrainGrid => serde_json::json!({
                "type": "tensor_grid", "count": BRAIN_GRID_GLYPHS, "seed": 7
            }),
            ViewPreset::Roi => {
                let dir = data_dir().join("fury-dmri");
                let evals = dir.join("roi_evals.nii.gz");
                let evecs = dir.join("roi_evecs.nii.gz");
                for f in [&evals, &evecs] {
                    if !f.is_file() {
                        return Err(Error::input(
                            f,
                            "not found: --preset roi reads FURY's DTI ROI (roi_evals.nii.gz and \
                             roi_evecs.nii.gz) from $GLYPHMARCH_DATA/fury-dmri; set \
                             GLYPHMARCH_DATA to the folder holding fury-dmri/",
                        ));
                    }
                }
                serde_json::json!({
                    "type": "tensor_field",
                    "evals": evals.to_string_lossy(),
                    "evecs": evecs.to_string_lossy(),
                })
            }
        };
        // No camera: the scene is framed automatically; a dark grey lets dark glyphs show.
        let scene = serde_json::json!({"background": [0.08, 0.08, 0.1], "glyphs": [glyphs]});
        Scene::from_json(&scene.to_string())
    }

    /// The compute visibility path: each covered pixel shaded once, the fastest method here.
    pub fn method(self) -> &'static str {
        "splat"
    }

    /// Mailbox (vsync without waiting, falling back to fifo): the title's FPS then shows what
    /// the GPU can draw rather than the display's refresh rate, without tearing.
    pub fn present(self) -> PresentMode {
        PresentMode::Mailbox
    }

    /// A laptop-sized window.
    pub fn size(self) -> (u32, u32) {
        (1024, 768)
    }
}

/// The real-data folder, as the tests find it.
fn data_dir() -> PathBuf {
    std::env::var_os("GLYPHMARCH_DATA")
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from("../shared/data"))
}
