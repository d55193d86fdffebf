//! The engine as a library: a few ellipsoids, rendered headless to a PNG with the paper's SDF
//! method. `cargo run -p glyphmarch-engine --example ellipsoids_to_png -- out.png`
//! (lavapipe is enough: `apt-get install mesa-vulkan-drivers`).

use glam::{DVec3, Vec3};
use glyphmarch::{Camera, Context, ContextOptions, Ellipsoid, Method, Renderer, Scene};

fn main() -> glyphmarch::Result<()> {
    let out = std::env::args()
        .nth(1)
        .unwrap_or_else(|| "ellipsoids.png".into());
    // A row of ellipsoids from sphere to needle, principal axis along x.
    let mut scene = Scene::from_json(r#"{"glyphs": []}"#)?;
    for i in 0..5 {
        scene.listed.push(Ellipsoid {
            center: DVec3::new(2.2 * i as f64 - 4.4, 0.0, 0.0),
            axes: [DVec3::X, DVec3::Y, DVec3::Z],
            radii: DVec3::new(1.0, 1.0 / (1 + i) as f64, 0.6 / (1 + i) as f64),
            color: Vec3::new(0.9, 0.5 + 0.1 * i as f32, 0.2),
        });
    }
    let camera = Camera::new(DVec3::new(0.0, 3.0, 12.0), DVec3::ZERO, DVec3::Y, 40.0)?;
    let ctx = Context::new(&ContextOptions::default())?;
    let mut renderer = Renderer::new(&ctx, &scene, (640, 320))?;
    let image = renderer.render(Method::Sdf(Default::default()), &camera)?;
    image.save_png(std::path::Path::new(&out))?;
    println!(
        "{} glyphs on {} -> {out}",
        renderer.glyph_count(),
        ctx.info.name
    );
    Ok(())
}
