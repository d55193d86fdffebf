//! The paper's experiment: a scene rotating continuously, frame rate per method and glyph
//! count, timed with GPU timestamps and counted with pipeline statistics.

use crate::scene::effects::{EffectReaches, Effects};
use std::sync::Arc;
use std::time::Instant;

use glam::DVec3;
use serde::{Deserialize, Serialize};

use super::stats::{summarize, Summary};
use crate::error::{Error, Result};
use crate::render::{coverage_edge_pass, Culling, Method, Proxy, Renderer};
use crate::scene::{
    Camera, Projection, Scene, TensorGrid, ELLIPSOID_INSTANCE_BYTES, MAX_GENERATED_GLYPHS,
};
use crate::vk::frame::{FinishedFrame, FrameRing};
use crate::vk::{Context, DeviceInfo};

/// The paper's methods (polygons of 100, 200 and 724 vertices, the SDF in box proxies), the SDF
/// and the exact test in tight quads, then the compute visibility path, exact and with the
/// paper's march.
pub const DEFAULT_METHODS: &str =
    "poly100,poly200,poly724,sdf:proxy=box,sdf,analytic,splat,splat:march=sdf";

/// What a bench run measures and how (README, "bench options"); checked by
/// [`BenchConfig::validate`].
#[derive(Debug, Clone)]
pub struct BenchConfig {
    /// The methods, one cell per method and glyph count, in this order.
    pub methods: Vec<Method>,
    /// Glyph counts of the seeded `tensor_grid` (ignored when `scene` is given).
    pub counts: Vec<usize>,
    /// Timed seconds per (method, count) cell.
    pub seconds: f64,
    /// Frames rendered and dropped before each cell's timing starts (stopped early once they
    /// take longer than one slice, except in `frames_per_cell` runs).
    pub warmup_frames: u32,
    /// Image size in pixels (width, height).
    pub size: (u32, u32),
    /// A user scene (label, scene) instead of the generated grids.
    pub scene: Option<(String, Scene)>,
    /// Seed of the generated grids' glyphs (the same seed, the same scenes).
    pub seed: u64,
    /// Each cell's time is split into this many slices, run round-robin across the methods,
    /// so slow drift of a noisy machine spreads evenly over them.
    pub rounds: u32,
    /// Seconds of animation time per full turn of the scene.
    pub rotation_period_s: f64,
    /// Frames recorded ahead of the device, 1..=16 (1 when counting instructions).
    pub frames_in_flight: usize,
    /// Show a progress bar (the CLI's; the runner itself reports to any [`Progress`]).
    pub progress: bool,
    /// A fixed number of timed frames per cell instead of `seconds`, with animation time
    /// advancing 1/60 s per frame: the camera path, and so the pipeline-statistics counters,
    /// are then identical on every run (what the perf gate compares exactly).
    pub frames_per_cell: Option<u32>,
    /// How glyphs are culled (frustum culling of bricks by default; none to measure what it
    /// saves; occlusion for GPU occlusion culling per glyph).
    pub cull: Culling,
    /// The generated grids' projection (`None`: perspective); a user scene keeps its own
    /// camera's (the command line sets it on the scene).
    pub projection: Option<Projection>,
    /// The effect settings each method is drawn with, one cell each (README, "Effects";
    /// empty: none only, today's cells).
    pub effects: Vec<Effects>,
    /// The generated grids' light for the effects (`None`: the default; a user scene keeps
    /// its own, which the command line sets).
    pub light: Option<DVec3>,
    /// The generated grids' effect reaches and penumbra (a user scene keeps its own, which
    /// the command line sets).
    pub reaches: EffectReaches,
}

/// Defaults of the bench, the one place they are written (the CLI takes them from here).
pub const DEFAULT_COUNTS: [usize; 4] = [100, 1000, 10_000, 100_000];
/// The paper's protocol: 60 s per cell.
pub const DEFAULT_SECONDS: f64 = 60.0;
/// Default `warmup_frames`.
pub const DEFAULT_WARMUP_FRAMES: u32 = 10;
/// The paper's image size.
pub const DEFAULT_SIZE: (u32, u32) = (500, 500);
/// Default `seed`.
pub const DEFAULT_SEED: u64 = 7;
/// Default `rounds`: slices per cell.
pub const DEFAULT_ROUNDS: u32 = 3;

