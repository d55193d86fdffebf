//! The fuzz harnesses, shared by the cargo-fuzz targets (`fuzz/fuzz_targets/*.rs`, nightly,
//! libFuzzer) and the stable regression test (`tests/fuzz_regressions.rs`), which includes this
//! file with `#[path]`. Each entry point takes the raw input bytes and calls the engine's public
//! functions the way the command-line tool does; it ignores every `Ok` and `Err`, and it must
//! never panic itself: a panic can only come from the engine, and is a finding.
//!
//! Files (the inputs written to disk, small generated NIfTI fixtures) live in one directory per
//! process: `/dev/shm/glyphmarch-fuzz-<pid>` unless [`set_workdir`] chose another first.
//!
//! Two guards keep the fuzzer on parsing and validation rather than on resource use the engine
//! allows on purpose (both skip the input, see [`scene_input_allowed`]): scene entries may only
//! name files by plain name (no directories, so nothing outside the fixture directory, e.g.
//! `../../zero`, is read), and tensor grids may ask for at most [`MAX_FUZZ_GLYPHS`] glyphs
//! together (the engine accepts up to 20 million, which is seconds and gigabytes per input).

use std::path::{Component, Path, PathBuf};
use std::str::FromStr;
use std::sync::OnceLock;

use glam::DVec3;
use glyphmarch::bench::compare::{self, GateOptions};
use glyphmarch::bench::BenchSummary;
use glyphmarch::fit::gradients::GradientTable;
use glyphmarch::fit::{self, volume, FitOptions, Sigma, VoxelFitter};
use glyphmarch::render::culling::{visible_ranges, BrickSorter, Frustum};
use glyphmarch::render::{Culling, Method, SdfSettings, SplatSettings};
use glyphmarch::scene::field::{
    self, Axis, Extent, Frame, NegativePolicy, Normalize, ScaleSpec, SliceSpec, TensorOrder,
};
use glyphmarch::scene::info::SceneInfo;
use glyphmarch::scene::{
    ConeInstance, EllipsoidInstance, FrameConstants, Scene, TensorFieldSpec, DEFAULT_SIZE,
};
use glyphmarch::vk::surface::PresentMode;

/// One target's harness: runs one input, never panics itself.
pub type Harness = fn(&[u8]);

/// The fuzz targets, by name (the names of `fuzz/fuzz_targets/*.rs` and of the folders under
/// `fuzz/regressions/`).
pub const TARGETS: [(&str, Harness); 5] = [
    ("scene_json", scene_json),
    ("nifti", nifti),
    ("bval_bvec", bval_bvec),
    ("method_settings", method_settings),
    ("baseline_json", baseline_json),
];

/// Most glyphs the `tensor_grid` entries of one fuzzed scene may ask for together.
pub const MAX_FUZZ_GLYPHS: u64 = 10_000;

/// Largest image (voxels) the nifti target fits as a diffusion-weighted image.
pub const MAX_FIT_VOXELS: usize = 64;

/// Keys of a `tensor_field` entry that name files.
const PATH_KEYS: [&str; 5] = ["evals", "evecs", "tensor", "mask", "cones"];

static WORKDIR: OnceLock<PathBuf> = OnceLock::new();

/// Chooses the working directory (before the first input); false if one was already chosen.
pub fn set_workdir(dir: PathBuf) -> bool {
    WORKDIR.set(dir).is_ok()
}

/// The per-process working directory (created by [`fixtures`] and [`scratch`]).
pub fn workdir() -> &'static Path {
    WORKDIR.get_or_init(|| {
        let base = if Path::new("/dev/shm").is_dir() {
            PathBuf::from("/dev/shm")
        } else {
            std::env::temp_dir()
        };
        base.join(format!("glyphmarch-fuzz-{}", std::process::id()))
    })
}

/// `workdir()/name`, created; `None` if it cannot be.
fn scratch(name: &str) -> Option<PathBuf> {
    let d = workdir().join(name);
    std::fs::create_dir_all(&d).ok()?;
    Some(d)
}

