//! The command line's grammar: subcommands, their options, and the value types they parse
//! into. Options that several subcommands share are declared once here and flattened in.

use std::fmt;
use std::path::PathBuf;
use std::str::FromStr;

use clap::builder::PossibleValue;
use clap::{Args, Parser, Subcommand, ValueEnum};
use glyphmarch::accuracy::Truth;
use glyphmarch::bench::compare::{parse_tolerance, GateOptions};
use glyphmarch::bench::runner;
use glyphmarch::render::Culling;
use glyphmarch::scene::effects::EffectReaches;
use glyphmarch::scene::field::{
    Extent, Frame, NegativePolicy, ScaleSpec, SliceSpec, TensorFieldSpec, TensorOrder,
};
use glyphmarch::vk::surface::PresentMode;
use glyphmarch::Error;

use crate::preset::ViewPreset;

/// The method `render` and `view` draw when none is given.
pub const DEFAULT_METHOD: &str = "sdf";

#[derive(Parser)]
#[command(
    name = "glyphmarch",
    version,
    about = "Ray-marched SDF and polygon DTI glyphs on Vulkan"
)]
#[command(arg_required_else_help = true)]
pub struct Cli {
    /// List the Vulkan devices the loader reports (as JSON: name, type, driver, API, vendor and
    /// device ids, driver version, whether usable) and exit.
    #[arg(long)]
    pub list_devices: bool,
    #[command(subcommand)]
    pub command: Option<Command>,
}

// One value per process, parsed once: boxing the big variants would save nothing.
#[allow(clippy::large_enum_variant)]
#[derive(Subcommand)]
pub enum Command {
    /// Print what a scene draws as JSON: glyph count, skipped voxels by reason, FA/MD of the
    /// drawn tensor glyphs, world bounds, bytes per glyph.
    Info(SceneArgs),
    /// Render one frame of a scene to a PNG.
    Render(RenderArgs),
    /// Open a window on a scene. Mouse: left drag orbits, right/middle drag pans, wheel zooms.
    /// Keys: 1-6 method (poly100, poly200, poly724, sdf, analytic, splat), c cones, r
    /// auto-rotation, s screenshot, Esc quits. The title shows FPS, GPU ms and the glyph count.
    View(Box<ViewArgs>),
    /// What each method and setting costs and buys: its error against the exact image
    /// (coverage IoU, missing/extra pixels, depth and normal error) beside its GPU frame time;
    /// writes accuracy.json, accuracy.csv and pareto.svg.
    Accuracy(AccuracyArgs),
    /// The paper's experiment: frame rate per method and glyph count, the scene rotating, timed
    /// with GPU timestamps; with --compare / --ab, the perf gate (exit status 3 on a regression).
    Bench(Box<BenchArgs>),
    /// Compare stored bench summaries: CURRENT runs (one or more summary.json) against
    /// --baseline, with the perf gate's rules; exit status 3 on a regression.
    Compare(CompareArgs),
    /// Fit diffusion tensors (two-pass WLS) and the uncertainty cone of e1 in every voxel;
    /// writes PREFIX_{evals,evecs,fa,cone_deg}.nii.gz and prints a JSON summary.
    Fit(FitArgs),
}

/// Which Vulkan device runs the command, and whether the validation layer watches it.
#[derive(Args, Clone)]
pub struct DeviceArgs {
    /// Pick the Vulkan device whose name contains this (case-insensitive).
    #[arg(long, global = true)]
    pub device: Option<String>,
    /// Enable VK_LAYER_KHRONOS_validation; validation errors make the command fail.
    /// Also on when GLYPHMARCH_VALIDATION=1.
    #[arg(long, global = true)]
    pub validation: bool,
}

impl DeviceArgs {
    /// `--validation`, or `GLYPHMARCH_VALIDATION` set to 1 or true.
    pub fn validation_on(&self) -> bool {
        self.validation
            || std::env::var("GLYPHMARCH_VALIDATION").is_ok_and(|v| v == "1" || v == "true")
    }
}

/// A scene as `info` and `render` take it: a scene file, a tensor field given as flags, or
/// the field added to the file's glyphs.
#[derive(Args, Clone)]
pub struct SceneArgs {
    /// The scene JSON (or give a tensor field with --evals/--evecs, --tensor or --dtifit).
    #[arg(required_unless_present_any = ["evals", "tensor"])]
    pub scene: Option<PathBuf>,
    #[command(flatten)]
    pub field: FieldArgs,
}

