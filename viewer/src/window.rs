//! `glyphmarch view`: a window on the engine (winit), for demos and for looking around.
//!
//! Mouse: left drag orbits about the target, right or middle drag pans, the wheel zooms.
//! Keys: `1`–`6` method (poly100, poly200, poly724, sdf, analytic, splat), `c` cones on/off, `r`
//! auto-rotation on/off, `s` screenshot, `Esc` quits. The title shows FPS, GPU ms per frame
//! (the frame's timestamps) and the glyph count, refreshed twice a second.
//!
//! The frame loop itself is the engine's [`Presenter`]; this file is input, camera and
//! readout. `--frames N` runs N presented frames and exits (with `--screenshot`, of the last
//! one); hidden `--script-resizes` and `--script-keys` drive the window for tests.

use std::path::PathBuf;
use std::sync::Arc;
use std::time::{Duration, Instant};

use glyphmarch::bench::stats::summarize;
use glyphmarch::present::{FrameReport, Presenter, Skip};
use glyphmarch::render::{Proxy, SdfSettings, SplatSettings};
use glyphmarch::scene::effects::Effects;
use glyphmarch::scene::Projection;
use glyphmarch::vk::surface::{self, PresentMode, Surface};
use glyphmarch::{Camera, Context, ContextOptions, Error, Method, RenderedImage, Renderer, Scene};
use winit::application::ApplicationHandler;
use winit::dpi::{PhysicalPosition, PhysicalSize};
use winit::event::{ElementState, MouseButton, MouseScrollDelta, WindowEvent};
use winit::event_loop::{ActiveEventLoop, ControlFlow, EventLoop};
use winit::keyboard::{Key, NamedKey};
use winit::window::{Window, WindowId};

/// The message for a machine without a display (winit's own reason follows it); the tests look
/// for it.
pub const NO_DISPLAY: &str =
    "no display: set WAYLAND_DISPLAY or DISPLAY (or run under a Wayland compositor or Xvfb)";

/// Seconds per turn of the auto-rotation (as in `bench`).
const ROTATION_PERIOD_S: f64 = 10.0;
/// How often the title readout is refreshed.
const READOUT_PERIOD: Duration = Duration::from_millis(500);
/// Frames (drawn or skipped) each step of a script holds.
const SCRIPT_HOLD_FRAMES: u32 = 4;
/// How long a scripted resize may take to reach the window before the script goes on.
const SCRIPT_RESIZE_TIMEOUT: Duration = Duration::from_secs(10);
/// One step of the scripted resize sequence.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ScriptStep {
    /// Resize the window and tell the presenter, as a Resized event does.
    Resize(u32, u32),
    /// Resize the window but keep the news from the presenter: the swapchain has to notice by
    /// itself (SUBOPTIMAL or OUT_OF_DATE from acquire or present) and be recreated.
    Unannounced(u32, u32),
    /// Minimise: the presenter sees a zero-size window and skips frames.
    Minimise,
}

/// The scripted resize sequence (`--script-resizes`).
pub const RESIZE_SCRIPT: [ScriptStep; 4] = [
    ScriptStep::Resize(640, 480),
    ScriptStep::Unannounced(300, 200),
    ScriptStep::Minimise,
    ScriptStep::Resize(800, 600),
];

pub struct ViewOptions {
    pub scene: Scene,
    pub method: Method,
    pub size: (u32, u32),
    pub present: PresentMode,
    /// Run this many presented frames, then exit.
    pub frames: Option<u64>,
    /// `--frames`: where the last frame goes; otherwise where `s` saves.
    pub screenshot: Option<PathBuf>,
    pub rotate: bool,
    /// Orientation letters from the first frame.
    pub labels: bool,
    /// Effects from the first frame (keys a, h).
    pub effects: Effects,
    pub cull: glyphmarch::render::Culling,
    /// How many times to run the scripted resize sequence (0: never).
    pub script_resizes: u32,
    /// Key names applied one per few frames (`1`–`5`, `c`, `r`, `s`, `esc`), comma-separated.
    pub script_keys: Option<String>,
    pub device: Option<String>,
    pub validation: bool,
}