// ---------------------------------------------------------------------------------------------
// Fixtures: small valid NIfTI images and a gradient table, generated (no files needed)
// ---------------------------------------------------------------------------------------------

/// The generated fixture files (all in `dir`, the base directory of fuzzed scenes).
pub struct Fixtures {
    pub dir: PathBuf,
    /// (2, 2, 2, 6) float32, DIPY order.
    pub tensor: PathBuf,
    /// (2, 2, 2, 1, 6) float32, the NIfTI symmetric-matrix layout, gzip.
    pub tensor5: PathBuf,
    /// (2, 2, 2, 3) float32.
    pub evals: PathBuf,
    /// (2, 2, 2, 3, 3) float32.
    pub evecs: PathBuf,
    /// (2, 2, 2) uint8.
    pub mask: PathBuf,
    /// (2, 2, 2) float32 cone half-angles, with flag values.
    pub cones: PathBuf,
    /// (2, 2, 2, 8) float32 diffusion-weighted signal for `bval`/`bvec`.
    pub dwi: PathBuf,
    pub bval: PathBuf,
    pub bvec: PathBuf,
}

/// Eight voxels' tensors (mm²/s), DIPY order xx, xy, yy, xz, yz, zz: prolate, rotated,
/// isotropic, background, one negative eigenvalue, planar, NaN, extreme anisotropy.
const TENSORS: [[f64; 6]; 8] = [
    [1.7e-3, 0.0, 0.3e-3, 0.0, 0.0, 0.3e-3],
    [0.3e-3, 0.2e-3, 1.7e-3, 0.0, 0.0, 0.3e-3],
    [0.8e-3, 0.0, 0.8e-3, 0.0, 0.0, 0.8e-3],
    [0.0; 6],
    [1.0e-3, 0.0, 0.5e-3, 0.0, 0.0, -0.2e-3],
    [1.2e-3, 0.1e-3, 1.1e-3, 0.0, 0.0, 0.2e-3],
    [f64::NAN, 0.0, 0.5e-3, 0.0, 0.0, 0.5e-3],
    [2.0e-3, 0.0, 1e-9, 0.0, 0.0, 1e-9],
];

/// 2 b = 0 volumes and 6 directions at b = 1000.
const BVALS: [f64; 8] = [0.0, 0.0, 1000.0, 1000.0, 1000.0, 1000.0, 1000.0, 1000.0];
const S: f64 = std::f64::consts::FRAC_1_SQRT_2;
const BVECS: [[f64; 3]; 8] = [
    [0.0, 0.0, 0.0],
    [0.0, 0.0, 0.0],
    [1.0, 0.0, 0.0],
    [0.0, 1.0, 0.0],
    [0.0, 0.0, 1.0],
    [S, S, 0.0],
    [S, 0.0, S],
    [0.0, S, S],
];

/// NIfTI-1 datatype codes used here.
pub const DT_UINT8: i16 = 2;
pub const DT_FLOAT32: i16 = 16;

