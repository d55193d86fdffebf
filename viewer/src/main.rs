//! `glyphmarch`: the command line. Argument parsing and calls into the engine, nothing else.
#![forbid(unsafe_code)]

use std::path::PathBuf;
use std::process::ExitCode;
use std::sync::Arc;

use clap::{Args, Parser, Subcommand};
use glyphmarch::accuracy::{self, AccuracyConfig, Truth};
use glyphmarch::bench::{self, BarProgress, BenchConfig};
use glyphmarch::render::Culling;
use glyphmarch::scene::field::{
    Extent, Frame, NegativePolicy, ScaleSpec, SliceSpec, TensorFieldSpec, TensorOrder,
};
use glyphmarch::scene::info::SceneInfo;
use glyphmarch::vk::surface::PresentMode;
use glyphmarch::{Context, ContextOptions, Error, Method, Renderer, Scene};

mod preset;
mod window;

#[derive(Parser)]
#[command(
    name = "glyphmarch",
    version,
    about = "Ray-marched SDF and polygon DTI glyphs on Vulkan"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Args, Clone)]
struct DeviceArgs {
    /// Pick the Vulkan device whose name contains this (case-insensitive).
    #[arg(long, global = true)]
    device: Option<String>,
    /// Enable VK_LAYER_KHRONOS_validation; validation errors make the command fail.
    /// Also on when GLYPHMARCH_VALIDATION=1.
    #[arg(long, global = true)]
    validation: bool,
}

/// A tensor field on the command line: the `tensor_field` scene entry as flags (README, "Real
/// tensor data"). Added to the scene file's glyphs when both are given.
#[derive(Args, Clone, Default)]
struct FieldArgs {
    /// Eigenvalues, (X, Y, Z, 3) NIfTI (DIPY/FURY layout); needs --evecs.
    #[arg(long, requires = "evecs", conflicts_with = "tensor")]
    evals: Option<PathBuf>,
    /// Eigenvectors in columns, (X, Y, Z, 3, 3) NIfTI; needs --evals.
    #[arg(long, requires = "evals")]
    evecs: Option<PathBuf>,
    /// Six-component tensor NIfTI, (X, Y, Z, 6) or (X, Y, Z, 1, 6).
    #[arg(long)]
    tensor: Option<PathBuf>,
    /// Component order of --tensor: dipy, fsl or mrtrix.
    #[arg(long)]
    order: Option<TensorOrder>,
    /// Skip voxels where this 3-D NIfTI is 0.
    #[arg(long)]
    mask: Option<PathBuf>,
    /// Skip voxels with FA below this.
    #[arg(long)]
    fa_threshold: Option<f64>,
    /// One plane of voxels, AXIS:INDEX (e.g. z:15).
    #[arg(long, conflicts_with = "extent")]
    slice: Option<SliceSpec>,
    /// A box of voxels, X0:X1,Y0:Y1,Z0:Z1 (inclusive indices).
    #[arg(long)]
    extent: Option<Extent>,
    /// Glyph size: max[:FACTOR] (default max:1, the largest eigenvalue fills the voxel) or
    /// absolute:FACTOR (semi-axis = FACTOR x eigenvalue).
    #[arg(long)]
    scale: Option<ScaleSpec>,
    /// Negative eigenvalues: skip, clamp, abs or highlight (default).
    #[arg(long)]
    negative: Option<NegativePolicy>,
    /// Voxels whose largest |eigenvalue| is at most this are background (default 1e-8).
    #[arg(long)]
    background_floor: Option<f64>,
    /// Draw voxels with FA below this as spheres (default 0.01; 0 turns it off).
    #[arg(long)]
    isotropic_fa: Option<f64>,
    /// Colour of those spheres, R,G,B in [0, 1] (default: the direction colour).
    #[arg(long, value_parser = parse_rgb)]
    isotropic_color: Option<[f64; 3]>,
    /// Eigenvectors in the voxel axes (voxel, DIPY/FSL; default) or world axes (world, MRtrix).
    #[arg(long)]
    frame: Option<Frame>,
    /// Raise every semi-axis to at least this fraction of the largest (FURY uses 0.05).
    #[arg(long)]
    min_ratio: Option<f64>,
    /// Cone half-angles (degrees) on the same grid, e.g. `glyphmarch fit`'s P_cone_deg.nii.gz:
    /// draws an uncertainty cone about e1 in every voxel with a defined angle.
    #[arg(long)]
    cones: Option<PathBuf>,
}