/// Opens the window and runs until `Esc`, the window is closed, or `--frames` are done.
pub fn run(options: ViewOptions) -> Result<(), Error> {
    let script_keys = match &options.script_keys {
        Some(list) => list
            .split(',')
            .map(str::trim)
            .filter(|k| !k.is_empty())
            .map(|k| {
                action_for_name(k)
                    .map(|a| (k.to_string(), a))
                    .ok_or_else(|| Error::Usage(format!("--script-keys: unknown key {k:?}")))
            })
            .collect::<Result<Vec<_>, _>>()?,
        None => Vec::new(),
    };
    // winit picks the backend (Wayland where WAYLAND_DISPLAY is set, else X11) and says why
    // when none connects.
    let event_loop = EventLoop::new().map_err(|e| {
        let var = |name: &str| std::env::var(name).unwrap_or_else(|_| "unset".into());
        Error::Environment(format!(
            "{NO_DISPLAY} (WAYLAND_DISPLAY={}, DISPLAY={}: {e})",
            var("WAYLAND_DISPLAY"),
            var("DISPLAY")
        ))
    })?;
    event_loop.set_control_flow(ControlFlow::Poll);
    let mut app = Viewer::new(options, script_keys);
    event_loop
        .run_app(&mut app)
        .map_err(|e| Error::Environment(format!("the window event loop failed: {e}")))?;
    app.finish()
}

/// What a key does.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Action {
    Method(Method),
    ToggleCones,
    ToggleRotation,
    ToggleLabels,
    ToggleProjection,
    ToggleAo,
    ToggleShadows,
    ToggleAntialiasing,
    Screenshot,
    Quit,
}

/// The action of a key by name: `1`–`6`, `c`, `r`, `l`, `o`, `a`, `h`, `e`, `s` (any case),
/// `esc`/`escape`.
pub fn action_for_name(name: &str) -> Option<Action> {
    Some(match name.to_ascii_lowercase().as_str() {
        "1" => Action::Method(Method::Poly(100)),
        "2" => Action::Method(Method::Poly(200)),
        "3" => Action::Method(Method::Poly(724)),
        "4" => Action::Method(Method::Sdf(SdfSettings::default())),
        "5" => Action::Method(Method::Analytic(Proxy::default())),
        "6" => Action::Method(Method::Splat(SplatSettings::default())),
        "c" => Action::ToggleCones,
        "r" => Action::ToggleRotation,
        "l" => Action::ToggleLabels,
        "o" => Action::ToggleProjection,
        "a" => Action::ToggleAo,
        "h" => Action::ToggleShadows,
        "e" => Action::ToggleAntialiasing,
        "s" => Action::Screenshot,
        "esc" | "escape" => Action::Quit,
        _ => return None,
    })
}

pub fn action_for_key(key: &Key) -> Option<Action> {
    match key {
        Key::Named(NamedKey::Escape) => Some(Action::Quit),
        Key::Character(c) => action_for_name(c),
        _ => None,
    }
}

/// A turntable camera: yaw about the scene's up axis and pitch about the camera's right axis,
/// both about the target; pan moves eye and target together; zoom scales their distance.
#[derive(Debug, Clone, Copy)]
pub struct OrbitCamera {
    pub camera: Camera,
    home_distance: f64,
}

impl OrbitCamera {
    pub fn new(camera: Camera) -> Self {
        OrbitCamera {
            camera,
            home_distance: (camera.eye - camera.target).length(),
        }
    }

    /// Radians of orbit per pixel of drag: the window's height is half a turn.
    fn radians_per_pixel(height: u32) -> f64 {
        std::f64::consts::PI / height.max(1) as f64
    }

    /// Turns about the up axis through the target (positive: the eye moves to the right).
    pub fn yaw(&mut self, angle: f64) {
        let c = self.camera;
        self.camera = c.orbit(c.target, c.up, angle);
    }

    /// Left drag by (dx, dy) pixels: the scene follows the cursor.
    pub fn orbit(&mut self, dx: f64, dy: f64, height: u32) {
        let k = Self::radians_per_pixel(height);
        self.yaw(-dx * k);
        // Pitch about the right axis (the eye rises when dragging down), keeping `up`; refuse
        // to pass over the poles, where the view would flip.
        let c = self.camera;
        let (_, right, _) = c.basis();
        let rot = glam::DMat3::from_axis_angle(right, -dy * k);
        let eye = c.target + rot * (c.eye - c.target);
        let forward = (c.target - eye).normalize();
        if forward.dot(c.up.normalize()).abs() < 0.995 {
            self.camera.eye = eye;
        }
    }

    /// Right/middle drag by (dx, dy) pixels: the point under the target follows the cursor.
    pub fn pan(&mut self, dx: f64, dy: f64, height: u32) {
        let c = self.camera;
        let (_, right, up) = c.basis();
        let distance = (c.eye - c.target).length();
        let per_pixel =
            2.0 * distance * (c.fov_y_deg.to_radians() * 0.5).tan() / height.max(1) as f64;
        let shift = (-dx * right + dy * up) * per_pixel;
        self.camera.eye += shift;
        self.camera.target += shift;
    }