/// A single-file NIfTI-1 image (`n+1`, little-endian, no extensions, pixdim 2 mm, no sform or
/// qform): the 348-byte header, 4 bytes of extension flag, then `data`.
pub fn nii(dims: &[usize], datatype: i16, bitpix: i16, intent_code: i16, data: &[u8]) -> Vec<u8> {
    let mut h = vec![0u8; 352];
    let put =
        |h: &mut Vec<u8>, at: usize, bytes: &[u8]| h[at..at + bytes.len()].copy_from_slice(bytes);
    put(&mut h, 0, &348i32.to_le_bytes());
    put(&mut h, 38, b"r");
    put(&mut h, 40, &(dims.len().min(7) as i16).to_le_bytes());
    for (i, &d) in dims.iter().take(7).enumerate() {
        put(
            &mut h,
            42 + 2 * i,
            &(d.min(i16::MAX as usize) as i16).to_le_bytes(),
        );
    }
    for i in dims.len().min(7)..7 {
        put(&mut h, 42 + 2 * i, &1i16.to_le_bytes());
    }
    put(&mut h, 68, &intent_code.to_le_bytes());
    put(&mut h, 70, &datatype.to_le_bytes());
    put(&mut h, 72, &bitpix.to_le_bytes());
    put(&mut h, 76, &1f32.to_le_bytes()); // pixdim[0] = qfac
    for k in 1..8 {
        put(
            &mut h,
            76 + 4 * k,
            &(if k <= 3 { 2f32 } else { 1f32 }).to_le_bytes(),
        );
    }
    put(&mut h, 108, &352f32.to_le_bytes()); // vox_offset
    put(&mut h, 112, &1f32.to_le_bytes()); // scl_slope
    put(&mut h, 123, &[2]); // xyzt_units: mm
    put(&mut h, 148, b"glyphmarch fuzz fixture");
    put(&mut h, 344, b"n+1\0");
    h.extend_from_slice(data);
    h
}

fn f32_bytes(values: impl IntoIterator<Item = f64>) -> Vec<u8> {
    values
        .into_iter()
        .flat_map(|v| (v as f32).to_le_bytes())
        .collect()
}

/// The symmetric matrix of DIPY-order components, as rows.
fn dipy_matrix(c: [f64; 6]) -> [[f64; 3]; 3] {
    [[c[0], c[1], c[3]], [c[1], c[2], c[4]], [c[3], c[4], c[5]]]
}

/// S0·exp(−b gᵀDg) for one voxel's tensor (DIPY order) and a gradient table.
fn signal(tensor: [f64; 6], bvals: &[f64], bvecs: &[[f64; 3]], s0: f64) -> Vec<f64> {
    let d = dipy_matrix(tensor);
    bvals
        .iter()
        .zip(bvecs)
        .map(|(&b, g)| {
            let q: f64 = (0..3)
                .map(|i| (0..3).map(|j| g[i] * d[i][j] * g[j]).sum::<f64>())
                .sum();
            s0 * (-b * q).exp()
        })
        .collect()
}

/// Writes the fixtures once per process; `None` if the directory cannot be written.
pub fn fixtures() -> Option<&'static Fixtures> {
    static FIXTURES: OnceLock<Option<Fixtures>> = OnceLock::new();
    FIXTURES.get_or_init(write_fixtures).as_ref()
}