impl Default for BenchConfig {
    fn default() -> Self {
        BenchConfig {
            methods: Method::parse_list(DEFAULT_METHODS).unwrap_or_default(),
            counts: DEFAULT_COUNTS.to_vec(),
            seconds: DEFAULT_SECONDS,
            warmup_frames: DEFAULT_WARMUP_FRAMES,
            size: DEFAULT_SIZE,
            scene: None,
            seed: DEFAULT_SEED,
            rounds: DEFAULT_ROUNDS,
            rotation_period_s: 10.0,
            frames_in_flight: 2,
            progress: true,
            frames_per_cell: None,
            cull: Culling::Frustum,
            projection: None,
            effects: Vec::new(),
            light: None,
            reaches: EffectReaches::default(),
        }
    }
}

/// Largest `frames_per_cell` (`--frames`): far beyond any useful run, small enough that the
/// per-frame samples (~100 bytes each) stay bounded.
pub const MAX_FRAMES_PER_CELL: u32 = 10_000_000;
/// Largest `warmup_frames`.
pub const MAX_WARMUP_FRAMES: u32 = 1_000_000;
/// Largest `rounds` (slices per cell).
pub const MAX_ROUNDS: u32 = 10_000;
/// Longest `seconds` per cell: a day.
pub const MAX_SECONDS_PER_CELL: f64 = 86_400.0;

impl BenchConfig {
    /// The effect settings each method runs with: `effects`, or none alone.
    pub fn effect_settings(&self) -> Vec<Effects> {
        match self.effects.is_empty() {
            true => vec![Effects::NONE],
            false => self.effects.clone(),
        }
    }

    /// Checks every number against its documented range (README, "bench options") before
    /// anything is allocated; an error names the option (exit status 2).
    pub fn validate(&self) -> Result<()> {
        let bad = |m: String| Err(Error::Usage(format!("bench: {m}")));
        if self.methods.is_empty() {
            return bad("no methods given".into());
        }
        if !(self.seconds.is_finite() && self.seconds > 0.0 && self.seconds <= MAX_SECONDS_PER_CELL)
        {
            return bad(format!(
                "--seconds must be in (0, {MAX_SECONDS_PER_CELL}], got {}",
                self.seconds
            ));
        }
        if self.scene.is_none() {
            if self.counts.is_empty() {
                return bad("--counts is empty".into());
            }
            if let Some(&n) = self
                .counts
                .iter()
                .find(|&&n| n == 0 || n > MAX_GENERATED_GLYPHS)
            {
                return bad(format!(
                    "--counts {n}: each count must be in 1..={MAX_GENERATED_GLYPHS} (the \
                     scene limit on generated glyphs)"
                ));
            }
        }
        if !(1..=MAX_ROUNDS).contains(&self.rounds) {
            return bad(format!(
                "--rounds must be in 1..={MAX_ROUNDS}, got {}",
                self.rounds
            ));
        }
        if self.warmup_frames > MAX_WARMUP_FRAMES {
            return bad(format!(
                "--warmup-frames must be at most {MAX_WARMUP_FRAMES}, got {}",
                self.warmup_frames
            ));
        }
        if let Some(f) = self.frames_per_cell {
            if !(1..=MAX_FRAMES_PER_CELL).contains(&f) {
                return bad(format!(
                    "--frames must be in 1..={MAX_FRAMES_PER_CELL}, got {f}"
                ));
            }
        }
        if !(self.rotation_period_s.is_finite() && self.rotation_period_s > 0.0) {
            return bad(format!(
                "the rotation period must be > 0 s, got {}",
                self.rotation_period_s
            ));
        }
        if !(1..=16).contains(&self.frames_in_flight) {
            return bad(format!(
                "frames in flight must be in 1..=16, got {}",
                self.frames_in_flight
            ));
        }
        Ok(())
    }
}