    /// Wheel: positive `steps` move closer (each step 15 %), within 1e-3…1e3 of the start.
    pub fn zoom(&mut self, steps: f64) {
        let c = self.camera;
        let offset = c.eye - c.target;
        let d = offset.length();
        let new_d =
            (d * 0.85f64.powf(steps)).clamp(self.home_distance * 1e-3, self.home_distance * 1e3);
        if new_d.is_finite() && new_d > 0.0 {
            self.camera.eye = c.target + offset * (new_d / d);
        }
    }
}

/// The scripted resize sequence as it advances.
struct ResizeScript {
    /// Steps in all: the sequence, repeated.
    steps: usize,
    step: usize,
    started: Option<Instant>,
    reached: bool,
    held: u32,
}

/// Everything that exists while the window is open. Field order is drop order: the
/// presenter (swapchain, then surface) before the renderer, before the context and window.
struct Running {
    presenter: Presenter,
    renderer: Renderer,
    ctx: Arc<Context>,
    window: Arc<Window>,
}

/// What the person at the window controls: what is drawn and from where, and the mouse
/// state that moves the camera.
struct Controls {
    method: Method,
    rotate: bool,
    cones_shown: bool,
    orbit: OrbitCamera,
    drag: Option<MouseButton>,
    cursor: Option<PhysicalPosition<f64>>,
    /// When the previous turn of the loop ran: the auto-rotation advances by the time since.
    last_tick: Option<Instant>,
}

/// The window as the window system last described it.
struct WindowState {
    /// Inner size as last reported by the window.
    size: (u32, u32),
    /// The window is fully covered (X11 visibility): frames are skipped as for zero size.
    occluded: bool,
}

/// The hidden test aids (`--script-resizes`, `--script-keys`) and what they hold the
/// presenter at.
struct Script {
    resizes: Option<ResizeScript>,
    keys: Vec<(String, Action)>,
    next_key: usize,
    frames_since_key: u32,
    /// The script holds the surface at zero size (minimised).
    minimised: bool,
    /// The script keeps this (stale) size in front of the presenter.
    frozen: Option<(u32, u32)>,
}

/// Screenshots asked for with `s` and how many were saved (which numbers their files).
#[derive(Default)]
struct Screenshots {
    requested: bool,
    saved: u32,
}

/// Counts and GPU times of the whole run, for the summary line at the end.
#[derive(Default)]
struct FrameStats {
    first_frame: Option<Instant>,
    presented: u64,
    skipped: u64,
    recreated: u32,
    gpu_ms: Vec<f64>,
}

/// The title-bar readout's window of frames since it was last refreshed.
struct Readout {
    since: Instant,
    frames: u64,
    gpu_ms: Vec<f64>,
}

/// The application winit drives: the options it started with, the GPU objects once the
/// window is open, the first error (it ends the loop), and each concern's state in its own group.
struct Viewer {
    options: ViewOptions,
    running: Option<Running>,
    error: Option<Error>,
    controls: Controls,
    window: WindowState,
    script: Script,
    screenshots: Screenshots,
    stats: FrameStats,
    readout: Readout,
}

impl Viewer {
    fn new(options: ViewOptions, script_keys: Vec<(String, Action)>) -> Self {
        let camera = options.scene.camera_or_default();
        Viewer {
            controls: Controls {
                method: options.method,
                rotate: options.rotate,
                cones_shown: true,
                orbit: OrbitCamera::new(camera),
                drag: None,
                cursor: None,
                last_tick: None,
            },
            window: WindowState {
                size: options.size,
                occluded: false,
            },
            script: Script::new(options.script_resizes, script_keys),
            screenshots: Screenshots::default(),
            stats: FrameStats::default(),
            readout: Readout {
                since: Instant::now(),
                frames: 0,
                gpu_ms: Vec::new(),
            },
            running: None,
            error: None,
            options,
        }
    }

    fn start(&mut self, event_loop: &ActiveEventLoop) -> Result<Running, Error> {
        let (w, h) = self.options.size;
        let attributes = Window::default_attributes()
            .with_title("glyphmarch")
            .with_inner_size(PhysicalSize::new(w, h));
        let window = Arc::new(
            event_loop
                .create_window(attributes)
                .map_err(|e| Error::Environment(format!("could not open a window: {e}")))?,
        );
        let ctx = Context::new(&ContextOptions {
            device: self.options.device.clone(),
            validation: self.options.validation,
            instance_extensions: surface::instance_extensions(&*window)?,
            device_extensions: surface::device_extensions(),
        })?;
        eprintln!("device: {}", ctx.info.summary());
        let surface = Surface::new(&ctx, window.clone())?;
        let size = window.inner_size();
        self.window.size = (size.width, size.height);
        let mut renderer = Renderer::new(&ctx, &self.options.scene, (w, h))?;
        renderer.set_culling(self.options.cull)?;
        renderer.set_orientation_labels(self.options.labels)?;
        if self.options.effects.any() {
            if let Some(why) = Renderer::effects_refusal(self.controls.method, self.options.effects)
            {
                return Err(Error::Usage(why));
            }
            renderer.set_effects(&self.options.scene, self.options.effects)?;
        }
        renderer.prepare(self.controls.method)?;
        let presenter = Presenter::new(&ctx, surface, self.options.present, self.window.size, 2)?;
        eprintln!(
            "viewer: {} glyphs{}, method {}, {} frames in flight, present mode {} requested, \
             auto-rotation {}",
            renderer.glyph_count(),
            match renderer.cone_count() {
                0 => String::new(),
                n => format!(" and {n} cones"),
            },
            self.controls.method,
            presenter.frames_in_flight(),
            self.options.present,
            if self.controls.rotate { "on" } else { "off" }
        );
        Ok(Running {
            presenter,
            renderer,
            ctx,
            window,
        })
    }