/// A tensor field on the command line: the `tensor_field` scene entry as flags (README, "Real
/// tensor data"). Added to the scene file's glyphs when both are given.
#[derive(Args, Clone, Default)]
pub struct FieldArgs {
    /// Eigenvalues, (X, Y, Z, 3) (DIPY/FURY layout; NIfTI, MRtrix .mif or NRRD); needs
    /// --evecs.
    #[arg(long, requires = "evecs", conflicts_with_all = ["tensor", "dtifit"])]
    pub evals: Option<PathBuf>,
    /// Eigenvectors in columns, (X, Y, Z, 3, 3); needs --evals.
    #[arg(long, requires = "evals")]
    pub evecs: Option<PathBuf>,
    /// Six-component tensor image: NIfTI (X, Y, Z, 6) or (X, Y, Z, 1, 6), MRtrix .mif/.mih
    /// (its own order and scanner frame), or NRRD .nrrd/.nhdr (Teem/Slicer tensors).
    #[arg(long, conflicts_with = "dtifit")]
    pub tensor: Option<PathBuf>,
    /// FSL dtifit output prefix: reads PREFIX_L1..L3 and PREFIX_V1..V3 (.nii.gz or .nii).
    #[arg(long, value_name = "PREFIX")]
    pub dtifit: Option<PathBuf>,
    /// Component order of --tensor: dipy, fsl or mrtrix.
    #[arg(long)]
    pub order: Option<TensorOrder>,
    /// Skip voxels where this 3-D NIfTI is 0.
    #[arg(long)]
    pub mask: Option<PathBuf>,
    /// Skip voxels with FA below this.
    #[arg(long)]
    pub fa_threshold: Option<f64>,
    /// One plane of voxels, AXIS:INDEX (e.g. z:15).
    #[arg(long, conflicts_with = "extent")]
    pub slice: Option<SliceSpec>,
    /// A box of voxels, X0:X1,Y0:Y1,Z0:Z1 (inclusive indices).
    #[arg(long)]
    pub extent: Option<Extent>,
    /// Glyph size: max[:FACTOR] (default max:1, the largest eigenvalue fills the voxel) or
    /// absolute:FACTOR (semi-axis = FACTOR x eigenvalue).
    #[arg(long)]
    pub scale: Option<ScaleSpec>,
    /// Negative eigenvalues: skip, clamp, abs or highlight (default).
    #[arg(long)]
    pub negative: Option<NegativePolicy>,
    /// Voxels whose largest |eigenvalue| is at most this are background (default 1e-8).
    #[arg(long)]
    pub background_floor: Option<f64>,
    /// Draw voxels with FA below this as spheres (default 0.01; 0 turns it off).
    #[arg(long)]
    pub isotropic_fa: Option<f64>,
    /// Colour of those spheres, R,G,B in [0, 1] (default: the direction colour).
    #[arg(long, value_parser = parse_rgb)]
    pub isotropic_color: Option<[f64; 3]>,
    /// Eigenvectors in the voxel axes (voxel, DIPY/FSL; default) or world axes (world, MRtrix).
    #[arg(long)]
    pub frame: Option<Frame>,
    /// Raise every semi-axis to at least this fraction of the largest (FURY uses 0.05).
    #[arg(long)]
    pub min_ratio: Option<f64>,
    /// Cone half-angles (degrees) on the same grid, e.g. `glyphmarch fit`'s P_cone_deg.nii.gz:
    /// draws an uncertainty cone about e1 in every voxel with a defined angle.
    #[arg(long)]
    pub cones: Option<PathBuf>,
    /// A scalar 3-D image (FA map, T1, b0; NIfTI, MRtrix or NRRD) drawn as the slice plane
    /// under the glyphs; needs --slice.
    #[arg(long, requires = "slice")]
    pub underlay: Option<PathBuf>,
    /// The underlay's window LO:HI in its own units (default: its 2nd–98th percentile).
    #[arg(long, requires = "underlay", value_parser = parse_window)]
    pub underlay_window: Option<[f64; 2]>,
}

impl FieldArgs {
    /// Whether a field file (--evals, --tensor or --dtifit) names the field to draw.
    pub fn given(&self) -> bool {
        self.evals.is_some() || self.tensor.is_some() || self.dtifit.is_some()
    }

    /// The file that names the field (--evals, else --tensor, else the --dtifit prefix), if any.
    pub fn source(&self) -> Option<&PathBuf> {
        self.evals
            .as_ref()
            .or(self.tensor.as_ref())
            .or(self.dtifit.as_ref())
    }

    /// Whether any option that shapes a field is given (they mean nothing without one).
    fn any_field_option(&self) -> bool {
        self.order.is_some()
            || self.mask.is_some()
            || self.fa_threshold.is_some()
            || self.slice.is_some()
            || self.extent.is_some()
            || self.scale.is_some()
            || self.negative.is_some()
            || self.background_floor.is_some()
            || self.isotropic_fa.is_some()
            || self.isotropic_color.is_some()
            || self.frame.is_some()
            || self.min_ratio.is_some()
            || self.cones.is_some()
            || self.underlay.is_some()
    }

