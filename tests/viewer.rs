//! `glyphmarch view` under Xvfb (started here, on a display number it picks itself), on
//! lavapipe with validation on: frames render without a validation message, the screenshot of
//! the window equals the headless render, a scripted resize sequence (including a zero-size
//! window and a resize the swapchain has to notice by itself) runs clean, keys switch methods
//! building each pipeline once, and without a display the command says so.

#[path = "common/binary.rs"]
mod binary;
mod common;

use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Output, Stdio};
use std::time::{Duration, Instant};

/// Longest a single viewer run may take (lavapipe with validation, two busy cores).
const RUN_TIMEOUT: Duration = Duration::from_secs(300);

use binary::bin;
use common::{output_dir, read_png, Png};

/// An Xvfb server of its own, killed on drop.
struct Xvfb {
    child: Child,
    display: String,
}

impl Xvfb {
    fn start() -> Xvfb {
        // -displayfd: Xvfb picks a free display number and writes it to fd 1 once it accepts
        // connections, so parallel tests never race for a number.
        let mut child = Command::new("Xvfb")
            .args([
                "-displayfd",
                "1",
                "-screen",
                "0",
                "1024x768x24",
                "-nolisten",
                "tcp",
            ])
            .stdout(Stdio::piped())
            .stderr(Stdio::null())
            .spawn()
            .unwrap_or_else(|e| {
                panic!("cannot start Xvfb ({e}): install it (package xvfb; bash .ci/setup does)")
            });
        let mut line = String::new();
        let stdout = child.stdout.take().expect("piped stdout");
        BufReader::new(stdout).read_line(&mut line).unwrap();
        let number = line.trim();
        assert!(
            !number.is_empty() && number.chars().all(|c| c.is_ascii_digit()),
            "Xvfb did not report a display number (got {line:?})"
        );
        Xvfb {
            display: format!(":{number}"),
            child,
        }
    }

    fn command(&self) -> Command {
        let mut c = bin();
        c.env("DISPLAY", &self.display)
            .env_remove("WAYLAND_DISPLAY");
        c
    }
}

impl Drop for Xvfb {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

/// Runs `cmd` to completion, killing it after RUN_TIMEOUT.
fn run(mut cmd: Command) -> Output {
    let mut child = cmd
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let start = Instant::now();
    loop {
        if child.try_wait().unwrap().is_some() {
            return child.wait_with_output().unwrap();
        }
        if start.elapsed() > RUN_TIMEOUT {
            let _ = child.kill();
            let out = child.wait_with_output().unwrap();
            panic!(
                "timed out after {:?}; stderr: {}",
                RUN_TIMEOUT,
                String::from_utf8_lossy(&out.stderr)
            );
        }
        std::thread::sleep(Duration::from_millis(50));
    }
}

/// Asserts success and no validation message at all (errors or warnings); returns stderr.
fn assert_clean_run(out: &Output) -> String {
    let stderr = String::from_utf8_lossy(&out.stderr).into_owned();
    assert!(
        out.status.success(),
        "exit {:?}; stderr: {stderr}",
        out.status
    );
    assert!(!stderr.contains("panicked"), "panic: {stderr}");
    assert!(
        !stderr.contains("[vulkan validation]"),
        "validation messages: {stderr}"
    );
    stderr
}

const BACKGROUND: [f32; 3] = [0.1, 0.1, 0.2];

fn grid_scene(dir: &Path) -> PathBuf {
    let path = dir.join("grid.json");
    std::fs::write(
        &path,
        r#"{"camera": {"eye": [3, 2.5, 9], "target": [0, 0, 0], "up": [0, 1, 0], "fov_y_deg": 40},
            "background": [0.1, 0.1, 0.2],
            "glyphs": [{"type": "tensor_grid", "count": 27, "seed": 5, "spacing": 1.2}]}"#,
    )
    .unwrap();
    path
}