/// One frame as measured.
#[derive(Debug, Clone, Serialize)]
pub struct FrameSample {
    /// Method name as on the command line.
    pub method: String,
    /// Glyph count of the cell.
    pub count: usize,
    /// Index among the cell's timed frames, from 0, over all its slices.
    pub frame: u64,
    /// CPU frame period: time between the starts of consecutive frames; NaN (an empty CSV
    /// field) for the first frames_in_flight − 1 frames of a slice, which start on an idle ring.
    pub cpu_ms: f64,
    /// GPU time between the frame's first and last timestamp, ms; `None` without timestamps.
    pub gpu_ms: Option<f64>,
    /// Fragment shader invocations (pipeline statistics); `None` without them.
    pub fragments: Option<u64>,
    /// Vertex shader invocations (pipeline statistics).
    pub vertices: Option<u64>,
    /// Primitives that reached clipping (pipeline statistics).
    pub clipping_primitives: Option<u64>,
}

/// One (method, count) cell of a run, summarised over its timed frames.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct CellResult {
    /// Method name as on the command line; with effects, `@` and them (`sdf@ao+shadows`).
    pub method: String,
    /// The effects it was drawn with, as `--effects` names them ("none" in summaries
    /// written before effects existed).
    #[serde(default = "no_effects")]
    pub effects: String,
    /// Glyph count.
    pub count: usize,
    /// Timed frames.
    pub frames: usize,
    /// Timed wall-clock seconds over all slices.
    pub seconds: f64,
    /// `frames / seconds` (0 when nothing was timed).
    pub fps: f64,
    /// CPU frame period, ms.
    pub cpu_ms: Option<Summary>,
    /// GPU frame time, ms; `None` without timestamps.
    pub gpu_ms: Option<Summary>,
    /// Mean fragment shader invocations per frame; `None` unless every frame has them.
    pub fragments_per_frame: Option<f64>,
    /// Mean vertex shader invocations per frame.
    pub vertices_per_frame: Option<f64>,
    /// Mean primitives reaching clipping per frame.
    pub clipping_primitives_per_frame: Option<f64>,
    /// GPU bytes per glyph: the instance record.
    pub bytes_per_glyph: usize,
    /// GPU bytes shared by all glyphs of the method (sphere mesh, box indices).
    pub shared_bytes: usize,
    /// CPU instructions per timed frame on lavapipe, counted by callgrind
    /// (`bench --count-instructions`; see `bench::instructions`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub instructions_per_frame: Option<f64>,
    /// Pixels the glyphs cover at the camera path's first view (one frame read back).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub covered_px: Option<u64>,
}

/// A whole run as summary.json holds it: device, settings, machine state and the cells.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct BenchSummary {
    /// `glyphmarch` and its version.
    pub tool: String,
    /// The Vulkan device and driver.
    pub device: DeviceInfo,
    /// Image size in pixels (width, height).
    pub size: [u32; 2],
    /// LP_NUM_THREADS (lavapipe's rasterizer threads) when set.
    pub threads: Option<u32>,
    /// Logical CPUs available to the process.
    pub cpus: usize,
    /// One-minute load average when the run ended (Linux); a busy machine shows here.
    pub load_avg_1m: Option<f64>,
    /// Frames in flight the run used.
    pub frames_in_flight: usize,
    /// Timed seconds per cell asked for.
    pub seconds_per_cell: f64,
    /// Warm-up frames per cell asked for.
    pub warmup_frames: u32,
    /// Slices per cell.
    pub rounds: u32,
    /// Seconds of animation time per full turn of the scene.
    pub rotation_period_s: f64,
    /// Timed frames per cell when the run used a fixed camera path (`--frames`).
    #[serde(default)]
    pub frames_per_cell: Option<u32>,
    /// Whether glyph bricks outside the view frustum were culled (`cull` is not "none").
    #[serde(default = "yes")]
    pub culling: bool,
    /// How glyphs were culled: "none", "frustum" or "occlusion".
    #[serde(default = "frustum")]
    pub cull: String,
    /// The camera's projection: "perspective" or "orthographic" (absent from summaries
    /// written before the orthographic camera: perspective).
    #[serde(default = "perspective")]
    pub projection: String,
    /// The effect settings of the run, as `--effects` names them, `; ` between settings
    /// ("none" in summaries written before effects existed).
    #[serde(default = "no_effects")]
    pub effects: String,
    /// With ambient occlusion or shadows in the run: the reaches (units ℓ) and the penumbra
    /// the maps were built with; absent otherwise and in files written before they were
    /// options (then the defaults 1, 4, 8).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub effect_reaches: Option<EffectReaches>,
    /// With ambient occlusion or shadows in the run and a light asked for (`--light`, the
    /// scene's `light`): its unit world direction; absent: each scene's default light.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub light: Option<[f64; 3]>,
    /// The user scene's label, or the generated grid's description.
    pub scene: String,
    /// One per (count, method), counts outer, methods in the given order.
    pub cells: Vec<CellResult>,
    /// The build that ran (`git rev-parse HEAD` when it was compiled, else "unknown").
    #[serde(default)]
    pub build: Option<BuildInfo>,
    /// What the cells' `instructions_per_frame` depend on, when they were counted.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub instructions_environment: Option<super::instructions::CountEnvironment>,
    /// The machine the run happened on (CPU, OS, kernel); absent in files written before it.
    #[serde(default)]
    pub machine: Option<super::machine::Machine>,
    /// When the run ended, ISO 8601 UTC.
    #[serde(default)]
    pub date: Option<String>,
}