impl FieldArgs {
    /// The scene entry these flags describe; `None` without --evals/--tensor.
    fn spec(&self) -> Result<Option<TensorFieldSpec>, Error> {
        if self.evals.is_none() && self.tensor.is_none() {
            let a = self;
            let any = a.order.is_some()
                || a.mask.is_some()
                || a.fa_threshold.is_some()
                || a.slice.is_some()
                || a.extent.is_some()
                || a.scale.is_some()
                || a.negative.is_some()
                || a.background_floor.is_some()
                || a.isotropic_fa.is_some()
                || a.isotropic_color.is_some()
                || a.frame.is_some()
                || a.min_ratio.is_some()
                || a.cones.is_some();
            if any {
                return Err(Error::Usage(
                    "tensor-field options need --evals and --evecs, or --tensor".into(),
                ));
            }
            return Ok(None);
        }
        let d = TensorFieldSpec::default();
        Ok(Some(TensorFieldSpec {
            evals: self.evals.clone(),
            evecs: self.evecs.clone(),
            tensor: self.tensor.clone(),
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
            ..d
        }))
    }
}

/// `glyphmarch bench`'s options.
#[derive(Args, Clone)]
struct BenchArgs {
    /// Methods and settings, comma-separated (poly100, sdf, sdf:steps=32, analytic, boxes, …).
    #[arg(long, default_value = glyphmarch::bench::runner::DEFAULT_METHODS)]
    methods: String,
    /// Glyph counts of the generated, seeded tensor grid.
    #[arg(long, default_values_t = bench::runner::DEFAULT_COUNTS, value_delimiter = ',')]
    counts: Vec<usize>,
    /// Timed seconds per (method, count) cell; 60 is the paper's protocol.
    #[arg(long, default_value_t = bench::runner::DEFAULT_SECONDS)]
    seconds: f64,
    /// Frames drawn and dropped before each cell's timing starts.
    #[arg(long, default_value_t = bench::runner::DEFAULT_WARMUP_FRAMES)]
    warmup_frames: u32,
    /// Image size WxH (default: 500x500, the paper's).
    #[arg(long, value_parser = parse_size)]
    size: Option<(u32, u32)>,
    /// Bench this scene instead of generated grids (then --counts does not apply).
    #[arg(long)]
    scene: Option<PathBuf>,
    /// A tensor field to bench (added to --scene if both are given).
    #[command(flatten)]
    field: FieldArgs,
    /// Output directory: summary.json, frames.csv, table.md, fps.svg (and compare.json,
    /// ab.json for the gate).
    #[arg(long, default_value = "bench-out")]
    out: PathBuf,
    /// Seed of the generated tensor grids.
    #[arg(long, default_value_t = bench::runner::DEFAULT_SEED)]
    seed: u64,
    /// Slices per cell, run round-robin across methods.
    #[arg(long, default_value_t = bench::runner::DEFAULT_ROUNDS)]
    rounds: u32,
    /// Hide the progress bar.
    #[arg(long)]
    quiet: bool,
    /// A fixed number of timed frames per cell (instead of --seconds) on a fixed camera
    /// path: frame k shows the scene turned by k/60 s of animation time. Needed for
    /// --compare, --ab and --count-instructions, whose counters must come from the same path.
    #[arg(long)]
    frames: Option<u32>,
    /// Also count each cell's CPU instructions per timed frame with Valgrind's callgrind
    /// (lavapipe, LP_NUM_THREADS=0, Mesa's shader cache off): an exact, load-independent
    /// work count, written as instructions_per_frame. Needs --frames.
    #[arg(long)]
    count_instructions: bool,
    /// Perf gate: compare with a stored summary.json; exit status 3 on a regression. With
    /// --ab, only its exact signals (counters, instructions) are compared.
    #[arg(long)]
    compare: Option<PathBuf>,
    /// Perf gate: A/B against another glyphmarch binary (e.g. the parent commit's build), run
    /// interleaved with this one, order reversed every round; exit status 3 on a regression.
    #[arg(long)]
    ab: Option<PathBuf>,
    /// With --compare/--ab: how much slower (GPU ms p50) a cell may be, e.g. 10% or 0.1.
    #[arg(long, default_value = "10%")]
    tolerance: String,
    /// With --compare/--ab: how many more instructions per frame a cell may execute.
    #[arg(long, default_value = "1%")]
    instructions_tolerance: String,
    /// With --compare: repeated runs of the current build; with --ab: rounds of A and B.
    #[arg(long, default_value_t = 5)]
    repeats: u32,
    /// With --compare: divide every cell's GPU time by this method's at the same count,
    /// measured in the same run (cancels part of the machine's speed, not all of it).
    #[arg(long)]
    normalize_by: Option<String>,
    /// How glyphs are culled: none, frustum (bricks outside the view; default) or occlusion
    /// (GPU occlusion culling per glyph, two-phase, for the raster methods).
    #[arg(long, value_parser = parse_cull, default_value = "frustum")]
    cull: Culling,
    /// Same as --cull none (kept for older scripts).
    #[arg(long, conflicts_with = "cull")]
    no_cull: bool,
    #[command(flatten)]
    device: DeviceArgs,
}