/// Coverage IoU of two images against the background (pixels that differ from it).
fn coverage_iou(a: &Png, b: &Png) -> f64 {
    assert_eq!((a.width, a.height), (b.width, b.height));
    let bg = BACKGROUND.map(|x| (x * 255.0).round() as u8);
    let covered = |p: &[u8]| p[0] != bg[0] || p[1] != bg[1] || p[2] != bg[2];
    let (mut both, mut either) = (0u64, 0u64);
    for (p, q) in a.rgba.chunks_exact(4).zip(b.rgba.chunks_exact(4)) {
        let (x, y) = (covered(p), covered(q));
        both += (x && y) as u64;
        either += (x || y) as u64;
    }
    assert!(either > 0, "nothing drawn");
    both as f64 / either as f64
}

/// Removes the `s` key's screenshots (`glyphmarch-view-NNN.png`) an earlier run left in `dir`,
/// so that the run's own are the ones read.
fn remove_screenshots(dir: &Path) {
    for old in std::fs::read_dir(dir).unwrap().flatten() {
        if old
            .file_name()
            .to_string_lossy()
            .starts_with("glyphmarch-view-")
        {
            std::fs::remove_file(old.path()).unwrap();
        }
    }
}

/// The headless `glyphmarch render` of the same scene and camera.
fn headless(scene: &Path, method: &str, size: &str, out: &Path) -> Png {
    let mut cmd = bin();
    cmd.arg("render")
        .arg(scene)
        .args(["--method", method, "--size", size, "--validation", "--out"])
        .arg(out);
    assert_clean_run(&run(cmd));
    read_png(out)
}

/// A headless Weston (Wayland) compositor of its own, in a runtime directory of its own, killed
/// on drop.
struct Weston {
    child: Child,
    runtime_dir: PathBuf,
    socket: String,
}

impl Weston {
    fn start(test: &str) -> Weston {
        use std::os::unix::fs::PermissionsExt;
        let runtime_dir = output_dir(format!("viewer/{test}")).join("xdg-runtime");
        let _ = std::fs::remove_dir_all(&runtime_dir);
        std::fs::create_dir_all(&runtime_dir).unwrap();
        // Wayland requires the runtime directory to be private.
        std::fs::set_permissions(&runtime_dir, std::fs::Permissions::from_mode(0o700)).unwrap();
        let socket = format!("glyphmarch-{}", std::process::id());
        let child = Command::new("weston")
            .args([
                "--backend=headless-backend.so",
                "--no-config",
                "--width=1024",
                "--height=768",
            ])
            .arg(format!("--socket={socket}"))
            .env("XDG_RUNTIME_DIR", &runtime_dir)
            .env_remove("DISPLAY")
            .env_remove("WAYLAND_DISPLAY")
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .unwrap_or_else(|e| {
                panic!(
                    "cannot start weston ({e}): install it (package weston; bash .ci/setup does)"
                )
            });
        let mut weston = Weston {
            child,
            runtime_dir,
            socket,
        };
        // The socket appears once the compositor accepts clients.
        let start = Instant::now();
        while !weston.runtime_dir.join(&weston.socket).exists() {
            if let Some(status) = weston.child.try_wait().unwrap() {
                panic!("weston exited ({status}) before listening");
            }
            assert!(
                start.elapsed() < Duration::from_secs(60),
                "weston did not listen within a minute"
            );
            std::thread::sleep(Duration::from_millis(50));
        }
        weston
    }

    /// The binary with only Wayland to connect to (no DISPLAY).
    fn command(&self) -> Command {
        let mut c = bin();
        c.env("XDG_RUNTIME_DIR", &self.runtime_dir)
            .env("WAYLAND_DISPLAY", &self.socket)
            .env_remove("DISPLAY");
        c
    }
}