/// Which build produced a result.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct BuildInfo {
    /// `git rev-parse HEAD` at compile time, or "unknown".
    pub commit: String,
    /// `release` or `debug`.
    pub profile: String,
}

impl BuildInfo {
    /// This build.
    pub fn current() -> Self {
        BuildInfo {
            commit: env!("GLYPHMARCH_COMMIT").to_string(),
            profile: if cfg!(debug_assertions) {
                "debug"
            } else {
                "release"
            }
            .to_string(),
        }
    }
}

/// Reports progress; the runner calls it after every frame.
pub trait Progress {
    /// Called once before the first frame, with the timed seconds planned for the whole run.
    fn start(&mut self, total_seconds: f64);
    /// `seconds` more of the plan are done (0 after a frame, one slice after a slice);
    /// `message` names the cell.
    fn advance(&mut self, seconds: f64, message: &str);
    /// Called once after the last cell.
    fn finish(&mut self);
    /// A cell's measurement is complete; `line` says what it measured (for a log, one line a
    /// cell, where no bar is drawn).
    fn cell_done(&mut self, _line: &str) {}
}

/// One (method, count) cell while it is measured: its samples so far, over all its slices.
struct Cell {
    method: Method,
    /// The effects it is drawn with.
    effects: Effects,
    count: usize,
    samples: Vec<FrameSample>,
    /// Timed wall-clock seconds so far.
    seconds: f64,
    /// Animation time reached so far (the rotation continues across slices).
    anim_time: f64,
    warmed_up: bool,
}

impl Cell {
    /// Its name in the result files: the method's, and `@` with the effects when it has
    /// any (`sdf@ao+shadows`), so cells of one method with and without them stay apart.
    fn label(&self) -> String {
        cell_label(self.method, self.effects)
    }

    /// Appends one slice's frames, `(frame id, CPU period in ms)` in submission order, as
    /// samples with the GPU measurement of the finished frame of the same id (empty when the
    /// ring returned none for it).
    fn add_samples(&mut self, pending: Vec<(u64, f64)>, finished: &[FinishedFrame]) {
        for (id, cpu_ms) in pending {
            let m = finished
                .iter()
                .find(|f| f.id == id)
                .map(|f| f.measurement)
                .unwrap_or_default();
            self.samples.push(FrameSample {
                method: self.label(),
                count: self.count,
                frame: self.samples.len() as u64,
                cpu_ms,
                gpu_ms: m.gpu_ms,
                fragments: m.fragment_invocations,
                vertices: m.vertex_invocations,
                clipping_primitives: m.clipping_primitives,
            });
        }
    }
}

/// The path the camera follows: the scene's camera orbiting its bounding sphere's centre about
/// the camera's up axis, one full turn per `period_s` seconds of animation time.
struct CameraPath {
    base: Camera,
    pivot: DVec3,
    up: DVec3,
    period_s: f64,
}