fn write_fixtures() -> Option<Fixtures> {
    let dir = scratch("fixtures")?;
    let nvox = TENSORS.len();
    let write = |name: &str, bytes: &[u8]| -> Option<PathBuf> {
        let p = dir.join(name);
        std::fs::write(&p, bytes).ok()?;
        Some(p)
    };
    // File order: voxel fastest, then component.
    let tensor_data = f32_bytes((0..6).flat_map(|c| TENSORS.iter().map(move |t| t[c])));
    let tensor = write(
        "tensor.nii",
        &nii(&[2, 2, 2, 6], DT_FLOAT32, 32, 0, &tensor_data),
    )?;
    let tensor5 = write(
        "tensor5.nii.gz",
        &gzip_stored(&nii(&[2, 2, 2, 1, 6], DT_FLOAT32, 32, 1005, &tensor_data)),
    )?;
    // Eigen-decompositions written by hand: axis-aligned voxels keep the identity, voxel 1 is
    // turned 90° about z, voxel 6 carries a non-unit column (invalid), voxel 3 is zero.
    let evals_of = [
        [1.7e-3, 0.3e-3, 0.3e-3],
        [1.7e-3, 0.3e-3, 0.3e-3],
        [0.8e-3, 0.8e-3, 0.8e-3],
        [0.0, 0.0, 0.0],
        [1.0e-3, 0.5e-3, -0.2e-3],
        [1.2e-3, 1.1e-3, 0.2e-3],
        [1.0e-3, 0.5e-3, 0.2e-3],
        [2.0e-3, 1e-9, 1e-9],
    ];
    let evecs_of = |v: usize, comp: usize, n: usize| -> f64 {
        match v {
            1 => [[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]][comp][n],
            6 if comp == 0 && n == 0 => 1.5,
            _ => (comp == n) as u8 as f64,
        }
    };
    let evals_data = f32_bytes((0..3).flat_map(|n| evals_of.iter().map(move |e| e[n])));
    let evals = write(
        "evals.nii",
        &nii(&[2, 2, 2, 3], DT_FLOAT32, 32, 0, &evals_data),
    )?;
    let evecs_data =
        f32_bytes((0..3).flat_map(|n| {
            (0..3).flat_map(move |comp| (0..nvox).map(move |v| evecs_of(v, comp, n)))
        }));
    let evecs = write(
        "evecs.nii",
        &nii(&[2, 2, 2, 3, 3], DT_FLOAT32, 32, 0, &evecs_data),
    )?;
    let mask = write(
        "mask.nii",
        &nii(&[2, 2, 2], DT_UINT8, 8, 0, &[1, 1, 1, 0, 1, 1, 0, 1]),
    )?;
    let cones_data = f32_bytes([12.0, 30.0, -1.0, -2.0, 89.0, 95.0, f64::NAN, 0.5]);
    let cones = write(
        "cones.nii",
        &nii(&[2, 2, 2], DT_FLOAT32, 32, 0, &cones_data),
    )?;
    let signals: Vec<Vec<f64>> = TENSORS
        .iter()
        .map(|&t| signal(t, &BVALS, &BVECS, 1000.0))
        .collect();
    let dwi_data = f32_bytes((0..BVALS.len()).flat_map(|t| signals.iter().map(move |s| s[t])));
    let dwi = write(
        "dwi.nii",
        &nii(&[2, 2, 2, BVALS.len()], DT_FLOAT32, 32, 0, &dwi_data),
    )?;
    let bval_text: Vec<String> = BVALS.iter().map(|b| b.to_string()).collect();
    let bval = write("dwi.bval", (bval_text.join(" ") + "\n").as_bytes())?;
    let bvec_text: String = (0..3)
        .map(|i| {
            let row: Vec<String> = BVECS.iter().map(|g| format!("{:.6}", g[i])).collect();
            row.join(" ") + "\n"
        })
        .collect();
    let bvec = write("dwi.bvec", bvec_text.as_bytes())?;
    Some(Fixtures {
        dir,
        tensor,
        tensor5,
        evals,
        evecs,
        mask,
        cones,
        dwi,
        bval,
        bvec,
    })
}

// ---------------------------------------------------------------------------------------------
// gzip without a compressor: deflate "stored" blocks (RFC 1951 §3.2.4) in a gzip member
// (RFC 1952), so that the NIfTI readers see valid gzip streams of the fuzzed bytes.
// ---------------------------------------------------------------------------------------------

const fn crc_table() -> [u32; 256] {
    let mut t = [0u32; 256];
    let mut n = 0;
    while n < 256 {
        let mut c = n as u32;
        let mut k = 0;
        while k < 8 {
            c = if c & 1 != 0 {
                0xEDB8_8320 ^ (c >> 1)
            } else {
                c >> 1
            };
            k += 1;
        }
        t[n] = c;
        n += 1;
    }
    t
}

static CRC_TABLE: [u32; 256] = crc_table();

fn crc32(data: &[u8]) -> u32 {
    let mut c = !0u32;
    for &b in data {
        c = CRC_TABLE[((c ^ b as u32) & 0xff) as usize] ^ (c >> 8);
    }
    !c
}