impl Drop for Weston {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

/// The same window on a headless Wayland compositor, with DISPLAY unset: winit's Wayland
/// backend, lavapipe's Wayland WSI, and the screenshot equal to the headless render.
#[test]
fn wayland_window_matches_the_headless_render() {
    let w = Weston::start("wayland");
    let dir = output_dir("viewer/wayland");
    let scene = grid_scene(&dir);
    window_matches_headless(w.command(), &dir, &scene, "sdf", "wayland sdf");
}

/// Shows `scene` with `method` in a 320×240 window for 8 frames through `cmd` (the display
/// chosen by its environment) and compares the screenshot with the headless render: zero
/// validation messages, the swapchain's size, coverage IoU ≥ 0.99. Returns the run's stderr.
fn window_matches_headless(
    mut cmd: Command,
    dir: &Path,
    scene: &Path,
    method: &str,
    label: &str,
) -> String {
    let shot = dir.join(format!("view_{method}.png"));
    cmd.arg("view")
        .arg(scene)
        .args(["--method", method, "--size", "320x240", "--frames", "8"])
        .arg("--screenshot")
        .arg(&shot)
        .arg("--validation");
    let stderr = assert_clean_run(&run(cmd));
    assert!(stderr.contains("swapchain: 320x240"), "{stderr}");
    assert!(stderr.contains("viewer: 8 frames"), "{stderr}");
    let window = read_png(&shot);
    assert_eq!((window.width, window.height), (320, 240));
    let offscreen = headless(
        scene,
        method,
        "320x240",
        &dir.join(format!("render_{method}.png")),
    );
    let iou = coverage_iou(&window, &offscreen);
    let differing = window
        .rgba
        .chunks_exact(4)
        .zip(offscreen.rgba.chunks_exact(4))
        .filter(|(p, q)| p[..3] != q[..3])
        .count();
    eprintln!("{label}: coverage IoU {iou:.5}, {differing} pixels differ");
    assert!(iou >= 0.99, "{label}: IoU {iou}");
    stderr
}

#[test]
fn window_frames_match_the_headless_render() {
    let x = Xvfb::start();
    let dir = output_dir("viewer/match");
    let scene = grid_scene(&dir);
    for method in ["sdf", "poly724"] {
        let stderr = window_matches_headless(x.command(), &dir, &scene, method, method);
        assert!(stderr.contains("average"), "{stderr}");
    }
}

/// `view --preset`: the demos open as documented — the brain-sized grid (184,000 glyphs) and
/// FURY's ROI (22,202 glyphs from the real data), drawn with splat in a 1024x768 window,
/// turning, mailbox presentation asked for — and a missing data folder is an error naming the
/// file and the variable, before any window opens.
#[test]
fn presets_open_the_demo_scenes() {
    let x = Xvfb::start();
    let mut cases = vec![("brain-grid", None, "viewer: 184000 glyphs, method splat")];
    if let Some(data) = common::data_dir() {
        cases.push(("roi", Some(data), "viewer: 22202 glyphs, method splat"));
    }
    for (preset, data, expect) in cases {
        let mut cmd = x.command();
        cmd.args(["view", "--preset", preset, "--frames", "3", "--validation"]);
        if let Some(d) = &data {
            cmd.env("GLYPHMARCH_DATA", d);
        }
        let stderr = assert_clean_run(&run(cmd));
        assert!(stderr.contains(expect), "{preset}: {stderr}");
        assert!(
            stderr.contains("present mode mailbox requested, auto-rotation on"),
            "{preset}: {stderr}"
        );
        assert!(stderr.contains("swapchain: 1024x768"), "{preset}: {stderr}");
        assert!(stderr.contains("viewer: 3 frames"), "{preset}: {stderr}");
    }
    // Options beside a preset win.
    let mut cmd = x.command();
    cmd.args([
        "view",
        "--preset",
        "brain-grid",
        "--method",
        "sdf",
        "--size",
        "320x240",
        "--frames",
        "2",
        "--validation",
    ]);
    let stderr = assert_clean_run(&run(cmd));
    assert!(stderr.contains("method sdf,"), "{stderr}");
    assert!(stderr.contains("swapchain: 320x240"), "{stderr}");

    let dir = output_dir("viewer/preset");
    let mut cmd = x.command();
    cmd.args(["view", "--preset", "roi", "--frames", "1"])
        .env("GLYPHMARCH_DATA", &dir);
    let out = run(cmd);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{stderr}");
    assert!(stderr.contains("roi_evals.nii.gz"), "{stderr}");
    assert!(stderr.contains("GLYPHMARCH_DATA"), "{stderr}");
    assert!(!stderr.contains("swapchain"), "{stderr}");
}

/// 100 cycles of resize / unannounced resize / minimise / resize, with validation on: every
/// swapchain recreation (400 of them) and zero-size pause is clean, nothing leaks (the layer
/// reports objects left alive at device destruction), and the run ends normally.
#[test]
fn hundred_resize_cycles_run_clean() {
    let x = Xvfb::start();
    let dir = output_dir("viewer/resize100");
    let scene = grid_scene(&dir);
    let mut cmd = x.command();
    cmd.arg("view")
        .arg(&scene)
        .args(["--size", "160x120", "--frames", "8", "--script-resizes=100"])
        .arg("--validation");
    let stderr = assert_clean_run(&run(cmd));
    let count = |needle: &str| stderr.lines().filter(|l| l.starts_with(needle)).count();
    assert_eq!(count("script: minimise"), 100, "{stderr}");
    assert_eq!(count("script: resize to 640x480"), 100, "{stderr}");
    assert_eq!(count("script: resize to 800x600"), 100, "{stderr}");
    assert_eq!(
        count("script: resize to 300x200 without telling the swapchain"),
        100,
        "{stderr}"
    );
    assert!(
        !stderr.contains("going on"),
        "a scripted size was never reached: {stderr}"
    );
    assert!(count("swapchain: 800x600") >= 100, "{stderr}");
}

#[test]
fn scripted_resizes_run_clean() {
    let x = Xvfb::start();
    let dir = output_dir("viewer/resize");
    let scene = grid_scene(&dir);
    let shot = dir.join("after_resizes.png");
    let mut cmd = x.command();
    cmd.arg("view")
        .arg(&scene)
        .args(["--size", "320x240", "--frames", "24", "--script-resizes"])
        .arg("--screenshot")
        .arg(&shot)
        .arg("--validation");
    let stderr = assert_clean_run(&run(cmd));
    for needle in [
        "swapchain: 320x240",
        "script: resize to 640x480",
        "swapchain: 640x480",
        "script: resize to 300x200 without telling the swapchain",
        "script: minimise (zero-size surface)",
        "script: resize to 800x600",
        "swapchain: 800x600",
    ] {
        assert!(stderr.contains(needle), "expected {needle:?} in: {stderr}");
    }
    assert!(
        !stderr.contains("going on"),
        "a scripted size was never reached: {stderr}"
    );
    // The unannounced resize was found by the swapchain itself.
    let noticed = stderr.lines().any(|l| {
        l.starts_with("swapchain: 300x200")
            && (l.ends_with("(suboptimal)") || l.ends_with("(out of date)"))
    });
    assert!(
        noticed,
        "300x200 not recreated from SUBOPTIMAL/OUT_OF_DATE: {stderr}"
    );
    // Zero size: frames were skipped, not drawn.
    let summary = stderr
        .lines()
        .find(|l| l.starts_with("viewer: 24 frames"))
        .unwrap_or_else(|| panic!("no summary: {stderr}"));
    assert!(!summary.contains(" 0 frames skipped"), "{summary}");
    // The last frame, at the final size, still matches the headless render.
    let window = read_png(&shot);
    assert_eq!((window.width, window.height), (800, 600));
    let offscreen = headless(&scene, "sdf", "800x600", &dir.join("render_800x600.png"));
    let iou = coverage_iou(&window, &offscreen);
    assert!(iou >= 0.99, "IoU {iou}");
}

#[test]
fn keys_switch_methods_and_build_each_pipeline_once() {
    let x = Xvfb::start();
    let dir = output_dir("viewer/keys");
    let scene = dir.join("cones.json");
    std::fs::write(
        &scene,
        r#"{"camera": {"eye": [0, 0, 10], "target": [0, 0, 0]},
            "glyphs": [
              {"type": "cone", "center": [-1.5, 0, 0], "axes": [[1, 0, 0], [0, 1, 0], [0, 0, 1]],
               "half_angle_deg": 20, "half_size": 1.2, "color": [0.9, 0.8, 0.2]},
              {"type": "ellipsoid", "center": [1.5, 0, 0], "axes": [[1, 0, 0], [0, 1, 0], [0, 0, 1]],
               "radii": [1.2, 0.6, 0.3]}]}"#,
    )
    .unwrap();
    remove_screenshots(&dir);
    let mut cmd = x.command();
    cmd.current_dir(&dir)
        .arg("view")
        .arg(&scene)
        .args([
            "--size",
            "200x160",
            "--script-keys",
            "1,2,3,5,4,1,c,s,c,r,s",
        ])
        .arg("--validation");
    let stderr = assert_clean_run(&run(cmd));
    // Each key's method is built when first asked for, and never again.
    let built: Vec<Vec<&str>> = stderr
        .lines()
        .filter_map(|l| l.split_once("; pipelines built: ").map(|(_, p)| p))
        .map(|p| p.split(", ").collect())
        .collect();
    assert_eq!(built.len(), 6, "{stderr}");
    for list in &built {
        let mut unique = list.clone();
        unique.sort_unstable();
        unique.dedup();
        assert_eq!(unique.len(), list.len(), "a pipeline built twice: {list:?}");
    }
    let last = built.last().unwrap();
    for name in ["poly100", "poly200", "poly724", "analytic"] {
        assert!(last.contains(&name), "{name} missing from {last:?}");
    }
    assert!(last.iter().any(|p| p.starts_with("sdf")), "{last:?}");
    assert!(last.iter().any(|p| p.starts_with("cones")), "{last:?}");
    assert!(stderr.contains("cones: hidden") && stderr.contains("cones: shown"));
    assert!(stderr.contains("auto-rotation: on"));
    // Two screenshots: without cones (only the red ellipsoid) and with them (yellow too).
    let hidden = read_png(&dir.join("glyphmarch-view-000.png"));
    let shown = read_png(&dir.join("glyphmarch-view-001.png"));
    let yellow = |img: &Png| {
        img.rgba
            .chunks_exact(4)
            .filter(|p| p[0] > 60 && p[1] > 50 && p[2] < p[1] / 2)
            .count()
    };
    assert_eq!(yellow(&hidden), 0, "cones drawn while hidden");
    assert!(yellow(&shown) > 100, "cones missing when shown");
}