    fn fail(&mut self, event_loop: &ActiveEventLoop, error: Error) {
        if self.error.is_none() {
            self.error = Some(error);
        }
        event_loop.exit();
    }

    fn apply(&mut self, event_loop: &ActiveEventLoop, action: Action) -> Result<(), Error> {
        let Some(run) = &mut self.running else {
            return Ok(());
        };
        match action {
            Action::Method(m) => {
                self.controls.method = m;
                let effects = run.renderer.effects();
                if !Renderer::supports_effects(m, effects) {
                    // Keep what the new method has (the polygons: ao and shadows).
                    let kept = match Renderer::has_effects(m) {
                        true => effects.without_aa(),
                        false => Effects::NONE,
                    };
                    run.ctx.wait_idle()?;
                    run.renderer.set_effects(&self.options.scene, kept)?;
                    match kept.any() {
                        true => eprintln!("effects: {kept} ({m} has no aa)"),
                        false => eprintln!(
                            "effects: off ({m} has none; they apply to sdf, analytic and \
                             splat, ao and shadows also to the polygons)"
                        ),
                    }
                }
                run.renderer.prepare(m)?;
                eprintln!(
                    "method {m}; pipelines built: {}",
                    run.renderer.built_pipelines().join(", ")
                );
            }
            Action::ToggleCones => {
                if run.renderer.cone_count() == 0 {
                    eprintln!("cones: this scene has none");
                } else {
                    let shown = !self.controls.cones_shown;
                    self.controls.cones_shown = shown;
                    run.renderer.set_cones_visible(shown);
                    eprintln!("cones: {}", if shown { "shown" } else { "hidden" });
                }
            }
            Action::ToggleRotation => {
                self.controls.rotate = !self.controls.rotate;
                eprintln!(
                    "auto-rotation: {}",
                    if self.controls.rotate { "on" } else { "off" }
                );
            }
            Action::ToggleLabels => {
                let shown = !run.renderer.orientation_labels();
                run.renderer.set_orientation_labels(shown)?;
                eprintln!("orientation letters: {}", if shown { "on" } else { "off" });
            }
            Action::ToggleProjection => {
                let projection = match run.renderer.projection() {
                    Projection::Perspective => Projection::Orthographic,
                    Projection::Orthographic => Projection::Perspective,
                };
                // The pipelines of the other projection go: frames in flight must be done.
                run.ctx.wait_idle()?;
                run.renderer.set_projection(projection);
                run.renderer.prepare(self.controls.method)?;
                let orbit = &mut self.controls.orbit;
                orbit.camera = orbit.camera.with_projection(projection);
                eprintln!("projection: {}", projection.name());
            }
            Action::ToggleAo | Action::ToggleShadows | Action::ToggleAntialiasing => {
                // The method draws the ellipsoids: in a scene of cones alone it does not matter.
                let ellipsoids = run.renderer.glyph_count() > 0;
                if ellipsoids && !Renderer::has_effects(self.controls.method) {
                    eprintln!(
                        "effects: {} has none (they apply to sdf, analytic and splat, ao and \
                         shadows also to the polygons)",
                        self.controls.method
                    );
                    return Ok(());
                }
                let mut effects = run.renderer.effects();
                match action {
                    Action::ToggleAo => effects.ao = !effects.ao,
                    Action::ToggleShadows => effects.shadows = !effects.shadows,
                    _ => {
                        // Back on, the antialiasing the command line asked for (`aa=N`,
                        // `aa=coverage`), else the default.
                        effects.aa = match effects.aa {
                            Some(_) => None,
                            None => self
                                .options
                                .effects
                                .aa
                                .or(Some(Effects::DEFAULT_AA_SAMPLES)),
                        }
                    }
                }
                let refusal = Renderer::effects_refusal(self.controls.method, effects);
                if let Some(why) = refusal.filter(|_| ellipsoids) {
                    eprintln!("effects: {why}");
                    return Ok(());
                }
                // The maps are rebuilt: frames in flight must be done with the old ones.
                run.ctx.wait_idle()?;
                let start = std::time::Instant::now();
                match run.renderer.set_effects(&self.options.scene, effects) {
                    // An effect refused for this scene: say so and keep drawing as before.
                    Err(glyphmarch::Error::Usage(why)) => {
                        eprintln!("effects: {why}");
                        return Ok(());
                    }
                    other => other?,
                }
                run.renderer.prepare(self.controls.method)?;
                eprintln!(
                    "effects: {effects} (maps built in {:.0} ms)",
                    start.elapsed().as_secs_f64() * 1e3
                );
            }
            Action::Screenshot => self.screenshots.requested = true,
            Action::Quit => event_loop.exit(),
        }
        Ok(())
    }