    /// The scene entry these flags describe; `None` without --evals/--tensor.
    pub fn spec(&self) -> Result<Option<TensorFieldSpec>, Error> {
        if !self.given() {
            if self.any_field_option() {
                return Err(Error::Usage(
                    "tensor-field options need --evals and --evecs, --tensor, or --dtifit".into(),
                ));
            }
            return Ok(None);
        }
        let d = TensorFieldSpec::default();
        Ok(Some(TensorFieldSpec {
            evals: self.evals.clone(),
            evecs: self.evecs.clone(),
            tensor: self.tensor.clone(),
            dtifit: self.dtifit.clone(),
            order: self.order,
            mask: self.mask.clone(),
            fa_threshold: self.fa_threshold,
            slice: self.slice,
            extent: self.extent,
            scale: self.scale.unwrap_or(d.scale),
            negative: self.negative.unwrap_or(d.negative),
            background_floor: self.background_floor.unwrap_or(d.background_floor),
            isotropic_fa: self.isotropic_fa.unwrap_or(d.isotropic_fa),
            isotropic_color: self.isotropic_color,
            frame: self.frame.unwrap_or(d.frame),
            min_ratio: self.min_ratio,
            cones: self.cones.clone(),
            underlay: self.underlay.clone(),
            underlay_window: self.underlay_window,
            ..d
        }))
    }
}

/// `--cull`, shared by `render`, `view` and `bench`.
#[derive(Args, Clone)]
pub struct CullArgs {
    /// How glyphs are culled: none, frustum (bricks outside the view) or occlusion (GPU
    /// occlusion culling per glyph, two-phase, for the raster methods; a lone `render` frame
    /// has no history, so its late pass draws what the empty early pass could not hide).
    #[arg(long, value_enum, default_value_t = CullArg(Culling::default()))]
    pub cull: CullArg,
}

/// `--effects` and `--light`, shared by `render`, `view`, `accuracy` and `bench` (README,
/// "Effects").
#[derive(Args, Clone, Default)]
pub struct EffectsArgs {
    /// Shading effects, comma-separated: aa or aa=N (antialiasing: silhouette pixels cast
    /// again with N shaded samples, default 8; cones included), ao (ambient occlusion by the
    /// neighbouring glyphs), shadows (soft shadows from one directional light), map=N (each
    /// glyph's precomputed map: (N+1)² samples; default 12, 24 with cones), or none. For the
    /// sdf and analytic methods, with any --cull, and for splat; ao and shadows also for the
    /// polygons (polyN, polyauto).
    #[arg(long, value_parser = parse_effects)]
    pub effects: Option<glyphmarch::scene::effects::Effects>,
    /// The direction towards the light of --effects shadows, world X,Y,Z (default: the
    /// scene's `light`, else over the initial camera's left shoulder).
    #[arg(long, value_parser = parse_light, allow_hyphen_values = true)]
    pub light: Option<glam::DVec3>,
    #[command(flatten)]
    pub reaches: ReachArgs,
}

impl EffectsArgs {
    /// The effects asked for (none by default).
    pub fn effects(&self) -> glyphmarch::scene::effects::Effects {
        self.effects.unwrap_or_default()
    }

    /// Puts `--light`, the reaches and the penumbra on the scene.
    pub fn apply(&self, scene: &mut glyphmarch::Scene) {
        if let Some(l) = self.light {
            scene.light = Some(l);
        }
        scene.reaches = scene.reaches.overridden(self.reaches.given());
    }
}

/// `--ao-reach`, `--shadow-reach`, `--penumbra`, shared by `render`, `view`, `accuracy` and
/// `bench` (README, "Effects").
#[derive(Args, Clone, Default)]
pub struct ReachArgs {
    /// AO reach D of --effects ao, in scene units (the median largest glyph radius; default
    /// 1; README, "Effects"): how far around a surface point neighbours occlude it.
    #[arg(long, value_parser = parse_ao_reach)]
    pub ao_reach: Option<f64>,
    /// Shadow reach T of --effects shadows, in scene units (default 4): how far towards the
    /// light a glyph can shadow another.
    #[arg(long, value_parser = parse_shadow_reach)]
    pub shadow_reach: Option<f64>,
    /// Penumbra sharpness k of --effects shadows (default 8; larger: sharper edges).
    #[arg(long, value_parser = parse_penumbra)]
    pub penumbra: Option<f64>,
}

impl ReachArgs {
    /// The AO reach, shadow reach and penumbra given ([`EffectReaches::overridden`]'s order).
    pub fn given(&self) -> [Option<f64>; 3] {
        [self.ao_reach, self.shadow_reach, self.penumbra]
    }
}