/// `glyphmarch render SCENE --method sdf --size 320x240 --validation ARGS --out OUT`, what the
/// scripted windows' screenshots are compared with, read back.
fn render_sdf_320x240(scene: &Path, args: &[&str], out: &Path) -> Png {
    let mut cmd = bin();
    cmd.arg("render")
        .arg(scene)
        .args(["--method", "sdf", "--size", "320x240", "--validation"])
        .args(args)
        .arg("--out")
        .arg(out);
    assert_clean_run(&run(cmd));
    read_png(out)
}

/// Keys `o` and `l`: the window switches to the orthographic camera and draws the orientation
/// letters, and its screenshot is then the headless `render --projection orthographic
/// --labels` (the letters' pixels exactly, the glyphs' coverage to IoU 0.99); `--labels` and
/// `--projection` on `view` start that way.
#[test]
fn keys_switch_projection_and_letters() {
    let x = Xvfb::start();
    let dir = output_dir("viewer/projection");
    let scene = grid_scene(&dir);
    remove_screenshots(&dir);
    let mut cmd = x.command();
    cmd.current_dir(&dir)
        .arg("view")
        .arg(&scene)
        .args([
            "--method",
            "sdf",
            "--size",
            "320x240",
            "--script-keys",
            "o,l,s,o,s",
        ])
        .arg("--validation");
    let stderr = assert_clean_run(&run(cmd));
    assert!(stderr.contains("projection: orthographic"), "{stderr}");
    assert!(stderr.contains("orientation letters: on"), "{stderr}");
    assert!(stderr.contains("projection: perspective"), "{stderr}");
    let ortho_shot = read_png(&dir.join("glyphmarch-view-000.png"));
    let persp_shot = read_png(&dir.join("glyphmarch-view-001.png"));
    let ortho = render_sdf_320x240(
        &scene,
        &["--labels", "--projection", "orthographic"],
        &dir.join("render_ortho_labels.png"),
    );
    let persp = render_sdf_320x240(&scene, &["--labels"], &dir.join("render_persp_labels.png"));
    let ink = |img: &Png| -> Vec<usize> {
        (0..img.rgba.len() / 4)
            .filter(|&k| img.rgba[4 * k..4 * k + 3] == [235, 235, 235])
            .collect()
    };
    for (name, shot, want) in [
        ("ortho", &ortho_shot, &ortho),
        ("persp", &persp_shot, &persp),
    ] {
        assert!(!ink(want).is_empty(), "{name}: no letters rendered");
        assert_eq!(ink(shot), ink(want), "{name}: the window's letters differ");
        let iou = coverage_iou(shot, want);
        assert!(iou >= 0.99, "{name}: IoU {iou}");
    }
    // The two projections differ visibly (the test would pass vacuously otherwise).
    assert!(coverage_iou(&ortho, &persp) < 0.98);
    // Started that way from the command line.
    let shot = dir.join("start_ortho.png");
    let mut cmd = x.command();
    cmd.arg("view")
        .arg(&scene)
        .args([
            "--method", "sdf", "--size", "320x240", "--frames", "4", "--labels",
        ])
        .args([
            "--projection",
            "orthographic",
            "--validation",
            "--screenshot",
        ])
        .arg(&shot);
    assert_clean_run(&run(cmd));
    let started = read_png(&shot);
    assert_eq!(ink(&started), ink(&ortho));
    assert!(coverage_iou(&started, &ortho) >= 0.99);
}