    /// The size the presenter should use: the window's, or zero while the script minimises.
    fn effective_size(&self) -> (u32, u32) {
        if self.script.minimised || self.window.occluded {
            (0, 0)
        } else {
            self.script.frozen.unwrap_or(self.window.size)
        }
    }

    /// One turn of the loop: scripts, camera, one frame, readout, exit conditions.
    fn tick(&mut self, event_loop: &ActiveEventLoop) -> Result<(), Error> {
        let Some(run) = &self.running else {
            return Ok(());
        };
        self.script
            .advance_resizes(run, self.stats.presented, self.window.size);
        if let Some((name, action)) = self.script.due_key() {
            eprintln!("script: key {name}");
            self.apply(event_loop, action)?;
        }
        self.script.frames_since_key += 1;

        let now = Instant::now();
        self.turn(now);

        let last_frame = self
            .options
            .frames
            .is_some_and(|n| self.stats.presented + 1 >= n);
        let scripted_shot = last_frame && self.script.done() && self.options.screenshot.is_some();
        let want_shot = self.screenshots.requested || scripted_shot;
        let size = self.effective_size();
        let Some(run) = &mut self.running else {
            return Ok(());
        };
        run.presenter.set_window_size(size);
        let camera = self.controls.orbit.camera;
        let report =
            run.presenter
                .frame(&mut run.renderer, self.controls.method, &camera, want_shot)?;
        self.count(event_loop, &report, now);
        if let Some(image) = report.screenshot {
            self.save_screenshot(&image, scripted_shot)?;
        }
        self.refresh_readout(now);
        let frames_done = match self.options.frames {
            Some(n) => self.stats.presented >= n && !scripted_shot_pending(&self.options),
            None => self.script.active(),
        };
        if frames_done && self.script.done() {
            event_loop.exit();
        }
        Ok(())
    }

    /// The auto-rotation's step since the previous turn of the loop (at most a quarter
    /// second, so a stall does not jump the scene).
    fn turn(&mut self, now: Instant) {
        let c = &mut self.controls;
        let dt = c
            .last_tick
            .map_or(0.0, |t| (now - t).as_secs_f64().min(0.25));
        c.last_tick = Some(now);
        if c.rotate {
            c.orbit.yaw(dt * std::f64::consts::TAU / ROTATION_PERIOD_S);
        }
    }

    /// Takes one frame's report into the statistics and readout, and lets the loop sleep
    /// while there is nothing to draw.
    fn count(&mut self, event_loop: &ActiveEventLoop, report: &FrameReport, now: Instant) {
        if let Some(info) = &report.recreated {
            self.stats.recreated += 1;
            eprintln!(
                "swapchain: {}x{}, present mode {}, {:?}, {} images ({})",
                info.size.0, info.size.1, info.present_mode, info.format, info.images, info.reason
            );
            for note in &info.notes {
                eprintln!("note: {note}");
            }
        }
        for f in &report.finished {
            if let Some(ms) = f.measurement.gpu_ms {
                self.stats.gpu_ms.push(ms);
                self.readout.gpu_ms.push(ms);
            }
        }
        match report.skipped {
            Some(Skip::ZeroSize) => {
                self.stats.skipped += 1;
                if !self.script.active() {
                    // Nothing to draw until the window grows: sleep until an event.
                    event_loop.set_control_flow(ControlFlow::Wait);
                }
            }
            Some(Skip::OutOfDate) => self.stats.skipped += 1,
            None => {
                event_loop.set_control_flow(ControlFlow::Poll);
                self.stats.first_frame.get_or_insert(now);
                self.stats.presented += 1;
                self.readout.frames += 1;
            }
        }
    }