fn number(s: &str) -> Result<f64, String> {
    s.trim()
        .parse()
        .map_err(|_| format!("{s:?}: give a number"))
}

fn parse_ao_reach(s: &str) -> Result<f64, String> {
    EffectReaches::check_reach("--ao-reach", number(s)?).map_err(|e| e.to_string())
}

fn parse_shadow_reach(s: &str) -> Result<f64, String> {
    EffectReaches::check_reach("--shadow-reach", number(s)?).map_err(|e| e.to_string())
}

fn parse_penumbra(s: &str) -> Result<f64, String> {
    EffectReaches::check_penumbra("--penumbra", number(s)?).map_err(|e| e.to_string())
}

fn parse_effects(s: &str) -> Result<glyphmarch::scene::effects::Effects, String> {
    glyphmarch::scene::effects::Effects::parse(s).map_err(|e| e.to_string())
}

fn parse_light(s: &str) -> Result<glam::DVec3, String> {
    let v: Vec<f64> = s
        .split(',')
        .map(|x| x.trim().parse::<f64>())
        .collect::<Result<_, _>>()
        .map_err(|_| format!("{s:?}: give three numbers X,Y,Z"))?;
    let [x, y, z] = v[..] else {
        return Err(format!("{s:?}: give three numbers X,Y,Z"));
    };
    glyphmarch::scene::effects::check_light("--light", [x, y, z]).map_err(|e| e.to_string())
}

/// The perf gate's strictness, shared by `bench --compare/--ab` and `compare`.
#[derive(Args, Clone)]
pub struct GateArgs {
    /// Perf gate: how much slower (GPU ms p50) a cell may be, e.g. 10% or 0.1.
    #[arg(long, default_value_t = Tolerance(GateOptions::default().tolerance))]
    pub tolerance: Tolerance,
    /// Perf gate: how many more instructions per frame a cell may execute.
    #[arg(long, default_value_t = Tolerance(GateOptions::default().instructions_tolerance))]
    pub instructions_tolerance: Tolerance,
    /// Perf gate: divide every cell's GPU time by this method's at the same count, measured
    /// in the same run (cancels part of the machine's speed, not all of it).
    #[arg(long)]
    pub normalize_by: Option<String>,
}

impl GateArgs {
    /// The engine's gate options these flags set (the rest at their defaults).
    pub fn options(&self) -> GateOptions {
        GateOptions {
            tolerance: self.tolerance.0,
            instructions_tolerance: self.instructions_tolerance.0,
            normalize_by: self.normalize_by.clone(),
            ..Default::default()
        }
    }
}

/// `glyphmarch render`'s options.
#[derive(Args, Clone)]
pub struct RenderArgs {
    #[command(flatten)]
    pub scene: SceneArgs,
    #[command(flatten)]
    pub viewpoint: ViewpointArgs,
    /// Draw orientation letters (R/L, A/P, S/I) at the image's edges.
    #[arg(long)]
    pub labels: bool,
    #[command(flatten)]
    pub effects: EffectsArgs,
    /// How the PNG stores colour: linear (the rendered values, for measurement; default) or
    /// srgb (sRGB-encoded with the sRGB chunk, for looking at).
    #[arg(long, value_enum, default_value_t = Encoding::Linear)]
    pub encoding: Encoding,
    /// The PNG to write (8-bit RGBA, linear colour).
    #[arg(long)]
    pub out: PathBuf,
    /// The method and its settings (poly100, sdf, sdf:steps=32, analytic, splat, …).
    #[arg(long, default_value = DEFAULT_METHOD)]
    pub method: String,
    /// Image size WxH (default: the scene's `size`, else 512x512).
    #[arg(long)]
    pub size: Option<Size>,
    #[command(flatten)]
    pub cull: CullArgs,
    #[command(flatten)]
    pub device: DeviceArgs,
}

/// `--encoding`.
#[derive(Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Encoding {
    /// The linear values as rendered.
    Linear,
    /// sRGB-encoded.
    Srgb,
}

impl From<Encoding> for glyphmarch::render::target::PngEncoding {
    fn from(e: Encoding) -> Self {
        match e {
            Encoding::Linear => Self::Linear,
            Encoding::Srgb => Self::Srgb,
        }
    }
}

/// An anatomical view instead of the scene's camera (README, "Views").
#[derive(Args, Clone, Default)]
pub struct ViewpointArgs {
    /// Look along a slice's normal in world (RAS) space, framed to the scene: axial, coronal
    /// or sagittal (neurological: the subject's right on the image's right).
    #[arg(long)]
    pub view: Option<glyphmarch::scene::AnatomicalView>,
    /// With --view axial or coronal: the radiological convention (the subject's right on the
    /// image's left).
    #[arg(long, requires = "view")]
    pub radiological: bool,
    /// perspective or orthographic (parallel rays; the view's height is what the perspective
    /// camera shows at its target). Default: the scene camera's, perspective if it names none.
    #[arg(long)]
    pub projection: Option<glyphmarch::scene::Projection>,
}

