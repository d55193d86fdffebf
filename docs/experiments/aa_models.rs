//! An experiment, not part of the build (README, "Antialiasing": what would cut its cost):
//! the error on the silhouette pixels, against the 64-ray reference, of cheaper antialiasing
//! models, on the CPU in f64. The pixel's regions are the glyph its centre sees (the "front")
//! and the rest; "exact coverage" is the 64 rays' (an oracle for an analytic coverage).
//!
//! Run: copy to tests/aa_models.rs, add to engine/Cargo.toml
//!     [[test]]
//!     name = "aa_models"
//!     path = "../tests/aa_models.rs"
//! then `SPIKE_SCENE=$PWD/docs/scenes/aa_two.json SPIKE_N=8 cargo test --release -p
//! glyphmarch-engine --test aa_models -- --nocapture` (SPIKE_SIZE=S renders S×S instead of
//! the scene's size).
use glam::DVec3;
use glyphmarch::accuracy::antialiasing::{reference_offsets, shade};
use glyphmarch::accuracy::exact::{intersect, normal, TiledScene};
use glyphmarch::Scene;

#[test]
fn aa_models() {
    let path = std::env::var("SPIKE_SCENE").unwrap();
    let scene = Scene::load(std::path::Path::new(&path)).unwrap();
    let size: (u32, u32) = {
        let s = std::env::var("SPIKE_SIZE").unwrap_or("0".into());
        let v: u32 = s.parse().unwrap();
        if v == 0 {
            scene.size.unwrap_or((500, 500))
        } else {
            (v, v)
        }
    };
    let camera = scene.camera_or_default();
    let near = 1e-3 * scene.bounding_sphere().1;
    let tiled = TiledScene::new(&scene, &camera, size, near);
    let (f, _, _) = camera.basis();
    let bg = scene.background.map(|x| x as f64);
    let colors: Vec<[f64; 3]> = tiled
        .ellipsoids()
        .iter()
        .map(|e| {
            let c = e.color;
            [c.x, c.y, c.z].map(|x| (x.clamp(0.0, 1.0) * 255.0).round() as f64 / 255.0)
        })
        .collect();
    let offsets = reference_offsets(8);
    let (w, h) = size;
    let mut errs: Vec<Vec<f64>> = vec![Vec::new(); 8];
    let nsamp: u32 = std::env::var("SPIKE_N")
        .map(|s| s.parse().unwrap())
        .unwrap_or(8);
    let hammersley: Vec<(f64, f64)> = (0..nsamp)
        .map(|i| {
            (
                (i as f64 + 0.5) / nsamp as f64 - 0.5,
                (i.reverse_bits() as f64) * 2.3283064e-10 + 0.5 / nsamp as f64 - 0.5,
            )
        })
        .collect();
    for j in 0..h {
        for i in 0..w {
            let ray = |dx: f64, dy: f64| {
                let (o, d) = camera.pixel_ray(i as f64 + dx, j as f64 + dy, w, h);
                (o, d, tiled.nearest((i, j), o, d, near / d.dot(f)))
            };
            let col = |hit: Option<(f64, u32, DVec3, f64)>, d: DVec3| match hit {
                Some((_, g, n, _)) => shade(colors[g as usize], n, -d, bg),
                None => bg,
            };
            let rays: Vec<_> = offsets
                .iter()
                .map(|&(dx, dy)| {
                    let (o, d, hit) = ray(dx, dy);
                    (dx, dy, o, d, hit)
                })
                .collect();
            let ids: Vec<Option<u32>> = rays.iter().map(|r| r.4.map(|h| h.1)).collect();
            if ids.iter().all(|x| *x == ids[0]) {
                continue;
            }
            let mut truth = [0.0; 3];
            for r in &rays {
                let c = col(r.4, r.3);
                for k in 0..3 {
                    truth[k] += c[k] / 64.0;
                }
            }
            let err = |c: [f64; 3]| {
                (0..3)
                    .map(|k| (255.0 * (c[k] - truth[k])).abs())
                    .fold(0.0, f64::max)
            };
            // M0: the centre ray.
            let (_, dc, hc) = ray(0.0, 0.0);
            errs[0].push(err(col(hc, dc)));
            // Regions: the glyph at the centre (or the most covering glyph) vs the rest.
            let front = hc
                .map(|h| h.1)
                .or_else(|| ids.iter().flatten().next().copied());
            let in_front: Vec<bool> = ids.iter().map(|x| *x == front).collect();
            let alpha = in_front.iter().filter(|&&b| b).count() as f64 / 64.0;
            let centroid = |sel: bool| {
                let (mut sx, mut sy, mut n) = (0.0, 0.0, 0.0);
                for (r, &b) in rays.iter().zip(&in_front) {
                    if b == sel {
                        sx += r.0;
                        sy += r.1;
                        n += 1.0;
                    }
                }
                (sx / n, sy / n)
            };
            // The front glyph shaded at a point of the pixel: its own surface (extrapolated
            // past its silhouette by the nearest point on it along the ray: closest approach).
            let front_color = |dx: f64, dy: f64| {
                let (o, d) = camera.pixel_ray(i as f64 + dx, j as f64 + dy, w, h);
                let g = front.unwrap() as usize;
                if g >= tiled.ellipsoids().len() {
                    return col(ray(dx, dy).2, d);
                }
                let e = &tiled.ellipsoids()[g];
                match intersect(e, o, d, near / d.dot(f)) {
                    Some(t) => shade(colors[g], normal(e, o + t * d), -d, bg),
                    None => {
                        // Closest approach of the ray to the glyph in its unit frame, on its surface.
                        let to = |v: DVec3| {
                            DVec3::new(v.dot(e.axes[0]), v.dot(e.axes[1]), v.dot(e.axes[2]))
                                / e.radii
                        };
                        let (uo, ud) = (to(o - e.center), to(d));
                        let s = -uo.dot(ud) / ud.dot(ud);
                        let foot = (uo + s * ud).normalize();
                        let p = e.center
                            + e.axes[0] * foot.x * e.radii.x
                            + e.axes[1] * foot.y * e.radii.y
                            + e.axes[2] * foot.z * e.radii.z;
                        shade(colors[g], normal(e, p), -d, bg)
                    }
                }
            };
            let mix =
                |a: [f64; 3], b: [f64; 3]| [0, 1, 2].map(|k| alpha * a[k] + (1.0 - alpha) * b[k]);
            let rest_at = |(x, y): (f64, f64)| {
                let (_, d, hit) = ray(x, y);
                col(hit, d)
            };
            let (fc, rc) = (centroid(true), centroid(false));
            // M1: exact coverage, both regions shaded at the pixel centre (front extrapolated).
            let rest_centre = if hc.map(|h| h.1) == front {
                rest_at(rc)
            } else {
                col(hc, dc)
            };
            errs[1].push(err(mix(front_color(0.0, 0.0), rest_centre)));
            // M2: exact coverage, each region shaded once at its centroid.
            errs[2].push(err(mix(front_color(fc.0, fc.1), rest_at(rc))));
            // M3: front at its centroid, the rest exact (oracle): the front's shading alone.
            let mut rest_mean = [0.0f64; 3];
            let mut nr: f64 = 0.0;
            for (r, &b) in rays.iter().zip(&in_front) {
                if !b {
                    let c = col(r.4, r.3);
                    for k in 0..3 {
                        rest_mean[k] += c[k];
                    }
                    nr += 1.0;
                }
            }
            let rest_mean = rest_mean.map(|x| x / nr.max(1.0));
            errs[3].push(err(mix(front_color(fc.0, fc.1), rest_mean)));
            // M4: front with 2 samples (centroids of its covered rays' halves along x), rest once.
            let half = |lo: bool| {
                let mut v: Vec<_> = rays
                    .iter()
                    .zip(&in_front)
                    .filter(|(_, &b)| b)
                    .map(|(r, _)| (r.0, r.1))
                    .collect();
                v.sort_by(|a, b| (a.0 + a.1).total_cmp(&(b.0 + b.1)));
                let m = v.len() / 2;
                let part = if lo { &v[..m.max(1)] } else { &v[m..] };
                let n = part.len() as f64;
                (
                    part.iter().map(|p| p.0).sum::<f64>() / n,
                    part.iter().map(|p| p.1).sum::<f64>() / n,
                )
            };
            let (a, b) = (half(true), half(false));
            let (ca, cb) = (front_color(a.0, a.1), front_color(b.0, b.1));
            errs[4].push(err(mix(
                [0, 1, 2].map(|k| 0.5 * (ca[k] + cb[k])),
                rest_at(rc),
            )));
            // M5: the same with the rest's centroid sample replaced by the exact rest (oracle).
            errs[5].push(err(mix(
                [0, 1, 2].map(|k| 0.5 * (ca[k] + cb[k])),
                rest_mean,
            )));
            // M6: the device's N samples: each sample's nearest hit found (no shading), the
            // front's samples shaded once at their centroid, the others' once at theirs.
            let hs: Vec<_> = hammersley
                .iter()
                .map(|&(dx, dy)| (dx, dy, ray(dx, dy).2.map(|h| h.1)))
                .collect();
            let fs: Vec<_> = hs.iter().filter(|h| h.2 == front).collect();
            let rs: Vec<_> = hs.iter().filter(|h| h.2 != front).collect();
            let a6 = fs.len() as f64 / hs.len() as f64;
            let cen = |v: &[&(f64, f64, Option<u32>)]| {
                (
                    v.iter().map(|p| p.0).sum::<f64>() / v.len() as f64,
                    v.iter().map(|p| p.1).sum::<f64>() / v.len() as f64,
                )
            };
            let c_f = if fs.is_empty() {
                [0.0; 3]
            } else {
                let c = cen(&fs);
                front_color(c.0, c.1)
            };
            let c_r = if rs.is_empty() {
                [0.0; 3]
            } else {
                rest_at(cen(&rs))
            };
            errs[6].push(err([0, 1, 2].map(|k| a6 * c_f[k] + (1.0 - a6) * c_r[k])));
            // M7: the device's design now: N shaded samples.
            let mut m7 = [0.0; 3];
            for &(dx, dy) in &hammersley {
                let (_, d, hit) = ray(dx, dy);
                let c = col(hit, d);
                for k in 0..3 {
                    m7[k] += c[k] / nsamp as f64;
                }
            }
            errs[7].push(err(m7));
        }
    }
    let names = [
        "M0 centre ray",
        "M1 coverage, centre shading",
        "M2 coverage, 1 sample per region at centroids",
        "M3 front at centroid, rest exact",
        "M4 front 2 samples, rest 1",
        "M5 front 2 samples, rest exact",
        "M6 N hit tests, 1 shading per region at their centroids",
        "M7 N shaded samples (device now)",
    ];
    for (n, e) in names.iter().zip(&errs) {
        let mean = e.iter().sum::<f64>() / e.len() as f64;
        eprintln!(
            "{n}: mean {mean:.2}/255 over {} px (ratio to M0 {:.2})",
            e.len(),
            (errs[0].iter().sum::<f64>() / errs[0].len() as f64) / mean
        );
    }
}