    /// Saves a screenshot: to `--screenshot` for the scripted last frame (or for `s` without
    /// `--frames`), else to a numbered file in the working directory.
    fn save_screenshot(&mut self, image: &RenderedImage, scripted_shot: bool) -> Result<(), Error> {
        let path = match (&self.options.screenshot, self.options.frames) {
            (Some(p), _) if scripted_shot || self.options.frames.is_none() => p.clone(),
            _ => PathBuf::from(format!("glyphmarch-view-{:03}.png", self.screenshots.saved)),
        };
        image.save_png(&path)?;
        self.screenshots.saved += 1;
        self.screenshots.requested = false;
        eprintln!(
            "screenshot: {} ({}x{})",
            path.display(),
            image.width,
            image.height
        );
        if scripted_shot {
            self.options.screenshot = None;
        }
        Ok(())
    }

    /// The title-bar readout, about twice a second.
    fn refresh_readout(&mut self, now: Instant) {
        let elapsed = now - self.readout.since;
        if elapsed < READOUT_PERIOD {
            return;
        }
        let Some(run) = &self.running else {
            return;
        };
        let fps = self.readout.frames as f64 / elapsed.as_secs_f64();
        let gpu = summarize(self.readout.gpu_ms.iter().copied())
            .map_or("–".to_string(), |s| format!("{:.2}", s.mean));
        let glyphs = run.renderer.glyph_count() + run.renderer.cone_count();
        let mode = run
            .presenter
            .present_mode()
            .map_or("–".to_string(), |m| m.to_string());
        run.window.set_title(&format!(
            "glyphmarch — {} — {fps:.1} FPS — GPU {gpu} ms — {glyphs} glyphs — {mode}",
            self.controls.method
        ));
        self.readout.since = now;
        self.readout.frames = 0;
        self.readout.gpu_ms.clear();
    }

    /// After the event loop: the last measurements, the summary line, the validation verdict.
    fn finish(&mut self) -> Result<(), Error> {
        let Some(mut run) = self.running.take() else {
            return Err(self
                .error
                .take()
                .unwrap_or_else(|| Error::Internal("the window was never opened".into())));
        };
        let last = run.presenter.finish();
        if let Ok(frames) = &last {
            self.stats
                .gpu_ms
                .extend(frames.iter().filter_map(|f| f.measurement.gpu_ms));
        }
        let seconds = self
            .stats
            .first_frame
            .map_or(0.0, |t| t.elapsed().as_secs_f64());
        let size = run.presenter.size();
        let mode = run.presenter.present_mode();
        let glyphs = run.renderer.glyph_count() + run.renderer.cone_count();
        let ctx = run.ctx.clone();
        drop(run);
        let fps = if seconds > 0.0 {
            self.stats.presented as f64 / seconds
        } else {
            0.0
        };
        let gpu = summarize(self.stats.gpu_ms.iter().copied()).map_or("n/a".to_string(), |s| {
            format!("mean {:.2} p50 {:.2} p95 {:.2}", s.mean, s.p50, s.p95)
        });
        eprintln!(
            "viewer: {} frames in {seconds:.2} s, average {fps:.1} FPS, GPU ms {gpu}; {} at {}, \
             {glyphs} glyphs, present mode {}; {} swapchain (re)creations, {} frames skipped",
            self.stats.presented,
            self.controls.method,
            size.map_or("-".to_string(), |(w, h)| format!("{w}x{h}")),
            mode.map_or("-".to_string(), |m| m.to_string()),
            self.stats.recreated,
            self.stats.skipped
        );
        if let Some(e) = self.error.take() {
            return Err(e);
        }
        last?;
        let errors = ctx.validation().errors();
        if errors > 0 {
            return Err(Error::Validation(errors));
        }
        Ok(())
    }
}

impl Script {
    fn new(resize_rounds: u32, keys: Vec<(String, Action)>) -> Self {
        Script {
            resizes: (resize_rounds > 0).then_some(ResizeScript {
                steps: RESIZE_SCRIPT.len() * resize_rounds as usize,
                step: 0,
                started: None,
                reached: false,
                held: 0,
            }),
            keys,
            next_key: 0,
            frames_since_key: 0,
            minimised: false,
            frozen: None,
        }
    }

    /// Whether a script drives this run at all.
    fn active(&self) -> bool {
        self.resizes.is_some() || !self.keys.is_empty()
    }

    fn done(&self) -> bool {
        let resizes = self.resizes.as_ref().is_none_or(|s| s.step >= s.steps);
        resizes && self.next_key >= self.keys.len()
    }

    /// The next scripted key, once the previous one has been held long enough.
    fn due_key(&mut self) -> Option<(String, Action)> {
        if self.next_key >= self.keys.len() || self.frames_since_key < SCRIPT_HOLD_FRAMES {
            return None;
        }
        let key = self.keys[self.next_key].clone();
        self.next_key += 1;
        self.frames_since_key = 0;
        Some(key)
    }