impl ViewpointArgs {
    /// Puts the view's camera on `scene` when one is asked for.
    pub fn apply(&self, scene: &mut glyphmarch::Scene) {
        if let Some(view) = self.view {
            scene.set_view(
                view,
                self.radiological,
                glyphmarch::scene::view::VIEW_FOV_DEG,
            );
        }
        if let Some(p) = self.projection {
            scene.set_projection(p);
        }
    }
}

/// `glyphmarch view`'s options.
#[derive(Args, Clone)]
pub struct ViewArgs {
    /// The scene JSON (or give a tensor field with --evals/--evecs or --tensor, or a
    /// --preset).
    #[arg(required_unless_present_any = ["evals", "tensor", "dtifit", "preset"])]
    pub scene: Option<PathBuf>,
    #[command(flatten)]
    pub field: FieldArgs,
    #[command(flatten)]
    pub viewpoint: ViewpointArgs,
    /// A ready-made demo: brain-grid (184,000 tensor glyphs, a whole brain's voxel count)
    /// or roi (FURY's DTI ROI from $GLYPHMARCH_DATA/fury-dmri), drawn with splat, turning,
    /// in a 1024x768 window with mailbox presentation; --method, --present and --size
    /// given beside it win.
    #[arg(long, value_enum, conflicts_with_all = ["scene", "evals", "tensor", "dtifit"])]
    pub preset: Option<ViewPreset>,
    /// The method drawn first (keys 1-6 switch), with its settings (default sdf).
    #[arg(long)]
    pub method: Option<String>,
    /// Initial window size WxH (default: the scene's `size`, else 512x512).
    #[arg(long)]
    pub size: Option<Size>,
    /// fifo (vsync, the default), mailbox or immediate; unsupported modes fall back to fifo.
    #[arg(long, value_enum)]
    pub present: Option<PresentArg>,
    #[command(flatten)]
    pub cull: CullArgs,
    /// Run this many frames, then exit.
    #[arg(long, value_parser = clap::value_parser!(u64).range(1..))]
    pub frames: Option<u64>,
    /// With --frames: save the last frame here. Otherwise where `s` saves.
    #[arg(long)]
    pub screenshot: Option<PathBuf>,
    /// Start with the auto-rotation on.
    #[arg(long)]
    pub rotate: bool,
    /// Start with the orientation letters (R/L, A/P, S/I) at the window's edges (key l).
    #[arg(long)]
    pub labels: bool,
    /// Start with these effects (keys a and h toggle ambient occlusion and shadows).
    #[command(flatten)]
    pub effects: EffectsArgs,
    /// Test aid: resize the window through a fixed sequence (incl. zero size) while running,
    /// N times over (`--script-resizes` alone: once).
    #[arg(long, hide = true, num_args = 0..=1, default_missing_value = "1", default_value = "0",
          value_parser = clap::value_parser!(u32).range(0..=10_000))]
    pub script_resizes: u32,
    /// Test aid: press these keys (comma-separated, e.g. 2,4,c,s), a few frames apart.
    #[arg(long, hide = true)]
    pub script_keys: Option<String>,
    #[command(flatten)]
    pub device: DeviceArgs,
}

/// `glyphmarch accuracy`'s options.
#[derive(Args, Clone)]
pub struct AccuracyArgs {
    /// The scene JSON to measure on (docs/scenes/accuracy_grid.json is the README's).
    pub scene: PathBuf,
    #[command(flatten)]
    pub viewpoint: ViewpointArgs,
    /// Output directory for accuracy.json, accuracy.csv and pareto.svg.
    #[arg(long)]
    pub out: PathBuf,
    /// Methods and SDF settings (`sdf:steps=16:eps=1e-3`, …).
    #[arg(long, default_value = glyphmarch::accuracy::DEFAULT_METHODS)]
    pub methods: String,
    /// Image size WxH (default: the scene's `size`, else 512x512).
    #[arg(long)]
    pub size: Option<Size>,
    /// Ground truth: `cpu` (f64 ray casting), `analytic` (the exact method on the
    /// device), or `auto` (cpu up to 5000 glyphs).
    #[arg(long, value_enum, default_value_t = TruthArg::Auto)]
    pub truth: TruthArg,
    /// Frames timed per method for gpu_ms_p50.
    #[arg(long, default_value_t = 20, value_parser = clap::value_parser!(u32).range(1..=100_000))]
    pub timing_frames: u32,
    /// Also measure each effect (for the methods that have them): its error per pixel against
    /// the CPU's exact reference and its GPU time.
    #[command(flatten)]
    pub effects: EffectsArgs,
    #[command(flatten)]
    pub device: DeviceArgs,
}

