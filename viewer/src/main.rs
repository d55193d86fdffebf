//! `glyphmarch`: the command line. Argument parsing (args.rs) and calls into the engine,
//! nothing else.
#![forbid(unsafe_code)]

use std::path::Path;
use std::process::ExitCode;
use std::sync::Arc;

use clap::Parser;
use glyphmarch::accuracy::{self, AccuracyConfig};
use glyphmarch::bench::compare::{Comparison, GateOptions};
use glyphmarch::bench::{self, BarProgress, BenchConfig, BenchSummary};
use glyphmarch::scene::info::SceneInfo;
use glyphmarch::vk::surface::PresentMode;
use glyphmarch::{Context, ContextOptions, Error, Method, Renderer, Scene};

use args::{
    AccuracyArgs, BenchArgs, Cli, Command, CompareArgs, DeviceArgs, FieldArgs, FitArgs, RenderArgs,
    SceneArgs, ViewArgs, DEFAULT_METHOD,
};

mod args;
mod preset;
mod window;

/// How a command that ran to its end came out. The perf gate finding a regression is a result
/// the command reports (exit status 3), not an error it failed with.
enum Outcome {
    Done,
    /// Regressions were found; the message says how many and which reports show them.
    Regressed(String),
}

fn main() -> ExitCode {
    let outcome = run(Cli::parse());
    match &outcome {
        Ok(Outcome::Done) => {}
        Ok(Outcome::Regressed(message)) => eprintln!("error: performance regression: {message}"),
        Err(e) => eprintln!("error: {e}"),
    }
    ExitCode::from(exit_status(&outcome))
}

/// The process exit status, the one rule for every command: 0 success, 3 a performance
/// regression found by the perf gate, and for errors `Error::exit_code` (2 a malformed or
/// out-of-range argument, 1 everything else). clap's own parse errors exit 2 before this.
fn exit_status(outcome: &Result<Outcome, Error>) -> u8 {
    match outcome {
        Ok(Outcome::Done) => 0,
        Ok(Outcome::Regressed(_)) => 3,
        Err(e) => e.exit_code(),
    }
}

fn run(cli: Cli) -> Result<Outcome, Error> {
    let Some(command) = cli.command.filter(|_| !cli.list_devices) else {
        // --list-devices, or (clap requires one otherwise) no subcommand.
        return list_devices();
    };
    match command {
        Command::Info(a) => info(&a),
        Command::Render(a) => render(&a),
        Command::View(a) => view(*a),
        Command::Accuracy(a) => accuracy(&a),
        Command::Bench(a) => bench(&a),
        Command::Compare(a) => compare(&a),
        Command::Fit(a) => fit(a),
    }
}

/// `--list-devices`: every device the loader reports, as JSON on stdout.
fn list_devices() -> Result<Outcome, Error> {
    let devices = Context::list_devices()?;
    println!(
        "{}",
        serde_json::to_string_pretty(&devices)
            .map_err(|e| Error::Internal(format!("device list as JSON: {e}")))?
    );
    Ok(Outcome::Done)
}

fn info(a: &SceneArgs) -> Result<Outcome, Error> {
    let scene = load_scene(a.scene.as_deref(), &a.field)?;
    println!("{}", SceneInfo::of(&scene).to_json());
    Ok(Outcome::Done)
}

fn render(a: &RenderArgs) -> Result<Outcome, Error> {
    let method: Method = a.method.parse()?;
    check_output_dir(&a.out)?;
    let mut scene = load_scene(a.scene.scene.as_deref(), &a.scene.field)?;
    a.viewpoint.apply(&mut scene);
    a.effects.apply(&mut scene);
    let size = a
        .size
        .map(|s| s.0)
        .or(scene.size)
        .unwrap_or(glyphmarch::scene::DEFAULT_SIZE);
    let ctx = open(&a.device)?;
    let mut renderer = Renderer::new(&ctx, &scene, size)?;
    renderer.set_culling(a.cull.cull.0)?;
    renderer.set_orientation_labels(a.labels)?;
    renderer.set_effects(&scene, a.effects.effects())?;
    let camera = scene.camera_or_default();
    let image = renderer.render(method, &camera)?;
    image.save_png_encoded(&a.out, a.encoding.into())?;
    eprintln!(
        "rendered {} ellipsoids and {} cones with {method} at {}x{} to {}",
        renderer.glyph_count(),
        renderer.cone_count(),
        size.0,
        size.1,
        a.out.display()
    );
    drop(renderer);
    check_validation(&ctx)?;
    Ok(Outcome::Done)
}