impl BenchArgs {
    /// The `bench` arguments that reproduce this run's cells in a child process (another
    /// build for --ab, this one under callgrind), without --out and --quiet. Only options
    /// every glyphmarch bench has understood since the perf gate existed.
    fn child_args(&self) -> Result<Vec<String>, Error> {
        if self.field.evals.is_some() || self.field.tensor.is_some() {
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
            {
                let (w, h) = self.size.unwrap_or(bench::runner::DEFAULT_SIZE);
                format!("{w}x{h}")
            },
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
            a.extend(["--cull".into(), self.cull.name().into()]);
        }
        if let Some(d) = &self.device.device {
            a.extend(["--device".into(), d.clone()]);
        }
        Ok(a)
    }
}

/// The scene file, the command-line tensor field, or the field added to the file's glyphs.
fn load_scene(path: Option<&std::path::Path>, field: &FieldArgs) -> Result<Scene, Error> {
    let spec = field.spec()?;
    match (path, spec) {
        (Some(p), None) => Scene::load(p),
        (Some(p), Some(spec)) => {
            let mut scene = Scene::load(p)?;
            scene.add_tensor_field(&spec, std::path::Path::new(""), "command line")?;
            Ok(scene)
        }
        (None, Some(spec)) => Scene::from_tensor_field(&spec),
        (None, None) => Err(Error::Usage(
            "give a scene file, or a tensor field (--evals and --evecs, or --tensor)".into(),
        )),
    }
}