impl CameraPath {
    fn new(scene: &Scene, period_s: f64) -> Self {
        let base = scene.camera_or_default();
        let (pivot, _) = scene.bounding_sphere();
        let (_, _, up) = base.basis();
        CameraPath {
            base,
            pivot,
            up,
            period_s,
        }
    }

    /// The camera at animation time `t` (seconds).
    fn at(&self, t: f64) -> Camera {
        self.base.orbit(
            self.pivot,
            self.up,
            std::f64::consts::TAU * t / self.period_s,
        )
    }

    /// The path's first view, where each method's coverage is read back.
    fn first_view(&self) -> Camera {
        self.base.orbit(self.pivot, self.up, 0.0)
    }
}

/// What all cells of a run share: the settings, the frame ring, the callgrind slice log and
/// the progress reporter.
struct Bench<'a> {
    config: &'a BenchConfig,
    /// Slices per cell (`config.rounds`, at least 1).
    rounds: u32,
    /// Timed seconds per slice (`config.seconds / rounds`).
    slice: f64,
    ring: FrameRing,
    slice_log: super::instructions::SliceLog,
    progress: &'a mut dyn Progress,
}

impl Bench<'_> {
    /// Measures every method at one glyph count: one renderer for `scene` with every method
    /// prepared, `rounds` rounds of one slice per method, then one coverage frame per method.
    /// Returns the cells' results and their frame samples.
    fn measure_count(
        &mut self,
        ctx: &Arc<Context>,
        scene: &Scene,
        count: usize,
    ) -> Result<(Vec<CellResult>, Vec<FrameSample>)> {
        let config = self.config;
        let mut renderer = Renderer::new(ctx, scene, config.size)?;
        renderer.set_culling(config.cull)?;
        let settings = config.effect_settings();
        // The maps are made once per scene and resolution, before any frame is timed.
        for &effects in &settings {
            renderer.set_effects(scene, effects)?;
            for m in &config.methods {
                renderer.prepare(*m)?;
            }
        }
        let path = CameraPath::new(scene, config.rotation_period_s);
        let mut cells: Vec<Cell> = config
            .methods
            .iter()
            .flat_map(|&method| settings.iter().map(move |&effects| (method, effects)))
            .map(|(method, effects)| Cell {
                method,
                effects,
                count,
                samples: Vec::new(),
                seconds: 0.0,
                anim_time: 0.0,
                warmed_up: false,
            })
            .collect();
        for round in 0..self.rounds as usize {
            // Rotate the order each round so no method always runs first or last.
            for k in 0..cells.len() {
                let index = (k + round) % cells.len();
                let cell = &mut cells[index];
                // Cheap once the maps exist: it selects the pipelines that read them.
                renderer.set_effects(scene, cell.effects)?;
                if !cell.warmed_up {
                    self.warm_up(&renderer, cell, &path)?;
                }
                self.time_slice(&renderer, cell, &path, round)?;
            }
        }
        // One more frame per method at the path's first view, read back: the pixels the
        // glyphs cover (what `fragments_per_frame`, the shaded invocations, is spent on).
        let first_view = path.first_view();
        let mut results = Vec::with_capacity(cells.len());
        let mut samples = Vec::new();
        for cell in cells {
            let map_resolution = renderer.map_resolution(cell.effects);
            let mut result = summarize_cell(&cell, config.size, map_resolution);
            self.progress.cell_done(&format!(
                "{} × {}: {} frames, {:.1} FPS, GPU ms p50 {}",
                result.method,
                result.count,
                result.frames,
                result.fps,
                result
                    .gpu_ms
                    .map_or("–".to_string(), |g| format!("{:.2}", g.p50))
            ));
            renderer.set_effects(scene, cell.effects)?;
            let image = renderer.render(cell.method, &first_view)?;
            result.covered_px = Some(image.depth.iter().filter(|&&d| d > 0.0).count() as u64);
            results.push(result);
            samples.extend(cell.samples);
        }
        Ok((results, samples))
    }

    /// Renders the cell's untimed warm-up frames at the path's start and waits for them: up to
    /// `--warmup-frames`, but no longer than one slice (on a CPU driver a 100,000-glyph
    /// poly724 frame takes seconds) unless the run has a fixed frame count.
    fn warm_up(&mut self, renderer: &Renderer, cell: &mut Cell, path: &CameraPath) -> Result<()> {
        let warm = Instant::now();
        for _ in 0..self.config.warmup_frames {
            let (mut rec, _) = self.ring.begin()?;
            renderer.record(&mut rec.encoder(), cell.method, &path.at(0.0));
            rec.submit()?;
            if self.config.frames_per_cell.is_none() && warm.elapsed().as_secs_f64() > self.slice {
                break;
            }
        }
        self.ring.drain()?;
        cell.warmed_up = true;
        Ok(())
    }

    /// With a fixed frame count, slice `round`'s share of it (the last slice takes the
    /// remainder); `None` for timed slices.
    fn frame_quota(&self, round: usize) -> Option<u32> {
        let rounds = self.rounds;
        self.config.frames_per_cell.map(|n| {
            let per = n / rounds;
            if round as u32 == rounds - 1 {
                n - per * (rounds - 1)
            } else {
                per
            }
        })
    }

    /// One timed slice of a cell: frames until the slice's seconds (or its share of the fixed
    /// frame count) are used, each frame's CPU period measured from frame start to frame start
    /// and its GPU measurement collected once the device has finished it. The animation time
    /// continues from where the cell's previous slice stopped.
    fn time_slice(
        &mut self,
        renderer: &Renderer,
        cell: &mut Cell,
        path: &CameraPath,
        round: usize,
    ) -> Result<()> {
        let label = format!("{} × {}", cell.label(), cell.count);
        let start = Instant::now();
        let mut last = start;
        let mut pending: Vec<(u64, f64)> = Vec::new();
        let mut finished = Vec::new();
        let anim0 = cell.anim_time;
        // Under callgrind (bench --count-instructions) the counters are zeroed here
        // and dumped once this slice's frames are done: only the frames count.
        super::instructions::zero_marker();
        let quota = self.frame_quota(round);
        loop {
            let elapsed = start.elapsed().as_secs_f64();
            let done_slice = match quota {
                Some(q) => pending.len() >= q.max(1) as usize,
                None => elapsed >= self.slice && !pending.is_empty(),
            };
            if done_slice {
                break;
            }
            let (mut rec, done) = self.ring.begin()?;
            let now = Instant::now();
            if let Some(&mut (_, ref mut cpu)) = pending.last_mut() {
                *cpu = (now - last).as_secs_f64() * 1e3;
            }
            last = now;
            finished.extend(done);
            let t = match quota {
                Some(_) => (cell.samples.len() + pending.len()) as f64 / 60.0,
                None => anim0 + (now - start).as_secs_f64(),
            };
            renderer.record(&mut rec.encoder(), cell.method, &path.at(t));
            let id = rec.submit()?;
            pending.push((id, f64::NAN));
            self.progress.advance(0.0, &label);
        }
        finished.extend(self.ring.drain()?);
        let wall = start.elapsed().as_secs_f64();
        super::instructions::dump_marker();
        if self.slice_log.active() {
            self.slice_log
                .record(&cell.label(), cell.count, pending.len())?;
        }
        // The last frame's period ends when the device has finished it.
        if let Some(&mut (_, ref mut cpu)) = pending.last_mut() {
            *cpu = last.elapsed().as_secs_f64() * 1e3;
        }
        // A slice starts with every slot idle (the previous slice was drained), so the first
        // frames_in_flight − 1 frames begin without waiting for the device: their periods are
        // recording time alone (0.02–0.35 ms on lavapipe), not frame periods. They are left out
        // of cpu_ms (their GPU times count).
        let ramp = self.ring.frames_in_flight().saturating_sub(1);
        if pending.len() > ramp {
            for (_, cpu) in pending.iter_mut().take(ramp) {
                *cpu = f64::NAN;
            }
        }
        cell.anim_time = anim0 + wall;
        cell.seconds += wall;
        self.progress.advance(self.slice, &label);
        cell.add_samples(pending, &finished);
        Ok(())
    }
}