/// `glyphmarch bench`'s options.
#[derive(Args, Clone)]
pub struct BenchArgs {
    /// Methods and settings, comma-separated (poly100, sdf, sdf:steps=32, analytic, boxes, …).
    #[arg(long, default_value = runner::DEFAULT_METHODS)]
    pub methods: String,
    /// Glyph counts of the generated, seeded tensor grid.
    #[arg(long, default_values_t = runner::DEFAULT_COUNTS, value_delimiter = ',')]
    pub counts: Vec<usize>,
    /// Timed seconds per (method, count) cell; 60 is the paper's protocol.
    #[arg(long, default_value_t = runner::DEFAULT_SECONDS)]
    pub seconds: f64,
    /// Frames drawn and dropped before each cell's timing starts.
    #[arg(long, default_value_t = runner::DEFAULT_WARMUP_FRAMES)]
    pub warmup_frames: u32,
    /// Image size WxH (the default is the paper's).
    #[arg(long, default_value_t = Size(runner::DEFAULT_SIZE))]
    pub size: Size,
    /// Bench this scene instead of generated grids (then --counts does not apply).
    #[arg(long)]
    pub scene: Option<PathBuf>,
    /// A tensor field to bench (added to --scene if both are given).
    #[command(flatten)]
    pub field: FieldArgs,
    /// Output directory: summary.json, frames.csv, table.md, fps.svg (and compare.json,
    /// ab.json for the gate).
    #[arg(long, default_value = "bench-out")]
    pub out: PathBuf,
    /// Seed of the generated tensor grids.
    #[arg(long, default_value_t = runner::DEFAULT_SEED)]
    pub seed: u64,
    /// Slices per cell, run round-robin across methods.
    #[arg(long, default_value_t = runner::DEFAULT_ROUNDS)]
    pub rounds: u32,
    /// Hide the progress bar.
    #[arg(long)]
    pub quiet: bool,
    /// A fixed number of timed frames per cell (instead of --seconds) on a fixed camera
    /// path: frame k shows the scene turned by k/60 s of animation time. Needed for
    /// --compare, --ab and --count-instructions, whose counters must come from the same path.
    #[arg(long)]
    pub frames: Option<u32>,
    /// Also count each cell's CPU instructions per timed frame with Valgrind's callgrind
    /// (lavapipe, LP_NUM_THREADS=0, Mesa's shader cache off): an exact, load-independent
    /// work count, written as instructions_per_frame. Needs --frames.
    #[arg(long)]
    pub count_instructions: bool,
    /// Perf gate: compare with a stored summary.json; exit status 3 on a regression. With
    /// --ab, only its exact signals (counters, instructions) are compared.
    #[arg(long)]
    pub compare: Option<PathBuf>,
    /// Perf gate: A/B against another glyphmarch binary (e.g. the parent commit's build), run
    /// interleaved with this one, order reversed every round; exit status 3 on a regression.
    #[arg(long)]
    pub ab: Option<PathBuf>,
    #[command(flatten)]
    pub gate: GateArgs,
    /// With --compare: repeated runs of the current build; with --ab: rounds of A and B.
    #[arg(long, default_value_t = 5)]
    pub repeats: u32,
    #[command(flatten)]
    pub cull: CullArgs,
    /// Same as --cull none (kept for older scripts).
    #[arg(long, conflicts_with = "cull")]
    pub no_cull: bool,
    /// perspective (default: the scene camera's) or orthographic, for the generated grids
    /// and a --scene alike (README, "Camera convention").
    #[arg(long)]
    pub projection: Option<glyphmarch::scene::Projection>,
    /// Effects to draw each method with (ao, shadows, map=N, none; see `render`): given more
    /// than once, each setting gets its own cells in the same run (`--effects none --effects
    /// ao,shadows` times both, interleaved), named `METHOD@ao+shadows`. The maps are computed
    /// once per scene and resolution, before any frame is timed.
    #[arg(long, value_parser = parse_effects, action = clap::ArgAction::Append)]
    pub effects: Vec<glyphmarch::scene::effects::Effects>,
    /// The direction towards the light of the shadows, world X,Y,Z (see `render`).
    #[arg(long, value_parser = parse_light, allow_hyphen_values = true)]
    pub light: Option<glam::DVec3>,
    #[command(flatten)]
    pub reaches: ReachArgs,
    #[command(flatten)]
    pub device: DeviceArgs,
}

impl BenchArgs {
    /// The culling the cells run with (`--no-cull` is `--cull none`).
    pub fn culling(&self) -> Culling {
        if self.no_cull {
            Culling::None
        } else {
            self.cull.cull.0
        }
    }