fn view(a: ViewArgs) -> Result<Outcome, Error> {
    let preset = a.preset;
    let method: Method = a
        .method
        .as_deref()
        .unwrap_or(preset.map_or(DEFAULT_METHOD, |p| p.method()))
        .parse()?;
    let present = a
        .present
        .map(|p| p.0)
        .or(preset.map(|p| p.present()))
        .unwrap_or(PresentMode::Fifo);
    if let Some(screenshot) = &a.screenshot {
        check_output_dir(screenshot)?;
    }
    let mut scene = match preset {
        Some(p) => p.scene()?,
        None => load_scene(a.scene.as_deref(), &a.field)?,
    };
    a.viewpoint.apply(&mut scene);
    a.effects.apply(&mut scene);
    let size = a
        .size
        .map(|s| s.0)
        .or(scene.size)
        .or(preset.map(|p| p.size()))
        .unwrap_or(glyphmarch::scene::DEFAULT_SIZE);
    let validation = a.device.validation_on();
    window::run(window::ViewOptions {
        scene,
        method,
        size,
        present,
        frames: a.frames,
        screenshot: a.screenshot,
        rotate: a.rotate || preset.is_some(),
        labels: a.labels,
        effects: a.effects.effects(),
        cull: a.cull.cull.0,
        script_resizes: a.script_resizes,
        script_keys: a.script_keys,
        validation,
        device: a.device.device,
    })?;
    Ok(Outcome::Done)
}

fn accuracy(a: &AccuracyArgs) -> Result<Outcome, Error> {
    let mut scene = Scene::load(&a.scene)?;
    a.viewpoint.apply(&mut scene);
    a.effects.apply(&mut scene);
    let config = AccuracyConfig {
        methods: a
            .methods
            .split(',')
            .map(str::trim)
            .filter(|m| !m.is_empty())
            .map(|m| m.parse().map(|method| (m.to_string(), method)))
            .collect::<Result<_, _>>()?,
        size: a
            .size
            .map(|s| s.0)
            .or(scene.size)
            .unwrap_or(glyphmarch::scene::DEFAULT_SIZE),
        truth: a.truth.into(),
        timing_frames: a.timing_frames,
        effects: a.effects.effects(),
    };
    let ctx = open(&a.device)?;
    let rows = accuracy::run(&ctx, &scene, &config, &mut |line| {
        eprintln!("accuracy: {line}")
    })?;
    accuracy::report::write_all(&a.out, &rows)?;
    print!("{}", accuracy::report::markdown_table(&rows));
    eprintln!(
        "wrote {}/accuracy.json, accuracy.csv, pareto.svg",
        a.out.display()
    );
    check_validation(&ctx)?;
    Ok(Outcome::Done)
}

fn compare(a: &CompareArgs) -> Result<Outcome, Error> {
    let reference = [bench::compare::load_baseline(&a.baseline)?];
    let runs = a
        .current
        .iter()
        .map(|p| bench::compare::load_baseline(p))
        .collect::<Result<Vec<_>, _>>()?;
    let comparison = bench::compare::compare(&reference, &runs, &a.gate.options())?;
    if let Some(dir) = &a.out {
        bench::report::write_comparison(dir, &comparison)?;
    }
    print!("{}", bench::compare::markdown(&comparison));
    Ok(verdict(&comparison, a.out.as_deref()))
}

fn fit(a: FitArgs) -> Result<Outcome, Error> {
    use glyphmarch::fit::{self, FitOptions, Sigma};
    let sigma = match (a.sigma, a.sigma_from_b0) {
        (Some(s), _) => Sigma::Given(s),
        (None, true) => Sigma::FromB0,
        (None, false) => Sigma::FromResiduals,
    };
    let summary = fit::run(&FitOptions {
        dwi: a.dwi,
        bval: a.bval,
        bvec: a.bvec,
        grad: a.grad,
        mask: a.mask,
        sigma,
        confidence: a.confidence,
        out_prefix: a.out_prefix,
    })?;
    println!("{}", summary.to_json());
    Ok(Outcome::Done)
}