/// Runs the bench: every (method, count) cell, its time split into `rounds` slices run
/// round-robin across the methods. Returns the summary and every timed frame's sample.
pub fn run(
    ctx: &Arc<Context>,
    config: &BenchConfig,
    progress: &mut dyn Progress,
) -> Result<(BenchSummary, Vec<FrameSample>)> {
    config.validate()?;
    // Glyph counts of the cells; each generated grid is made when its cells run and dropped
    // after them, so the host holds one scene at a time.
    let counts: Vec<usize> = match &config.scene {
        Some((_, s)) => vec![s.ellipsoid_count()],
        None => config.counts.clone(),
    };
    let total = config.seconds
        * (counts.len() * config.methods.len() * config.effect_settings().len()) as f64;
    progress.start(total);
    let rounds = config.rounds.max(1);
    let slice_log = super::instructions::SliceLog::from_env()?;
    // Counted under callgrind: one frame in flight, so that recording never overlaps
    // lavapipe's execution of the previous frame. The work is the same; what changes is that
    // the threads no longer contend for Mesa's locks, whose slow paths (futex waits, wake-ups)
    // otherwise add a load-dependent 0.5–1.2 % to a small frame's count (measured with two
    // counted benches side by side).
    let in_flight = if slice_log.active() {
        1
    } else {
        config.frames_in_flight
    };
    let ring = FrameRing::new(ctx, in_flight, "bench")?;
    let mut bench = Bench {
        config,
        rounds,
        slice: config.seconds / rounds as f64,
        ring,
        slice_log,
        progress,
    };
    let mut cells_out = Vec::new();
    let mut frames_out = Vec::new();
    for count in counts {
        let mut generated;
        let scene = match &config.scene {
            Some((_, s)) => s,
            None => {
                generated = Scene::from_grid(TensorGrid {
                    count,
                    seed: config.seed,
                    spacing: 1.0,
                    scale: 0.9,
                    center: DVec3::ZERO,
                });
                if let Some(p) = config.projection {
                    generated.set_projection(p);
                }
                generated.light = config.light;
                generated.reaches = config.reaches;
                &generated
            }
        };
        let (cells, frames) = bench.measure_count(ctx, scene, count)?;
        cells_out.extend(cells);
        frames_out.extend(frames);
    }
    bench.progress.finish();
    let summary = bench_summary(
        ctx,
        config,
        rounds,
        bench.ring.frames_in_flight(),
        cells_out,
    );
    Ok((summary, frames_out))
}