    /// The `bench` arguments that reproduce this run's cells in a child process (another
    /// build for --ab, this one under callgrind), without --out and --quiet. Only options
    /// every glyphmarch bench has understood since the perf gate existed.
    pub fn child_args(&self) -> Result<Vec<String>, Error> {
        if self.field.given() {
            return Err(Error::Usage(
                "--ab and --count-instructions take the scene as --scene FILE (put the tensor \
                 field in the scene file)"
                    .into(),
            ));
        }
        let Some(frames) = self.frames else {
            return Err(Error::Usage(
                "--ab and --count-instructions need --frames N (a fixed camera path)".into(),
            ));
        };
        let mut a = vec![
            "--methods".to_string(),
            self.methods.clone(),
            "--frames".into(),
            frames.to_string(),
            "--warmup-frames".into(),
            self.warmup_frames.to_string(),
            "--size".into(),
            self.size.to_string(),
            "--rounds".into(),
            self.rounds.to_string(),
            "--seed".into(),
            self.seed.to_string(),
        ];
        match &self.scene {
            Some(p) => a.extend(["--scene".into(), p.display().to_string()]),
            None => a.extend([
                "--counts".into(),
                self.counts
                    .iter()
                    .map(|c| c.to_string())
                    .collect::<Vec<_>>()
                    .join(","),
            ]),
        }
        if self.no_cull {
            a.push("--no-cull".into());
        } else {
            a.extend(["--cull".into(), self.cull.cull.0.name().into()]);
        }
        if let Some(d) = &self.device.device {
            a.extend(["--device".into(), d.clone()]);
        }
        // Only when given: builds from before the orthographic camera do not know it.
        if let Some(p) = self.projection {
            a.extend(["--projection".into(), p.name().into()]);
        }
        // The same: builds from before the effects do not know these.
        if self.effects.iter().any(|e| e.any()) {
            for e in &self.effects {
                a.extend(["--effects".into(), e.to_string()]);
            }
        }
        if let Some(l) = self.light {
            a.extend(["--light".into(), format!("{},{},{}", l.x, l.y, l.z)]);
        }
        // Only when given, as the light.
        for (flag, v) in [
            ("--ao-reach", self.reaches.ao_reach),
            ("--shadow-reach", self.reaches.shadow_reach),
            ("--penumbra", self.reaches.penumbra),
        ] {
            if let Some(v) = v {
                a.extend([flag.into(), v.to_string()]);
            }
        }
        Ok(a)
    }
}

/// `glyphmarch compare`'s options.
#[derive(Args, Clone)]
pub struct CompareArgs {
    /// The reference summary.json.
    #[arg(long)]
    pub baseline: PathBuf,
    /// One or more summary.json of the build under test (repeated runs give the interval).
    #[arg(required = true)]
    pub current: Vec<PathBuf>,
    #[command(flatten)]
    pub gate: GateArgs,
    /// Write compare.json here.
    #[arg(long)]
    pub out: Option<PathBuf>,
}

/// `glyphmarch fit`'s options.
#[derive(Args, Clone)]
pub struct FitArgs {
    /// Diffusion-weighted image: 4-D NIfTI (.nii, .nii.gz), MRtrix (.mif, .mih) or NRRD
    /// (.nrrd, .nhdr).
    #[arg(long)]
    pub dwi: PathBuf,
    /// b-values, one per volume (FSL text). Without --bval/--bvec: the DWI's own table
    /// (MRtrix dw_scheme, NRRD DWMRI_ keys), else DWI.bval/DWI.bvec beside it (dcm2niix, BIDS).
    #[arg(long, requires = "bvec")]
    pub bval: Option<PathBuf>,
    /// b-vectors: 3 rows (FSL) or one row of 3 per volume; with --bval.
    #[arg(long, requires = "bval")]
    pub bvec: Option<PathBuf>,
    /// An MRtrix gradient file (-grad, .b: `x y z b` per volume, scanner coordinates) instead
    /// of --bval/--bvec.
    #[arg(long, conflicts_with_all = ["bval", "bvec"])]
    pub grad: Option<PathBuf>,
    /// Voxels where this 3-D image is zero are not fitted.
    #[arg(long)]
    pub mask: Option<PathBuf>,
    /// Noise standard deviation of the signal, in signal units (default: estimated from
    /// the fit residuals).
    #[arg(long, conflicts_with = "sigma_from_b0", allow_negative_numbers = true)]
    pub sigma: Option<f64>,
    /// Estimate σ from the spread of the b = 0 volumes (needs at least 2).
    #[arg(long)]
    pub sigma_from_b0: bool,
    /// Fraction of fitted directions the cone should hold.
    #[arg(long, default_value_t = 0.95, allow_negative_numbers = true)]
    pub confidence: f64,
    /// Prefix of the output files: PREFIX_{evals,evecs,fa,cone_deg}.nii.gz.
    #[arg(long)]
    pub out_prefix: PathBuf,
}