/// The gate's verdict on one comparison: regressed when any cell did.
fn verdict(c: &Comparison, out: Option<&Path>) -> Outcome {
    if c.regressions == 0 {
        return Outcome::Done;
    }
    Outcome::Regressed(format!(
        "{} cell(s) regressed ({}){}",
        c.regressions,
        c.kind,
        out.map(|d| format!(", see {}", d.display()))
            .unwrap_or_default()
    ))
}

/// `glyphmarch bench`: the experiment, then the perf gate when --compare or --ab asks for it.
fn bench(a: &BenchArgs) -> Result<Outcome, Error> {
    let config = bench_config(a)?;
    // Every number in range before a device is opened or anything allocated.
    config.validate()?;
    if a.repeats == 0 {
        return Err(Error::Usage("--repeats must be at least 1".into()));
    }
    let options = a.gate.options();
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
    match (&a.ab, &child_args) {
        (Some(other), Some(args)) => bench_ab(a, other, &this, args, baseline.as_ref(), &options),
        _ => bench_here(a, &config, &this, child_args.as_deref(), baseline, &options),
    }
}

/// The run the options describe: a scene (file, tensor field or both) or generated grids.
fn bench_config(a: &BenchArgs) -> Result<BenchConfig, Error> {
    let scene = match a.scene.as_ref().or(a.field.source()) {
        Some(name) => {
            let mut scene = load_scene(a.scene.as_deref(), &a.field)?;
            if let Some(p) = a.projection {
                scene.set_projection(p);
            }
            if a.light.is_some() {
                scene.light = a.light;
            }
            scene.reaches = scene.reaches.overridden(a.reaches.given());
            Some((name.display().to_string(), scene))
        }
        None => None,
    };
    Ok(BenchConfig {
        methods: Method::parse_list(&a.methods)?,
        counts: a.counts.clone(),
        seconds: a.seconds,
        warmup_frames: a.warmup_frames,
        size: a.size.0,
        scene,
        seed: a.seed,
        rounds: a.rounds,
        progress: !a.quiet,
        frames_per_cell: a.frames,
        cull: a.culling(),
        projection: a.projection,
        effects: a.effects.clone(),
        light: a.light,
        reaches: glyphmarch::scene::effects::EffectReaches::default().overridden(a.reaches.given()),
        ..Default::default()
    })
}