/// The run's summary: the cells' results with the device, the settings and the machine's
/// state (lavapipe threads, CPUs, load) as they were when the run ended.
fn bench_summary(
    ctx: &Context,
    config: &BenchConfig,
    rounds: u32,
    frames_in_flight: usize,
    cells: Vec<CellResult>,
) -> BenchSummary {
    let maps = config.effect_settings().iter().any(|e| e.maps());
    BenchSummary {
        tool: format!("glyphmarch {}", env!("CARGO_PKG_VERSION")),
        device: ctx.info.clone(),
        size: [config.size.0, config.size.1],
        threads: std::env::var("LP_NUM_THREADS")
            .ok()
            .and_then(|v| v.parse().ok()),
        cpus: std::thread::available_parallelism().map_or(1, |n| n.get()),
        load_avg_1m: std::fs::read_to_string("/proc/loadavg")
            .ok()
            .and_then(|s| s.split_whitespace().next()?.parse().ok()),
        frames_in_flight,
        seconds_per_cell: config.seconds,
        warmup_frames: config.warmup_frames,
        rounds,
        rotation_period_s: config.rotation_period_s,
        frames_per_cell: config.frames_per_cell,
        culling: config.cull != Culling::None,
        cull: config.cull.name().into(),
        projection: match &config.scene {
            Some((_, s)) => s.camera_or_default().projection,
            None => config.projection.unwrap_or_default(),
        }
        .name()
        .into(),
        effects: config
            .effect_settings()
            .iter()
            .map(|e| e.to_string())
            .collect::<Vec<_>>()
            .join("; "),
        effect_reaches: maps.then_some(match &config.scene {
            Some((_, s)) => s.reaches,
            None => config.reaches,
        }),
        light: match &config.scene {
            Some((_, s)) => s.light,
            None => config.light,
        }
        .filter(|_| maps)
        .map(|l| l.normalize().to_array()),
        scene: match &config.scene {
            Some((label, _)) => label.clone(),
            None => format!("tensor_grid seed {} spacing 1 scale 0.9", config.seed),
        },
        cells,
        build: Some(BuildInfo::current()),
        instructions_environment: None,
        machine: Some(super::machine::Machine::current()),
        date: Some(super::machine::iso8601_now()),
    }
}