fn parse_cull(s: &str) -> Result<Culling, String> {
    Culling::parse(s).ok_or_else(|| format!("{s:?}: expected none, frustum or occlusion"))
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

#[derive(Subcommand)]
enum Command {
    /// Print what a scene draws as JSON: glyph count, skipped voxels by reason, FA/MD of the
    /// drawn tensor glyphs, world bounds, bytes per glyph.
    Info {
        /// The scene JSON (or give a tensor field with --evals/--evecs or --tensor).
        #[arg(required_unless_present_any = ["evals", "tensor"])]
        scene: Option<PathBuf>,
        #[command(flatten)]
        field: FieldArgs,
    },
    /// Render one frame of a scene to a PNG.
    Render {
        /// The scene JSON (or give a tensor field with --evals/--evecs or --tensor).
        #[arg(required_unless_present_any = ["evals", "tensor"])]
        scene: Option<PathBuf>,
        #[command(flatten)]
        field: FieldArgs,
        /// The PNG to write (8-bit RGBA, linear colour).
        #[arg(long)]
        out: PathBuf,
        /// The method and its settings (poly100, sdf, sdf:steps=32, analytic, splat, …).
        #[arg(long, default_value = "sdf")]
        method: String,
        /// Image size WxH (default: the scene's `size`, else 512x512).
        #[arg(long, value_parser = parse_size)]
        size: Option<(u32, u32)>,
        /// none, frustum (default) or occlusion (a single frame has no history: the late
        /// pass draws what the empty early pass could not hide).
        #[arg(long, value_parser = parse_cull, default_value = "frustum")]
        cull: Culling,
        #[command(flatten)]
        device: DeviceArgs,
    },
    /// Open a window on a scene. Mouse: left drag orbits, right/middle drag pans, wheel zooms.
    /// Keys: 1-5 method (poly100, poly200, poly724, sdf, analytic), c cones, r auto-rotation,
    /// s screenshot, Esc quits. The title shows FPS, GPU ms and the glyph count.
    View {
        /// The scene JSON (or give a tensor field with --evals/--evecs or --tensor, or a
        /// --preset).
        #[arg(required_unless_present_any = ["evals", "tensor", "preset"])]
        scene: Option<PathBuf>,
        #[command(flatten)]
        field: FieldArgs,
        /// A ready-made demo: brain-grid (184,000 tensor glyphs, a whole brain's voxel count)
        /// or roi (FURY's DTI ROI from $GLYPHMARCH_DATA/fury-dmri), drawn with splat, turning,
        /// in a 1024x768 window with mailbox presentation; --method, --present and --size
        /// given beside it win.
        #[arg(long, value_enum, conflicts_with_all = ["scene", "evals", "tensor"])]
        preset: Option<preset::ViewPreset>,
        /// The method drawn first (keys 1-5 switch), with its settings (default sdf).
        #[arg(long)]
        method: Option<String>,
        /// Initial window size WxH (default: the scene's `size`, else 512x512).
        #[arg(long, value_parser = parse_size)]
        size: Option<(u32, u32)>,
        /// fifo (vsync, the default), mailbox or immediate; unsupported modes fall back to fifo.
        #[arg(long)]
        present: Option<PresentMode>,
        /// none, frustum (default) or occlusion (GPU occlusion culling per glyph).
        #[arg(long, value_parser = parse_cull, default_value = "frustum")]
        cull: Culling,
        /// Run this many frames, then exit.
        #[arg(long, value_parser = clap::value_parser!(u64).range(1..))]
        frames: Option<u64>,
        /// With --frames: save the last frame here. Otherwise where `s` saves.
        #[arg(long)]
        screenshot: Option<PathBuf>,
        /// Start with the auto-rotation on.
        #[arg(long)]
        rotate: bool,
        /// Test aid: resize the window through a fixed sequence (incl. zero size) while running,
        /// N times over (`--script-resizes` alone: once).
        #[arg(long, hide = true, num_args = 0..=1, default_missing_value = "1", default_value = "0",
              value_parser = clap::value_parser!(u32).range(0..=10_000))]
        script_resizes: u32,
        /// Test aid: press these keys (comma-separated, e.g. 2,4,c,s), a few frames apart.
        #[arg(long, hide = true)]
        script_keys: Option<String>,
        #[command(flatten)]
        device: DeviceArgs,
    },
    /// What each method and setting costs and buys: its error against the exact image
    /// (coverage IoU, missing/extra pixels, depth and normal error) beside its GPU frame time;
    /// writes accuracy.json, accuracy.csv and pareto.svg.
    Accuracy {
        /// The scene JSON to measure on (docs/scenes/accuracy_grid.json is the README's).
        scene: PathBuf,
        /// Output directory for accuracy.json, accuracy.csv and pareto.svg.
        #[arg(long)]
        out: PathBuf,
        /// Methods and SDF settings (`sdf:steps=16:eps=1e-3`, …).
        #[arg(long, default_value = glyphmarch::accuracy::DEFAULT_METHODS)]
        methods: String,
        /// Image size WxH (default: the scene's `size`, else 512x512).
        #[arg(long, value_parser = parse_size)]
        size: Option<(u32, u32)>,
        /// Ground truth: `cpu` (f64 ray casting), `analytic` (the exact method on the
        /// device), or `auto` (cpu up to 5000 glyphs).
        #[arg(long, value_enum, default_value_t = TruthArg::Auto)]
        truth: TruthArg,
        /// Frames timed per method for gpu_ms_p50.
        #[arg(long, default_value_t = 20, value_parser = clap::value_parser!(u32).range(1..=100_000))]
        timing_frames: u32,
        #[command(flatten)]
        device: DeviceArgs,
    },
    /// The paper's experiment: frame rate per method and glyph count, the scene rotating, timed
    /// with GPU timestamps; with --compare / --ab, the perf gate (exit status 3 on a regression).
    Bench(Box<BenchArgs>),
    /// Compare stored bench summaries: CURRENT runs (one or more summary.json) against
    /// --baseline, with the perf gate's rules; exit status 3 on a regression.
    Compare {
        /// The reference summary.json.
        #[arg(long)]
        baseline: PathBuf,
        /// One or more summary.json of the build under test (repeated runs give the interval).
        #[arg(required = true)]
        current: Vec<PathBuf>,
        /// How much slower (GPU ms p50) a cell may be, e.g. 10% or 0.1.
        #[arg(long, default_value = "10%")]
        tolerance: String,
        /// How many more instructions per frame a cell may execute.
        #[arg(long, default_value = "1%")]
        instructions_tolerance: String,
        /// Divide every cell's GPU time by this method's at the same count, in the same run.
        #[arg(long)]
        normalize_by: Option<String>,
        /// Write compare.json here.
        #[arg(long)]
        out: Option<PathBuf>,
    },
    /// Fit diffusion tensors (two-pass WLS) and the uncertainty cone of e1 in every voxel;
    /// writes PREFIX_{evals,evecs,fa,cone_deg}.nii.gz and prints a JSON summary.
    Fit {
        /// Diffusion-weighted image: 4-D NIfTI (.nii or .nii.gz).
        #[arg(long)]
        dwi: PathBuf,
        /// b-values, one per volume (FSL text).
        #[arg(long)]
        bval: PathBuf,
        /// b-vectors: 3 rows (FSL) or one row of 3 per volume.
        #[arg(long)]
        bvec: PathBuf,
        /// Voxels where this 3-D image is zero are not fitted.
        #[arg(long)]
        mask: Option<PathBuf>,
        /// Noise standard deviation of the signal, in signal units (default: estimated from
        /// the fit residuals).
        #[arg(long, conflicts_with = "sigma_from_b0", allow_negative_numbers = true)]
        sigma: Option<f64>,
        /// Estimate σ from the spread of the b = 0 volumes (needs at least 2).
        #[arg(long)]
        sigma_from_b0: bool,
        /// Fraction of fitted directions the cone should hold.
        #[arg(long, default_value_t = 0.95, allow_negative_numbers = true)]
        confidence: f64,
        #[arg(long)]
        out_prefix: PathBuf,
    },
}