#[test]
fn present_modes_and_title_readout() {
    let x = Xvfb::start();
    let dir = output_dir("viewer/present");
    let scene = grid_scene(&dir);
    for mode in ["immediate", "mailbox", "fifo"] {
        let mut cmd = x.command();
        cmd.arg("view")
            .arg(&scene)
            .args(["--size", "160x120", "--frames", "5", "--present", mode])
            .arg("--validation");
        let stderr = assert_clean_run(&run(cmd));
        let line = stderr
            .lines()
            .find(|l| l.starts_with("swapchain: 160x120"))
            .unwrap_or_else(|| panic!("no swapchain line: {stderr}"));
        // Either the mode asked for, or fifo with a note saying why.
        let fell_back = stderr.contains(&format!("present mode {mode} is not supported"));
        let shown = if fell_back { "fifo" } else { mode };
        assert!(
            line.contains(&format!("present mode {shown},")),
            "{mode}: {line}"
        );
    }

    // The title readout, read back from the X server while the viewer runs (when x11-utils'
    // xwininfo is installed; the rest of this test does not need it).
    if Command::new("xwininfo").arg("-version").output().is_err() {
        eprintln!("NOTE: xwininfo not installed; the title readout was not checked");
        return;
    }
    let mut child = x
        .command()
        .arg("view")
        .arg(&scene)
        .args(["--size", "160x120", "--frames", "100000", "--rotate"])
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let start = Instant::now();
    let mut title = None;
    while start.elapsed() < Duration::from_secs(120) && title.is_none() {
        std::thread::sleep(Duration::from_millis(200));
        // The title holds UTF-8 (em dashes): in the C locale Debian 13's xwininfo prints
        // "failure in conversion" instead of it.
        if let Ok(out) = Command::new("xwininfo")
            .args(["-root", "-tree"])
            .env("DISPLAY", &x.display)
            .env("LC_ALL", "C.UTF-8")
            .output()
        {
            title = String::from_utf8_lossy(&out.stdout)
                .lines()
                .find(|l| l.contains("FPS") && l.contains("glyphmarch"))
                .map(str::to_string);
        }
        if child.try_wait().unwrap().is_some() {
            break;
        }
    }
    let _ = child.kill();
    let _ = child.wait();
    let title = title.expect("no FPS readout in the window title within 120 s");
    for needle in ["FPS", "GPU", "ms", "27 glyphs", "sdf"] {
        assert!(title.contains(needle), "{needle:?} not in title {title:?}");
    }
}