/// `bench --ab`: both builds run as children, interleaved; this process only orchestrates,
/// writes the usual files for this build's first round, and gates.
fn bench_ab(
    a: &BenchArgs,
    other: &Path,
    this: &Path,
    args: &[String],
    baseline: Option<&BenchSummary>,
    options: &GateOptions,
) -> Result<Outcome, Error> {
    let plan = bench::ab::AbPlan {
        other: other.to_path_buf(),
        this: this.to_path_buf(),
        args: args.to_vec(),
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
    let ab = bench::ab::gate(&runs, options)?;
    std::fs::create_dir_all(&a.out).map_err(|e| Error::io(&a.out, e))?;
    // The usual files describe this build's first round; its frames are the child's.
    bench::report::write_all(&a.out, &runs.b[0], &[])?;
    let frames_csv = plan.dir.join("b-0").join("frames.csv");
    std::fs::copy(&frames_csv, a.out.join("frames.csv")).map_err(|e| Error::io(&frames_csv, e))?;
    bench::report::write_named_comparison(&a.out, "ab.json", &ab)?;
    print!("{}", bench::compare::markdown(&ab));
    let mut regressions = ab.regressions;
    if let Some(baseline) = baseline {
        // Timings of another sitting are not comparable; the exact signals are.
        let stored = bench::compare::compare(
            std::slice::from_ref(baseline),
            &runs.b,
            &GateOptions {
                timing: false,
                ..options.clone()
            },
        )?;
        bench::report::write_comparison(&a.out, &stored)?;
        print!("\n{}", bench::compare::markdown(&stored));
        regressions += stored.regressions;
    }
    if regressions == 0 {
        return Ok(Outcome::Done);
    }
    Ok(Outcome::Regressed(format!(
        "{regressions} regression(s) (see {}/ab.json{})",
        a.out.display(),
        if baseline.is_some() {
            ", compare.json"
        } else {
            ""
        }
    )))
}

/// `bench` in this process: the cells (repeated for --compare), instruction counts from a
/// child under callgrind when asked, the result files, and the stored-baseline gate.
fn bench_here(
    a: &BenchArgs,
    config: &BenchConfig,
    this: &Path,
    child_args: Option<&[String]>,
    baseline: Option<BenchSummary>,
    options: &GateOptions,
) -> Result<Outcome, Error> {
    let ctx = open(&a.device)?;
    let mut progress = BarProgress::new(config.progress);
    let repeats = if baseline.is_some() { a.repeats } else { 1 };
    let (mut runs, frames) = bench::compare::run_repeats(
        &ctx,
        config,
        repeats,
        options.normalize_by.as_deref(),
        &mut progress,
    )?;
    if let Some(args) = child_args {
        count_instructions(a, &ctx, this, args, &mut runs[0])?;
    }
    bench::report::write_all(&a.out, &runs[0], &frames)?;
    let Some(baseline) = baseline else {
        print!("{}", bench::report::markdown_table(&runs[0]));
        eprintln!(
            "wrote {}/summary.json, frames.csv, table.md, fps.svg",
            a.out.display()
        );
        check_validation(&ctx)?;
        return Ok(Outcome::Done);
    };
    let comparison = bench::compare::compare(std::slice::from_ref(&baseline), &runs, options)?;
    bench::report::write_comparison(&a.out, &comparison)?;
    print!("{}", bench::compare::markdown(&comparison));
    check_validation(&ctx)?;
    Ok(verdict(&comparison, Some(&a.out)))
}

/// `bench --count-instructions`: the same cells again in a child under callgrind, whose
/// instructions per frame are attached to `summary`.
fn count_instructions(
    a: &BenchArgs,
    ctx: &Context,
    this: &Path,
    args: &[String],
    summary: &mut BenchSummary,
) -> Result<(), Error> {
    let dir = a.out.join("callgrind");
    let mut child = vec!["bench".to_string()];
    child.extend(args.iter().cloned());
    child.extend([
        "--out".into(),
        dir.join("run").display().to_string(),
        "--quiet".into(),
    ]);
    if !a.quiet {
        eprintln!("counting instructions per frame under callgrind (slow: ~50× the frame time)");
    }
    let counted = bench::instructions::count(this, &child, &dir)?;
    let env = bench::instructions::CountEnvironment::current(&ctx.info.driver, &ctx.info.name);
    bench::instructions::attach(summary, &counted, env);
    Ok(())
}

/// The scene file, the command-line tensor field, or the field added to the file's glyphs;
/// its warnings (doubts about the data) go to stderr.
fn load_scene(path: Option<&Path>, field: &FieldArgs) -> Result<Scene, Error> {
    let scene = read_scene(path, field)?;
    for w in scene.warnings() {
        eprintln!("warning: {w}");
    }
    Ok(scene)
}

fn read_scene(path: Option<&Path>, field: &FieldArgs) -> Result<Scene, Error> {
    let spec = field.spec()?;
    match (path, spec) {
        (Some(p), None) => Scene::load(p),
        (Some(p), Some(spec)) => {
            let mut scene = Scene::load(p)?;
            scene.add_tensor_field(&spec, Path::new(""), "command line")?;
            Ok(scene)
        }
        (None, Some(spec)) => Scene::from_tensor_field(&spec),
        (None, None) => Err(Error::Usage(
            "give a scene file, or a tensor field (--evals and --evecs, --tensor, or --dtifit)"
                .into(),
        )),
    }
}

/// Fails before any work when the folder an output file goes into does not exist.
fn check_output_dir(file: &Path) -> Result<(), Error> {
    match file.parent().filter(|d| !d.as_os_str().is_empty()) {
        Some(dir) if !dir.is_dir() => Err(Error::input(dir, "output directory does not exist")),
        _ => Ok(()),
    }
}

fn open(device: &DeviceArgs) -> Result<Arc<Context>, Error> {
    let ctx = Context::new(&ContextOptions {
        device: device.device.clone(),
        validation: device.validation_on(),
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