/// `accuracy --truth`.
#[derive(Clone, Copy, Debug, clap::ValueEnum)]
enum TruthArg {
    /// f64 ray casting on the CPU.
    Cpu,
    /// The exact method (`analytic`) on the device.
    Analytic,
    /// cpu up to 5000 glyphs, analytic beyond.
    Auto,
}

fn parse_size(s: &str) -> Result<(u32, u32), String> {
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
    // The device's own limit (maxImageDimension2D, 16384 on lavapipe) is checked once it is
    // open; this bound only keeps absurd numbers from getting that far.
    if w > 65_536 || h > 65_536 {
        return Err(format!("size {s:?}: each side must be at most 65536"));
    }
    Ok((w, h))
}

fn open(device: &DeviceArgs) -> Result<Arc<Context>, Error> {
    let validation = device.validation
        || std::env::var("GLYPHMARCH_VALIDATION").is_ok_and(|v| v == "1" || v == "true");
    let ctx = Context::new(&ContextOptions {
        device: device.device.clone(),
        validation,
        ..Default::default()
    })?;
    eprintln!("device: {}", ctx.info.summary());
    Ok(ctx)
}

/// Fails the command if the validation layer reported errors.
fn check_validation(ctx: &Context) -> Result<(), Error> {
    let errors = ctx.validation().errors();
    if errors > 0 {
        return Err(Error::Validation(errors));
    }
    Ok(())
}