    /// Advances the resize script by one frame.
    fn advance_resizes(&mut self, run: &Running, presented: u64, window_size: (u32, u32)) {
        let Some(script) = &mut self.resizes else {
            return;
        };
        if script.step >= script.steps {
            return;
        }
        let step = RESIZE_SCRIPT[script.step % RESIZE_SCRIPT.len()];
        if script.step == 0 && script.started.is_none() && presented < SCRIPT_HOLD_FRAMES as u64 {
            return; // first a few frames at the initial size
        }
        let now = Instant::now();
        let started = *script.started.get_or_insert_with(|| {
            if self.minimised && step != ScriptStep::Minimise {
                run.window.set_minimized(false);
                self.minimised = false;
            }
            match step {
                ScriptStep::Minimise => {
                    eprintln!("script: minimise (zero-size surface)");
                    run.window.set_minimized(true);
                    self.minimised = true;
                }
                ScriptStep::Resize(w, h) => {
                    eprintln!("script: resize to {w}x{h}");
                    let _ = run.window.request_inner_size(PhysicalSize::new(w, h));
                }
                ScriptStep::Unannounced(w, h) => {
                    eprintln!(
                        "script: resize to {w}x{h} without telling the swapchain (it has to \
                         notice by itself)"
                    );
                    self.frozen = Some(window_size);
                    let _ = run.window.request_inner_size(PhysicalSize::new(w, h));
                }
            }
            now
        });
        if !script.reached {
            let (size, want) = match step {
                ScriptStep::Minimise => ((0, 0), (0, 0)),
                ScriptStep::Resize(w, h) => (window_size, (w, h)),
                ScriptStep::Unannounced(w, h) => (run.presenter.size().unwrap_or((0, 0)), (w, h)),
            };
            if size == want {
                script.reached = true;
            } else if now - started > SCRIPT_RESIZE_TIMEOUT {
                eprintln!(
                    "script: the swapchain is {}x{}, not {}x{}, after {} s; going on",
                    size.0,
                    size.1,
                    want.0,
                    want.1,
                    SCRIPT_RESIZE_TIMEOUT.as_secs()
                );
                script.reached = true;
            }
            return;
        }
        script.held += 1;
        if script.held >= SCRIPT_HOLD_FRAMES {
            script.step += 1;
            script.started = None;
            script.reached = false;
            script.held = 0;
            self.frozen = None;
        }
    }
}

/// Whether `--frames … --screenshot` still owes its screenshot.
fn scripted_shot_pending(options: &ViewOptions) -> bool {
    options.frames.is_some() && options.screenshot.is_some()
}

impl ApplicationHandler for Viewer {
    fn resumed(&mut self, event_loop: &ActiveEventLoop) {
        if self.running.is_some() || self.error.is_some() {
            return;
        }
        match self.start(event_loop) {
            Ok(run) => self.running = Some(run),
            Err(e) => self.fail(event_loop, e),
        }
    }

    fn window_event(&mut self, event_loop: &ActiveEventLoop, _id: WindowId, event: WindowEvent) {
        match event {
            WindowEvent::CloseRequested => event_loop.exit(),
            WindowEvent::Resized(size) => {
                self.window.size = (size.width, size.height);
                event_loop.set_control_flow(ControlFlow::Poll);
            }
            WindowEvent::KeyboardInput { event, .. }
                if event.state == ElementState::Pressed && !event.repeat =>
            {
                if let Some(action) = action_for_key(&event.logical_key) {
                    if let Err(e) = self.apply(event_loop, action) {
                        self.fail(event_loop, e);
                    }
                }
            }
            WindowEvent::MouseInput { state, button, .. } => match state {
                ElementState::Pressed => self.controls.drag = Some(button),
                ElementState::Released => {
                    if self.controls.drag == Some(button) {
                        self.controls.drag = None;
                    }
                }
            },
            WindowEvent::CursorMoved { position, .. } => {
                let c = &mut self.controls;
                if let Some(last) = c.cursor {
                    let (dx, dy) = (position.x - last.x, position.y - last.y);
                    let height = self.window.size.1;
                    match c.drag {
                        Some(MouseButton::Left) => c.orbit.orbit(dx, dy, height),
                        Some(MouseButton::Right) | Some(MouseButton::Middle) => {
                            c.orbit.pan(dx, dy, height)
                        }
                        _ => {}
                    }
                }
                c.cursor = Some(position);
            }
            WindowEvent::Occluded(occluded) => {
                self.window.occluded = occluded;
                event_loop.set_control_flow(ControlFlow::Poll);
            }
            WindowEvent::CursorLeft { .. } => self.controls.cursor = None,
            WindowEvent::MouseWheel { delta, .. } => match delta {
                MouseScrollDelta::LineDelta(_, y) => self.controls.orbit.zoom(y as f64),
                MouseScrollDelta::PixelDelta(p) => self.controls.orbit.zoom(p.y / 40.0),
            },
            _ => {}
        }
    }