fn frustum() -> String {
    Culling::Frustum.name().into()
}

fn perspective() -> String {
    Projection::Perspective.name().into()
}

fn no_effects() -> String {
    Effects::NONE.to_string()
}

/// A cell's name in the result files (`sdf`, `sdf@ao+shadows`, `analytic@ao+map=8`).
pub fn cell_label(method: Method, effects: Effects) -> String {
    match effects.any() {
        true => format!(
            "{}@{}",
            method.name(),
            effects.to_string().replace(',', "+")
        ),
        false => method.name(),
    }
}

fn yes() -> bool {
    true
}

fn mean_of(values: impl Iterator<Item = Option<u64>>) -> Option<f64> {
    let v: Option<Vec<u64>> = values.collect();
    let v = v?;
    (!v.is_empty()).then(|| v.iter().sum::<u64>() as f64 / v.len() as f64)
}

/// `map_resolution`: the resolution of the maps the cell's effects read.
fn summarize_cell(cell: &Cell, size: (u32, u32), map_resolution: u32) -> CellResult {
    let s = &cell.samples;
    let pixels = size.0 as usize * size.1 as usize;
    let shared_bytes = match cell.method {
        // The proxy's u16 indices.
        Method::Sdf(_) | Method::Analytic(_) | Method::Boxes(_) | Method::Superquadric { .. } => {
            match cell.method.proxy() {
                Some(Proxy::Quad) => 6 * 2,
                _ => 36 * 2,
            }
        }
        // Vertices (3×f32) and indices (u32) of the shared sphere, F = 2V − 4 triangles.
        Method::Poly(n) => n as usize * 12 + (2 * n as usize - 4) * 3 * 4,
        // Quad indices, parameters, indirect command; the raster list (4 B per glyph) and the
        // visibility buffer (8 B per pixel) on top.
        Method::Splat(_) => 12 + 160 + 20 + 4 * cell.count + 8 * pixels,
        Method::PolyAuto => crate::render::method::POLY_LEVELS
            .iter()
            .map(|&n| n as usize * 12 + (2 * n as usize - 4) * 3 * 4)
            .sum(),
    } + match cell.effects.aa {
        // Antialiasing by coverage: in boxes its edge pass's copy of the depth drawn; quads
        // blend their edges in the glyph pass and need nothing.
        Some(Effects::AA_COVERAGE) => match coverage_edge_pass(cell.method, cell.effects) {
            true => 4 * pixels,
            false => 0,
        },
        // Antialiasing's visibility words.
        Some(_) => 8 * pixels,
        None => 0,
    };
    CellResult {
        method: cell.label(),
        effects: cell.effects.to_string(),
        count: cell.count,
        frames: s.len(),
        seconds: cell.seconds,
        fps: if cell.seconds > 0.0 {
            s.len() as f64 / cell.seconds
        } else {
            0.0
        },
        cpu_ms: summarize(s.iter().map(|f| f.cpu_ms)),
        gpu_ms: summarize(s.iter().filter_map(|f| f.gpu_ms)),
        fragments_per_frame: mean_of(s.iter().map(|f| f.fragments)),
        vertices_per_frame: mean_of(s.iter().map(|f| f.vertices)),
        clipping_primitives_per_frame: mean_of(s.iter().map(|f| f.clipping_primitives)),
        // With ambient occlusion or shadows, each glyph's map besides its record
        // (antialiasing's 8 bytes per pixel are not per glyph).
        bytes_per_glyph: ELLIPSOID_INSTANCE_BYTES
            + match cell.effects.maps() {
                true => 4 * crate::render::effect_maps::map_words(map_resolution) as usize,
                false => 0,
            },
        shared_bytes,
        instructions_per_frame: None,
        covered_px: None,
    }
}