/// `data` as a gzip member of uncompressed deflate blocks.
pub fn gzip_stored(data: &[u8]) -> Vec<u8> {
    let mut out = Vec::with_capacity(data.len() + data.len() / 65535 * 5 + 23);
    out.extend_from_slice(&[0x1f, 0x8b, 8, 0, 0, 0, 0, 0, 0, 0xff]);
    if data.is_empty() {
        out.extend_from_slice(&[1, 0, 0, 0xff, 0xff]);
    }
    let mut chunks = data.chunks(65535).peekable();
    while let Some(chunk) = chunks.next() {
        out.push(chunks.peek().is_none() as u8);
        let len = chunk.len() as u16;
        out.extend_from_slice(&len.to_le_bytes());
        out.extend_from_slice(&(!len).to_le_bytes());
        out.extend_from_slice(chunk);
    }
    out.extend_from_slice(&crc32(data).to_le_bytes());
    out.extend_from_slice(&(data.len() as u32).to_le_bytes());
    out
}

/// (before, after) the first 0 byte; without one, the whole input twice.
fn split_at_nul(data: &[u8]) -> (&[u8], Option<&[u8]>) {
    match data.iter().position(|&b| b == 0) {
        Some(i) => (&data[..i], Some(&data[i + 1..])),
        None => (data, None),
    }
}

// ---------------------------------------------------------------------------------------------
// scene_json: Scene::from_json_in, then what the renderer does with a scene on the CPU
// ---------------------------------------------------------------------------------------------

/// The two guards of the module docs. Input that is not JSON passes (the engine rejects it).
pub fn scene_input_allowed(text: &str) -> bool {
    let Ok(value) = serde_json::from_str::<serde_json::Value>(text) else {
        return true;
    };
    let Some(glyphs) = value.get("glyphs").and_then(|g| g.as_array()) else {
        return true;
    };
    let mut total: u64 = 0;
    for g in glyphs {
        if let Some(n) = g.get("count").and_then(|c| c.as_u64()) {
            total = total.saturating_add(n);
        }
        for key in PATH_KEYS {
            if let Some(s) = g.get(key).and_then(|p| p.as_str()) {
                let mut parts = Path::new(s).components();
                let plain =
                    matches!(parts.next(), Some(Component::Normal(_))) && parts.next().is_none();
                if !plain {
                    return false;
                }
            }
        }
    }
    total <= MAX_FUZZ_GLYPHS
}

pub fn scene_json(data: &[u8]) {
    // Scene::load reads the file with read_to_string: only UTF-8 reaches the parser.
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    if !scene_input_allowed(text) {
        return;
    }
    let Some(fx) = fixtures() else {
        return;
    };
    if let Ok(scene) = Scene::from_json_in(text, &fx.dir) {
        exercise_scene(&scene);
    }
}

/// The CPU side of `Renderer::with_attachments` and of recording a frame, and `glyphmarch
/// info`: bounds, the brick sort, packed instance records, camera, frame constants, frustum
/// culling.
fn exercise_scene(scene: &Scene) {
    let _ = scene.field_stats();
    let (origin, radius) = scene.bounding_sphere();
    let camera = scene.camera_or_default();
    let size = scene.size.unwrap_or(DEFAULT_SIZE);
    let near = ((camera.eye - origin).length() + radius) * 1e-5;
    let far = (camera.view_depth(origin) + radius).max(near) * (1.0 + 1e-3) + near;
    let _ = FrameConstants::new(
        &camera,
        origin,
        camera.depth_map(near, far),
        size,
        scene.background,
    );
    let frustum = Frustum::new(&camera, size.0 as f64 / size.1 as f64, near);
    // As the renderer fills its instance buffer: every glyph of the stream placed by the
    // brick sorter and packed into `records[slot]` (the renderer indexes the mapped buffer the
    // same way, so a slot out of range would panic there too).
    if let Some(mut sorter) = BrickSorter::new(|| scene.ellipsoid_centers()) {
        let mut records: Vec<Option<EllipsoidInstance>> = vec![None; scene.ellipsoid_count()];
        for e in scene.ellipsoids() {
            let slot = sorter.place(&e);
            records[slot] = Some(EllipsoidInstance::pack(&e, origin));
        }
        let bricks = sorter.finish();
        let _ = visible_ranges(&bricks, &frustum);
    }
    for c in &scene.cones {
        let _ = ConeInstance::pack(c, origin);
    }
    // The bench's camera path turns the camera about the scene.
    let _ = camera.orbit(origin, DVec3::Y, 1.0);
    let _ = SceneInfo::of(scene).to_json();
}