    fn about_to_wait(&mut self, event_loop: &ActiveEventLoop) {
        if event_loop.exiting() {
            return;
        }
        if let Err(e) = self.tick(event_loop) {
            self.fail(event_loop, e);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::DVec3;

    fn distance(camera: &Camera) -> f64 {
        (camera.eye - camera.target).length()
    }

    fn camera() -> Camera {
        Camera::new(DVec3::new(0., 0., 10.), DVec3::ZERO, DVec3::Y, 40.0).unwrap()
    }

    #[test]
    fn keys_map_to_actions() {
        assert_eq!(
            action_for_name("1"),
            Some(Action::Method(Method::Poly(100)))
        );
        assert_eq!(
            action_for_name("2"),
            Some(Action::Method(Method::Poly(200)))
        );
        assert_eq!(
            action_for_name("3"),
            Some(Action::Method(Method::Poly(724)))
        );
        assert!(matches!(
            action_for_name("4"),
            Some(Action::Method(Method::Sdf(_)))
        ));
        assert_eq!(
            action_for_name("5"),
            Some(Action::Method(Method::Analytic(Proxy::default())))
        );
        assert_eq!(
            action_for_name("6"),
            Some(Action::Method(Method::Splat(SplatSettings::default())))
        );
        assert_eq!(action_for_name("C"), Some(Action::ToggleCones));
        assert_eq!(action_for_name("r"), Some(Action::ToggleRotation));
        assert_eq!(action_for_name("s"), Some(Action::Screenshot));
        assert_eq!(action_for_name("L"), Some(Action::ToggleLabels));
        assert_eq!(action_for_name("o"), Some(Action::ToggleProjection));
        assert_eq!(
            action_for_key(&Key::Named(NamedKey::Escape)),
            Some(Action::Quit)
        );
        assert_eq!(action_for_key(&Key::Character("x".into())), None);
        assert_eq!(action_for_name("7"), None);
    }

    #[test]
    fn orbit_keeps_distance_and_target() {
        let mut o = OrbitCamera::new(camera());
        o.orbit(120.0, -45.0, 600);
        assert!((distance(&o.camera) - 10.0).abs() < 1e-9);
        assert_eq!(o.camera.target, DVec3::ZERO);
        assert!(o.camera.validate().is_ok());
        // Dragging right moves the eye to the left of where it was (the scene turns right).
        let mut o = OrbitCamera::new(camera());
        o.orbit(10.0, 0.0, 600);
        assert!(o.camera.eye.x < 0.0);
        // Dragging down raises the eye.
        let mut o = OrbitCamera::new(camera());
        o.orbit(0.0, 10.0, 600);
        assert!(o.camera.eye.y > 0.0);
    }

    #[test]
    fn orbit_stops_at_the_poles() {
        let mut o = OrbitCamera::new(camera());
        for _ in 0..100 {
            o.orbit(0.0, 50.0, 600);
            assert!(o.camera.validate().is_ok());
        }
        let f = (o.camera.target - o.camera.eye).normalize();
        assert!(f.dot(DVec3::Y).abs() < 0.995);
    }

    #[test]
    fn pan_moves_eye_and_target_together() {
        let mut o = OrbitCamera::new(camera());
        o.pan(30.0, 0.0, 600);
        assert!(o.camera.target.x < 0.0);
        assert!((o.camera.eye - o.camera.target - DVec3::new(0., 0., 10.)).length() < 1e-12);
        // A drag across the whole height pans by the visible height at the target.
        let mut o = OrbitCamera::new(camera());
        o.pan(0.0, 600.0, 600);
        let visible = 2.0 * 10.0 * (20f64).to_radians().tan();
        assert!((o.camera.target.y - visible).abs() < 1e-9);
    }

    #[test]
    fn zoom_scales_distance_within_limits() {
        let mut o = OrbitCamera::new(camera());
        o.zoom(1.0);
        assert!((distance(&o.camera) - 8.5).abs() < 1e-9);
        o.zoom(-1.0);
        assert!((distance(&o.camera) - 10.0).abs() < 1e-9);
        o.zoom(1e6);
        assert!((distance(&o.camera) - 0.01).abs() < 1e-9);
        o.zoom(-1e6);
        assert!((distance(&o.camera) - 10_000.0).abs() < 1e-6);
    }
}