fn run(cli: Cli) -> Result<(), Error> {
    match cli.command {
        Command::Info { scene, field } => {
            let scene = load_scene(scene.as_deref(), &field)?;
            println!("{}", SceneInfo::of(&scene).to_json());
            Ok(())
        }
        Command::Render {
            scene,
            field,
            out,
            method,
            size,
            cull,
            device,
        } => {
            let method: Method = method.parse()?;
            if let Some(dir) = out.parent().filter(|d| !d.as_os_str().is_empty()) {
                if !dir.is_dir() {
                    return Err(Error::input(dir, "output directory does not exist"));
                }
            }
            let scene = load_scene(scene.as_deref(), &field)?;
            let size = size
                .or(scene.size)
                .unwrap_or(glyphmarch::scene::DEFAULT_SIZE);
            let ctx = open(&device)?;
            let mut renderer = Renderer::new(&ctx, &scene, size)?;
            renderer.set_culling(cull)?;
            let image = renderer.render(method, &scene.camera_or_default())?;
            image.save_png(&out)?;
            eprintln!(
                "rendered {} ellipsoids and {} cones with {method} at {}x{} to {}",
                renderer.glyph_count(),
                renderer.cone_count(),
                size.0,
                size.1,
                out.display()
            );
            drop(renderer);
            check_validation(&ctx)
        }
        Command::View {
            scene,
            field,
            preset,
            method,
            size,
            present,
            cull,
            frames,
            screenshot,
            rotate,
            script_resizes,
            script_keys,
            device,
        } => {
            let method: Method = method
                .as_deref()
                .unwrap_or(preset.map_or("sdf", |p| p.method()))
                .parse()?;
            let present = present
                .or(preset.map(|p| p.present()))
                .unwrap_or(PresentMode::Fifo);
            let rotate = rotate || preset.is_some();
            if let Some(dir) = screenshot
                .as_ref()
                .and_then(|s| s.parent())
                .filter(|d| !d.as_os_str().is_empty())
            {
                if !dir.is_dir() {
                    return Err(Error::input(dir, "output directory does not exist"));
                }
            }
            let scene = match preset {
                Some(p) => p.scene()?,
                None => load_scene(scene.as_deref(), &field)?,
            };
            let size = size
                .or(scene.size)
                .or(preset.map(|p| p.size()))
                .unwrap_or(glyphmarch::scene::DEFAULT_SIZE);
            window::run(window::ViewOptions {
                scene,
                method,
                size,
                present,
                frames,
                screenshot,
                rotate,
                cull,
                script_resizes,
                script_keys,
                validation: device.validation
                    || std::env::var("GLYPHMARCH_VALIDATION")
                        .is_ok_and(|v| v == "1" || v == "true"),
                device: device.device,
            })
        }
        Command::Accuracy {
            scene,
            out,
            methods,
            size,
            truth,
            timing_frames,
            device,
        } => {
            let truth = match truth {
                TruthArg::Cpu => Truth::Cpu,
                TruthArg::Analytic => Truth::DeviceAnalytic,
                TruthArg::Auto => Truth::Auto,
            };
            let scene = Scene::load(&scene)?;
            let config = AccuracyConfig {
                methods: methods
                    .split(',')
                    .map(str::trim)
                    .filter(|m| !m.is_empty())
                    .map(|m| m.parse().map(|method| (m.to_string(), method)))
                    .collect::<Result<_, _>>()?,
                size: size
                    .or(scene.size)
                    .unwrap_or(glyphmarch::scene::DEFAULT_SIZE),
                truth,
                timing_frames,
            };
            let ctx = open(&device)?;
            let rows = accuracy::run(&ctx, &scene, &config)?;
            accuracy::report::write_all(&out, &rows)?;
            print!("{}", accuracy::report::markdown_table(&rows));
            eprintln!(
                "wrote {}/accuracy.json, accuracy.csv, pareto.svg",
                out.display()
            );
            check_validation(&ctx)
        }
        Command::Bench(args) => bench_command(&args),
        Command::Compare {
            baseline,
            current,
            tolerance,
            instructions_tolerance,
            normalize_by,
            out,
        } => {
            let options = bench::compare::GateOptions {
                tolerance: bench::compare::parse_tolerance(&tolerance)?,
                instructions_tolerance: bench::compare::parse_tolerance(&instructions_tolerance)?,
                normalize_by,
                ..Default::default()
            };
            let reference = [bench::compare::load_baseline(&baseline)?];
            let runs = current
                .iter()
                .map(|p| bench::compare::load_baseline(p))
                .collect::<Result<Vec<_>, _>>()?;
            let comparison = bench::compare::compare(&reference, &runs, &options)?;
            if let Some(dir) = &out {
                bench::report::write_comparison(dir, &comparison)?;
            }
            print!("{}", bench::compare::markdown(&comparison));
            gate_verdict(&comparison, out.as_deref())
        }
        Command::Fit {
            dwi,
            bval,
            bvec,
            mask,
            sigma,
            sigma_from_b0,
            confidence,
            out_prefix,
        } => {
            use glyphmarch::fit::{self, FitOptions, Sigma};
            let sigma = match (sigma, sigma_from_b0) {
                (Some(s), _) => Sigma::Given(s),
                (None, true) => Sigma::FromB0,
                (None, false) => Sigma::FromResiduals,
            };
            let summary = fit::run(&FitOptions {
                dwi,
                bval,
                bvec,
                mask,
                sigma,
                confidence,
                out_prefix,
            })?;
            println!("{}", summary.to_json());
            Ok(())
        }
    }
}