// ---------------------------------------------------------------------------------------------
// nifti: both readers on the bytes as .nii, .nii.gz, gzip-compressed .nii.gz and .hdr/.img,
// then the image in every role of a tensor field and as the input of `glyphmarch fit`
// ---------------------------------------------------------------------------------------------

pub fn nifti(data: &[u8]) {
    let Some(fx) = fixtures() else {
        return;
    };
    let Some(dir) = scratch("nifti") else {
        return;
    };
    let raw_nii = dir.join("in.nii");
    let raw_gz = dir.join("in.nii.gz");
    let gz = dir.join("gz.nii.gz");
    let hdr = dir.join("pair.hdr");
    let img = dir.join("pair.img");
    let (head, tail) = data.split_at(data.len().min(348));
    let written = std::fs::write(&raw_nii, data).is_ok()
        && std::fs::write(&raw_gz, data).is_ok()
        && std::fs::write(&gz, gzip_stored(data)).is_ok()
        && std::fs::write(&hdr, head).is_ok()
        && std::fs::write(&img, tail).is_ok();
    if !written {
        return;
    }
    for p in [&raw_nii, &raw_gz, &gz, &hdr] {
        let _ = field::read_nifti(p);
        let _ = volume::read(p);
    }

    // The image in each role. Only uncompressed input: the roles see the same headers and
    // voxels either way, and instrumented inflate, three times per gzip read, is most of the
    // time an input takes (the reads above cover the gzip paths).
    if data.starts_with(&[0x1f, 0x8b]) {
        return;
    }
    let main = raw_nii;
    let flags = data.last().copied().unwrap_or(0);
    let spec = |f: &dyn Fn(&mut TensorFieldSpec)| {
        let mut s = options_from(flags);
        f(&mut s);
        s
    };
    let p = |x: &PathBuf| Some(x.clone());
    let specs = [
        spec(&|s| s.tensor = p(&main)),
        spec(&|s| {
            s.tensor = p(&main);
            s.order = Some(TensorOrder::Dipy);
        }),
        spec(&|s| {
            s.evals = p(&main);
            s.evecs = p(&fx.evecs);
        }),
        spec(&|s| {
            s.evals = p(&fx.evals);
            s.evecs = p(&main);
        }),
        spec(&|s| {
            s.tensor = p(&fx.tensor);
            s.order = Some(TensorOrder::Dipy);
            s.mask = p(&main);
        }),
        spec(&|s| {
            s.tensor = p(&fx.tensor5);
            s.cones = p(&main);
        }),
    ];
    for s in &specs {
        if let Ok(scene) = Scene::from_tensor_field(s) {
            exercise_scene(&scene);
        }
    }
    let out = dir.join("fit");
    if std::fs::create_dir_all(&out).is_err() {
        return;
    }
    let fit = |dwi: &PathBuf, mask: Option<PathBuf>| {
        let _ = fit::run(&FitOptions {
            dwi: dwi.clone(),
            bval: Some(fx.bval.clone()),
            bvec: Some(fx.bvec.clone()),
            grad: None,
            mask,
            sigma: Sigma::FromResiduals,
            confidence: 0.95,
            out_prefix: out.join("out"),
        });
    };
    // The fit of an image with many voxels is thousands of the same least-squares solves: a
    // few voxels exercise it as well, so larger images only reach its checks.
    let voxels = volume::read(&main).map_or(0, |img| img.spatial_voxels());
    if voxels <= MAX_FIT_VOXELS {
        fit(&main, None);
    }
    fit(&fx.dwi, Some(main.clone()));
}