/// `accuracy --truth`.
#[derive(Clone, Copy, Debug, ValueEnum)]
pub enum TruthArg {
    /// f64 ray casting on the CPU.
    Cpu,
    /// The exact method (`analytic`) on the device.
    Analytic,
    /// cpu up to 5000 glyphs, analytic beyond.
    Auto,
}

impl From<TruthArg> for Truth {
    fn from(t: TruthArg) -> Truth {
        match t {
            TruthArg::Cpu => Truth::Cpu,
            TruthArg::Analytic => Truth::DeviceAnalytic,
            TruthArg::Auto => Truth::Auto,
        }
    }
}

/// `--cull`: the engine's culling modes, under the engine's own names.
#[derive(Clone, Copy, Debug)]
pub struct CullArg(pub Culling);

impl ValueEnum for CullArg {
    fn value_variants<'a>() -> &'a [Self] {
        &[
            CullArg(Culling::None),
            CullArg(Culling::Frustum),
            CullArg(Culling::Occlusion),
        ]
    }

    fn to_possible_value(&self) -> Option<PossibleValue> {
        Some(PossibleValue::new(self.0.name()))
    }
}

/// `view --present`: the engine's present modes, under the engine's own names.
#[derive(Clone, Copy, Debug)]
pub struct PresentArg(pub PresentMode);

/// Every present mode the engine knows, in its order.
static PRESENT_ARGS: [PresentArg; PresentMode::ALL.len()] = {
    let all = PresentMode::ALL;
    [
        PresentArg(all[0]),
        PresentArg(all[1]),
        PresentArg(all[2]),
        PresentArg(all[3]),
    ]
};

impl ValueEnum for PresentArg {
    fn value_variants<'a>() -> &'a [Self] {
        &PRESENT_ARGS
    }

    fn to_possible_value(&self) -> Option<PossibleValue> {
        Some(PossibleValue::new(self.0.name()))
    }
}

/// An image or window size, WxH on the command line.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Size(pub (u32, u32));

impl FromStr for Size {
    type Err = String;

    fn from_str(s: &str) -> Result<Self, String> {
        let (w, h) = s
            .split_once(['x', 'X'])
            .ok_or_else(|| format!("size {s:?}: expected WxH, e.g. 500x500"))?;
        let w: u32 = w
            .trim()
            .parse()
            .map_err(|_| format!("size {s:?}: bad width"))?;
        let h: u32 = h
            .trim()
            .parse()
            .map_err(|_| format!("size {s:?}: bad height"))?;
        if w == 0 || h == 0 {
            return Err(format!("size {s:?}: both sides must be at least 1"));
        }
        // The device's own limit (maxImageDimension2D, 16384 on lavapipe) is checked once it
        // is open; this bound only keeps absurd numbers from getting that far.
        if w > 65_536 || h > 65_536 {
            return Err(format!("size {s:?}: each side must be at most 65536"));
        }
        Ok(Size((w, h)))
    }
}

impl fmt::Display for Size {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let (w, h) = self.0;
        write!(f, "{w}x{h}")
    }
}

/// A perf-gate tolerance as a fraction; written `10%` or `0.1`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Tolerance(pub f64);

impl FromStr for Tolerance {
    type Err = String;

    fn from_str(s: &str) -> Result<Self, String> {
        parse_tolerance(s).map(Tolerance).map_err(|e| e.to_string())
    }
}

impl fmt::Display for Tolerance {
    /// As a percentage, the way the README and the help write the defaults.
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}%", self.0 * 100.0)
    }
}

fn parse_window(s: &str) -> Result<[f64; 2], String> {
    let bad = || format!("window {s:?}: expected LO:HI with LO < HI");
    let (lo, hi) = s.split_once(':').ok_or_else(bad)?;
    match (lo.trim().parse::<f64>(), hi.trim().parse::<f64>()) {
        (Ok(lo), Ok(hi)) if lo.is_finite() && hi.is_finite() && lo < hi => Ok([lo, hi]),
        _ => Err(bad()),
    }
}

fn parse_rgb(s: &str) -> Result<[f64; 3], String> {
    let v: Vec<f64> = s
        .split(',')
        .map(|x| x.trim().parse::<f64>())
        .collect::<Result<_, _>>()
        .map_err(|_| format!("colour {s:?}: expected R,G,B"))?;
    match v[..] {
        [r, g, b] => Ok([r, g, b]),
        _ => Err(format!("colour {s:?}: expected R,G,B")),
    }
}