/// Exit status 3 (through Error::Regression) when a comparison found regressions.
fn gate_verdict(
    c: &bench::compare::Comparison,
    out: Option<&std::path::Path>,
) -> Result<(), Error> {
    if c.regressions > 0 {
        return Err(Error::Regression(format!(
            "{} cell(s) regressed ({}){}",
            c.regressions,
            c.kind,
            out.map(|d| format!(", see {}", d.display()))
                .unwrap_or_default()
        )));
    }
    Ok(())
}

fn bench_command(a: &BenchArgs) -> Result<(), Error> {
    let name = match (&a.scene, &a.field.evals, &a.field.tensor) {
        (Some(p), _, _) | (None, Some(p), _) | (None, None, Some(p)) => {
            Some(p.display().to_string())
        }
        (None, None, None) => None,
    };
    let scene = match name {
        Some(name) => Some((name, load_scene(a.scene.as_deref(), &a.field)?)),
        None => None,
    };
    let config = BenchConfig {
        methods: Method::parse_list(&a.methods)?,
        counts: a.counts.clone(),
        seconds: a.seconds,
        warmup_frames: a.warmup_frames,
        size: a.size.unwrap_or(bench::runner::DEFAULT_SIZE),
        scene,
        seed: a.seed,
        rounds: a.rounds,
        progress: !a.quiet,
        frames_per_cell: a.frames,
        cull: if a.no_cull { Culling::None } else { a.cull },
        ..Default::default()
    };
    // Every number in range before a device is opened or anything allocated.
    config.validate()?;
    if a.repeats == 0 {
        return Err(Error::Usage("--repeats must be at least 1".into()));
    }
    let options = bench::compare::GateOptions {
        tolerance: bench::compare::parse_tolerance(&a.tolerance)?,
        instructions_tolerance: bench::compare::parse_tolerance(&a.instructions_tolerance)?,
        normalize_by: a.normalize_by.clone(),
        ..Default::default()
    };
    let child_args = if a.count_instructions || a.ab.is_some() {
        Some(a.child_args()?)
    } else {
        None
    };
    let baseline = a
        .compare
        .as_deref()
        .map(bench::compare::load_baseline)
        .transpose()?;
    let this =
        std::env::current_exe().map_err(|e| Error::Environment(format!("current_exe: {e}")))?;

    if let (Some(other), Some(args)) = (&a.ab, &child_args) {
        // A/B: both builds run as children, interleaved; this process only orchestrates.
        let plan = bench::ab::AbPlan {
            other: other.clone(),
            this: this.clone(),
            args: args.clone(),
            rounds: a.repeats,
            dir: a.out.join("ab"),
            count_instructions: a.count_instructions,
        };
        let quiet = a.quiet;
        let runs = bench::ab::run(&plan, &mut |line| {
            if !quiet {
                eprintln!("{line}");
            }
        })?;
        let ab = bench::ab::gate(&runs, &options)?;
        std::fs::create_dir_all(&a.out).map_err(|e| Error::io(&a.out, e))?;
        // The usual files describe this build's first round; its frames are the child's.
        bench::report::write_all(&a.out, &runs.b[0], &[])?;
        let frames_csv = plan.dir.join("b-0").join("frames.csv");
        std::fs::copy(&frames_csv, a.out.join("frames.csv"))
            .map_err(|e| Error::io(&frames_csv, e))?;
        bench::report::write_named_comparison(&a.out, "ab.json", &ab)?;
        print!("{}", bench::compare::markdown(&ab));
        let mut regressions = ab.regressions;
        if let Some(baseline) = &baseline {
            let stored = bench::compare::compare(
                std::slice::from_ref(baseline),
                &runs.b,
                &bench::compare::GateOptions {
                    timing: false,
                    ..options.clone()
                },
            )?;
            bench::report::write_comparison(&a.out, &stored)?;
            print!("\n{}", bench::compare::markdown(&stored));
            regressions += stored.regressions;
        }
        if regressions > 0 {
            return Err(Error::Regression(format!(
                "{regressions} regression(s) (see {}/ab.json{})",
                a.out.display(),
                if baseline.is_some() {
                    ", compare.json"
                } else {
                    ""
                }
            )));
        }
        return Ok(());
    }

    let ctx = open(&a.device)?;
    let mut progress = BarProgress::new(config.progress);
    let repeats = if baseline.is_some() { a.repeats } else { 1 };
    let (mut runs, frames) = bench::compare::run_repeats(
        &ctx,
        &config,
        repeats,
        options.normalize_by.as_deref(),
        &mut progress,
    )?;
    if let Some(args) = &child_args {
        let dir = a.out.join("callgrind");
        let mut child = vec!["bench".to_string()];
        child.extend(args.iter().cloned());
        child.extend([
            "--out".into(),
            dir.join("run").display().to_string(),
            "--quiet".into(),
        ]);
        if !a.quiet {
            eprintln!(
                "counting instructions per frame under callgrind (slow: ~50× the frame time)"
            );
        }
        let counted = bench::instructions::count(&this, &child, &dir)?;
        let env = bench::instructions::CountEnvironment::current(&ctx.info.driver, &ctx.info.name);
        bench::instructions::attach(&mut runs[0], &counted, env);
    }
    bench::report::write_all(&a.out, &runs[0], &frames)?;
    let Some(baseline) = baseline else {
        print!("{}", bench::report::markdown_table(&runs[0]));
        eprintln!(
            "wrote {}/summary.json, frames.csv, table.md, fps.svg",
            a.out.display()
        );
        return check_validation(&ctx);
    };
    let comparison = bench::compare::compare(std::slice::from_ref(&baseline), &runs, &options)?;
    bench::report::write_comparison(&a.out, &comparison)?;
    print!("{}", bench::compare::markdown(&comparison));
    check_validation(&ctx)?;
    gate_verdict(&comparison, Some(&a.out))
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    match run(cli) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::from(e.exit_code())
        }
    }
}