/// Tensor-field options chosen by the bits of one input byte, so that the fuzzer can reach
/// every policy with every image.
fn options_from(flags: u8) -> TensorFieldSpec {
    let mut s = TensorFieldSpec {
        negative: [
            NegativePolicy::Highlight,
            NegativePolicy::Skip,
            NegativePolicy::Clamp,
            NegativePolicy::Abs,
        ][(flags & 3) as usize],
        ..TensorFieldSpec::default()
    };
    if flags & 4 != 0 {
        s.frame = Frame::World;
    }
    if flags & 8 != 0 {
        s.scale = ScaleSpec {
            normalize: Normalize::Absolute,
            factor: Some(1000.0),
        };
    }
    if flags & 16 != 0 {
        s.min_ratio = Some(0.05);
    }
    if flags & 32 != 0 {
        s.slice = Some(SliceSpec {
            axis: Axis::Z,
            index: 1,
        });
    }
    if flags & 64 != 0 {
        s.isotropic_fa = 0.0;
        s.fa_threshold = Some(0.2);
    }
    if flags & 128 != 0 {
        s.extent = Some(Extent([[0, 1], [1, 1], [0, 0]]));
    }
    s
}

// ---------------------------------------------------------------------------------------------
// bval_bvec: GradientTable::load, the voxel fitter, and `glyphmarch fit` on a matching image
// ---------------------------------------------------------------------------------------------

pub fn bval_bvec(data: &[u8]) {
    let Some(dir) = scratch("bval_bvec") else {
        return;
    };
    let (a, b) = split_at_nul(data);
    let b = b.unwrap_or(a);
    let bval = dir.join("in.bval");
    let bvec = dir.join("in.bvec");
    if std::fs::write(&bval, a).is_err() || std::fs::write(&bvec, b).is_err() {
        return;
    }
    let from_files = GradientTable::load(&bval, &bvec);
    let utf8 = std::str::from_utf8(a).is_ok() && std::str::from_utf8(b).is_ok();
    let table = if utf8 {
        from_files
    } else {
        // load() stops at invalid UTF-8; parse() sees what a lossy reader would pass it.
        GradientTable::parse(
            &String::from_utf8_lossy(a),
            &bval,
            &String::from_utf8_lossy(b),
            &bvec,
        )
    };
    let Ok(t) = table else {
        return;
    };
    let n = t.len();
    let _ = (t.is_empty(), t.b0_volumes(), t.b_max());
    for i in 0..n {
        let _ = (t.is_b0(i), t.effective_b(i));
    }
    let _ = t.check_volumes(n, &bval, &bval);
    let Some(fitter) = VoxelFitter::new(&t, 0.95) else {
        return;
    };
    let bvecs: Vec<[f64; 3]> = t.bvecs.iter().map(|g| g.to_array()).collect();
    let bvals: Vec<f64> = (0..n).map(|i| t.effective_b(i)).collect();
    let signals: Vec<Vec<f64>> = TENSORS[..3]
        .iter()
        .map(|&d| signal(d, &bvals, &bvecs, 1000.0))
        .collect();
    for s in &signals {
        let _ = fitter.fit(s);
    }
    let _ = fitter.fit(&vec![1.0; n]);
    // The whole command, on a 3 × 1 × 1 image of those signals.
    if !utf8 || n > 256 {
        return;
    }
    let dwi = dir.join("dwi.nii");
    let values = f32_bytes((0..n).flat_map(|k| signals.iter().map(move |s| s[k])));
    if std::fs::write(&dwi, nii(&[3, 1, 1, n], DT_FLOAT32, 32, 0, &values)).is_err() {
        return;
    }
    let out = dir.join("fit");
    if std::fs::create_dir_all(&out).is_err() {
        return;
    }
    let _ = fit::run(&FitOptions {
        dwi,
        bval: Some(bval),
        bvec: Some(bvec),
        grad: None,
        mask: None,
        sigma: Sigma::Given(10.0),
        confidence: 0.95,
        out_prefix: out.join("out"),
    });
}

// ---------------------------------------------------------------------------------------------
// method_settings: every setting-string parser of the command line
// ---------------------------------------------------------------------------------------------