#[test]
fn without_a_display_the_command_says_so() {
    let dir = output_dir("viewer/nodisplay");
    let scene = grid_scene(&dir);
    // DISPLAY unset.
    let out = run({
        let mut c = bin();
        c.env_remove("DISPLAY")
            .env_remove("WAYLAND_DISPLAY")
            .arg("view")
            .arg(&scene)
            .args(["--frames", "1"]);
        c
    });
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{stderr}");
    assert!(
        stderr.contains("no display: set WAYLAND_DISPLAY or DISPLAY"),
        "{stderr}"
    );
    assert!(!stderr.contains("panicked"), "{stderr}");
    // DISPLAY naming a server that is not there.
    let out = run({
        let mut c = bin();
        c.env("DISPLAY", ":65531")
            .env_remove("WAYLAND_DISPLAY")
            .arg("view")
            .arg(&scene)
            .args(["--frames", "1"]);
        c
    });
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{stderr}");
    assert!(
        stderr.contains("no display: set WAYLAND_DISPLAY or DISPLAY"),
        "{stderr}"
    );
    assert!(!stderr.contains("panicked"), "{stderr}");
}

/// The display going away mid-run (the X server killed, the surface lost with it) ends the
/// viewer promptly with exit status 1 and a message saying so, never a panic or a hang.
#[test]
fn losing_the_display_mid_run_exits_1() {
    let mut x = Xvfb::start();
    let dir = output_dir("viewer/lostdisplay");
    let scene = grid_scene(&dir);
    let mut child = x
        .command()
        .arg("view")
        .arg(&scene)
        .args(["--size", "160x120", "--frames", "100000000", "--validation"])
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    // Wait until the window is presenting (its first swapchain line), then kill the server.
    let mut stderr = BufReader::new(child.stderr.take().unwrap());
    let mut seen = String::new();
    let mut line = String::new();
    while stderr.read_line(&mut line).unwrap_or(0) > 0 {
        seen.push_str(&line);
        if line.starts_with("swapchain:") {
            break;
        }
        line.clear();
    }
    assert!(
        seen.contains("swapchain:"),
        "the viewer never presented: {seen}"
    );
    let _ = x.child.kill();
    let _ = x.child.wait();
    let start = Instant::now();
    let status = loop {
        if let Some(s) = child.try_wait().unwrap() {
            break s;
        }
        if start.elapsed() > RUN_TIMEOUT {
            let _ = child.kill();
            panic!("the viewer hung after its display went away: {seen}");
        }
        std::thread::sleep(Duration::from_millis(50));
    };
    let mut rest = String::new();
    let _ = std::io::Read::read_to_string(&mut stderr, &mut rest);
    seen.push_str(&rest);
    assert_eq!(status.code(), Some(1), "{seen}");
    assert!(!seen.contains("panicked"), "{seen}");
    // Our message when winit reports the loss first; libX11's own ("XIO: fatal IO error 9 ...
    // on X server ":0"", then exit 1) when Xlib notices first, which Debian 13's libX11 often
    // does.
    assert!(
        seen.contains("broken") || seen.contains("error:") || seen.contains("fatal IO error"),
        "no message about the lost display: {seen}"
    );
}

/// Keys `a` and `h` toggle ambient occlusion and shadows: the window then shows what
/// `render --effects ao,shadows` draws; switching to a method without one of them turns that
/// one off (the polygons: antialiasing; said on stderr), asking a method for an effect it does
/// not have is refused, and `--effects` starts with them. Key `e` toggles antialiasing.
#[test]
fn keys_toggle_effects() {
    let x = Xvfb::start();
    let dir = output_dir("viewer/effects");
    let scene = grid_scene(&dir);
    remove_screenshots(&dir);
    let mut cmd = x.command();
    cmd.current_dir(&dir)
        .arg("view")
        .arg(&scene)
        .args(["--method", "sdf", "--size", "320x240"])
        .args(["--script-keys", "a,h,s,e,1,e,h,a,4,s,6,a,e", "--validation"]);
    let stderr = assert_clean_run(&run(cmd));
    assert!(stderr.contains("effects: ao (maps built in"), "{stderr}");
    assert!(
        stderr.contains("effects: ao,shadows (maps built in"),
        "{stderr}"
    );
    assert!(
        stderr.contains("effects: aa,ao,shadows (maps built in"),
        "{stderr}"
    );
    assert!(
        stderr.contains("effects: ao,shadows (poly100 has no aa)"),
        "{stderr}"
    );
    assert!(
        stderr.contains("not poly100 (polygon glyphs have ao and shadows)"),
        "{stderr}"
    );
    assert!(stderr.contains("effects: none (maps built in"), "{stderr}");
    // Key 6 is the splat, which has all three.
    assert!(stderr.contains("method splat; pipelines built"), "{stderr}");
    assert!(stderr.contains("effects: aa,ao (maps built in"), "{stderr}");
    let with_shot = read_png(&dir.join("glyphmarch-view-000.png"));
    let without_shot = read_png(&dir.join("glyphmarch-view-001.png"));
    let with = render_sdf_320x240(
        &scene,
        &["--effects", "ao,shadows"],
        &dir.join("render_effects.png"),
    );
    let without = render_sdf_320x240(&scene, &[], &dir.join("render_plain.png"));
    let mean_diff = |a: &Png, b: &Png| -> f64 {
        let s: f64 = a
            .rgba
            .iter()
            .zip(&b.rgba)
            .map(|(x, y)| (*x as f64 - *y as f64).abs())
            .sum();
        s / a.rgba.len() as f64
    };
    assert!(
        mean_diff(&with, &without) > 0.5,
        "the effects change the picture"
    );
    assert!(
        mean_diff(&with_shot, &with) < 0.05,
        "{}",
        mean_diff(&with_shot, &with)
    );
    assert!(mean_diff(&without_shot, &without) < 0.05);
    // Started with them from the command line.
    let shot = dir.join("start_effects.png");
    let mut cmd = x.command();
    cmd.arg("view")
        .arg(&scene)
        .args(["--method", "sdf", "--size", "320x240", "--frames", "4"])
        .args(["--effects", "ao,shadows", "--validation", "--screenshot"])
        .arg(&shot);
    assert_clean_run(&run(cmd));
    assert!(mean_diff(&read_png(&shot), &with) < 0.05);
    // Key `e`: antialiasing, the headless `render --effects aa`.
    remove_screenshots(&dir);
    let mut cmd = x.command();
    cmd.current_dir(&dir)
        .arg("view")
        .arg(&scene)
        .args(["--method", "sdf", "--size", "320x240"])
        .args(["--script-keys", "e,s", "--validation"]);
    let stderr = assert_clean_run(&run(cmd));
    assert!(stderr.contains("effects: aa ("), "{stderr}");
    let aa_shot = read_png(&dir.join("glyphmarch-view-000.png"));
    let aa = render_sdf_320x240(&scene, &["--effects", "aa"], &dir.join("render_aa.png"));
    assert!(
        mean_diff(&aa, &without) > 0.05,
        "{}",
        mean_diff(&aa, &without)
    );
    assert!(
        mean_diff(&aa_shot, &aa) < 0.05,
        "{}",
        mean_diff(&aa_shot, &aa)
    );
    // In a scene of cones alone the method does not matter: with `boxes` (no effects for
    // ellipsoids) key `a` still gives the cones their ambient occlusion, as headless.
    let cones = dir.join("cones.json");
    std::fs::write(
        &cones,
        r#"{"glyphs": [
          {"type": "cone", "center": [-0.35, 0, 0], "axes": [[1, 0, 0], [0, 1, 0], [0, 0, 1]],
           "half_angle_deg": 30, "half_size": 0.5, "color": [0.9, 0.8, 0.3]},
          {"type": "cone", "center": [0.35, 0.1, 0], "axes": [[0, 1, 0], [0, 0, 1], [1, 0, 0]],
           "half_angle_deg": 20, "half_size": 0.5, "color": [0.3, 0.7, 0.9]}]}"#,
    )
    .unwrap();
    remove_screenshots(&dir);
    let mut cmd = x.command();
    cmd.current_dir(&dir)
        .arg("view")
        .arg(&cones)
        .args(["--method", "boxes", "--size", "320x240"])
        .args(["--script-keys", "a,s", "--validation"]);
    let stderr = assert_clean_run(&run(cmd));
    assert!(stderr.contains("effects: ao (maps built in"), "{stderr}");
    let shot = read_png(&dir.join("glyphmarch-view-000.png"));
    let with = render_sdf_320x240(&cones, &["--effects", "ao"], &dir.join("cones_ao.png"));
    let without = render_sdf_320x240(&cones, &[], &dir.join("cones_plain.png"));
    assert!(
        mean_diff(&with, &without) > 0.05,
        "{}",
        mean_diff(&with, &without)
    );
    assert!(
        mean_diff(&shot, &with) < 0.05,
        "{}",
        mean_diff(&shot, &with)
    );
}