/// Set `GLYPHMARCH_FUZZ_STRICT=1` to also assert that every parsed method's name parses back
/// to the same method (off by default: then this harness cannot panic).
fn strict() -> bool {
    static STRICT: OnceLock<bool> = OnceLock::new();
    *STRICT.get_or_init(|| std::env::var_os("GLYPHMARCH_FUZZ_STRICT").is_some_and(|v| v == "1"))
}

pub fn method_settings(data: &[u8]) {
    let s = String::from_utf8_lossy(data);
    let s = s.as_ref();
    if let Ok(m) = Method::from_str(s) {
        check_method(m);
    }
    if let Ok(list) = Method::parse_list(s) {
        for m in list {
            check_method(m);
        }
    }
    if let Ok(x) = SdfSettings::parse(s) {
        let _ = (x.label(), x.march_label());
    }
    if let Ok(x) = SplatSettings::parse(s) {
        let _ = x.label();
    }
    let _ = compare::parse_tolerance(s);
    let _ = Culling::parse(s).map(|c| c.name());
    let _ = PresentMode::from_str(s);
    let _ = TensorOrder::from_str(s);
    let _ = NegativePolicy::from_str(s);
    let _ = Frame::from_str(s);
    let _ = SliceSpec::from_str(s);
    let _ = Extent::from_str(s);
    let _ = ScaleSpec::from_str(s);
}

fn check_method(m: Method) {
    let name = m.name();
    let _ = (m.proxy(), m.to_string());
    let back = Method::from_str(&name);
    if strict() {
        match back {
            Ok(b) if b == m => {}
            other => panic!("strict: {m:?} is named {name:?}, which parses as {other:?}"),
        }
    }
}

// ---------------------------------------------------------------------------------------------
// baseline_json: compare::load_baseline, then what `glyphmarch compare` does with summaries
// ---------------------------------------------------------------------------------------------

pub fn baseline_json(data: &[u8]) {
    let Some(dir) = scratch("baseline_json") else {
        return;
    };
    // Before the first 0 byte: the baseline; after it: the run compared with it (else the
    // baseline again).
    let (a, b) = split_at_nul(data);
    let base_path = dir.join("baseline.json");
    if std::fs::write(&base_path, a).is_err() {
        return;
    }
    let Ok(base) = compare::load_baseline(&base_path) else {
        return;
    };
    let run = b
        .and_then(|b| {
            let run_path = dir.join("run.json");
            std::fs::write(&run_path, b).ok()?;
            compare::load_baseline(&run_path).ok()
        })
        .unwrap_or_else(|| base.clone());
    exercise_summaries(&base, &run);
    exercise_summaries(&run, &base);
}

fn exercise_summaries(base: &BenchSummary, run: &BenchSummary) {
    let _ = compare::check_figures(base);
    let _ = serde_json::to_string(base);
    let mut options = vec![
        GateOptions::default(),
        GateOptions {
            timing: false,
            ..GateOptions::default()
        },
        GateOptions {
            tolerance: 0.0,
            instructions_tolerance: 0.0,
            kind: "A/B".into(),
            ..GateOptions::default()
        },
    ];
    for c in run.cells.iter().take(2) {
        options.push(GateOptions {
            normalize_by: Some(c.method.clone()),
            ..GateOptions::default()
        });
    }
    let reference = std::slice::from_ref(base);
    let current = [run.clone(), run.clone(), run.clone()];
    for o in &options {
        for (r, c) in [(reference, &current[..1]), (reference, &current[..])] {
            if let Ok(cmp) = compare::compare(r, c, o) {
                let _ = compare::markdown(&cmp);
                let _ = serde_json::to_string(&cmp);
            }
        }
    }
    // An A/B sitting: as many reference runs as current ones, paired in order.
    let pair = [base.clone(), run.clone()];
    let swapped = [run.clone(), base.clone()];
    if let Ok(cmp) = compare::compare(&pair, &swapped, &GateOptions::default()) {
        let _ = compare::markdown(&cmp);
    }
}
