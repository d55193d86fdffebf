//! View-frustum culling by bricks: glyphs are stored in spatial bricks (contiguous instance
//! ranges), and each frame only the bricks whose bounding sphere meets the frustum are drawn.
//! No per-frame uploads: a visible brick is a `firstInstance` range of the one buffer.

use glam::DVec3;

use crate::scene::camera::Projection;
use crate::scene::{Camera, Ellipsoid};

/// A contiguous range of instances whose glyphs lie in one cell of a coarse grid.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Brick {
    /// First instance of the brick in the instance buffer.
    pub first: u32,
    /// Number of instances in it.
    pub count: u32,
    /// Bounding sphere of the brick's glyphs (world).
    pub center: DVec3,
    /// Radius of that bounding sphere.
    pub radius: f64,
    /// Largest semi-axis among its glyphs (for level of detail).
    pub max_glyph_radius: f64,
}

/// Glyphs per brick the grid aims for: small enough to cull finely, large enough that a
/// million glyphs stay a few thousand draws at most.
const TARGET_PER_BRICK: usize = 512;

/// Places a stream of glyphs into bricks without holding the stream: a counting sort by the
/// cell of each glyph's centre. [`BrickSorter::new`] walks the centres twice (their bounds, then
/// how many fall in each cell); [`place`](BrickSorter::place) then gives each glyph, in stream
/// order, its slot in the brick-ordered buffer and [`finish`](BrickSorter::finish) the bricks.
/// Within a brick, glyphs keep their stream order (what a stable sort by cell gives).
pub struct BrickSorter {
    lo: DVec3,
    extent: DVec3,
    side: usize,
    /// Next free slot per cell.
    cursor: Vec<u32>,
    /// First slot per cell.
    start: Vec<u32>,
    /// Bounds and largest semi-axis of each cell's glyphs so far.
    cell: Vec<Option<(DVec3, DVec3, f64)>>,
}

impl BrickSorter {
    /// `centers` makes the stream's centres, in order (called twice). `None` for no glyphs.
    pub fn new<I: Iterator<Item = DVec3>>(centers: impl Fn() -> I) -> Option<Self> {
        let (lo, hi, n) = centers().fold(None, |acc: Option<(DVec3, DVec3, usize)>, c| {
            Some(match acc {
                None => (c, c, 1),
                Some((lo, hi, n)) => (lo.min(c), hi.max(c), n + 1),
            })
        })?;
        let cells = n.div_ceil(TARGET_PER_BRICK).max(1);
        let side = (cells as f64).cbrt().ceil().max(1.0) as usize;
        let extent = (hi - lo).max(DVec3::splat(1e-300));
        let mut sorter = BrickSorter {
            lo,
            extent,
            side,
            cursor: vec![0; side * side * side],
            start: Vec::new(),
            cell: vec![None; side * side * side],
        };
        for c in centers() {
            let k = sorter.cell_of(c);
            sorter.cursor[k] += 1;
        }
        let mut first = 0u32;
        for c in sorter.cursor.iter_mut() {
            let count = *c;
            *c = first;
            first += count;
        }
        sorter.start = sorter.cursor.clone();
        Some(sorter)
    }

    fn cell_of(&self, p: DVec3) -> usize {
        let side = self.side;
        let q = ((p - self.lo) / self.extent * side as f64).floor();
        let c = |x: f64| (x.max(0.0) as usize).min(side - 1);
        c(q.x) + side * (c(q.y) + side * c(q.z))
    }

    /// The slot of the next glyph of the stream (the same stream as the centres).
    pub fn place(&mut self, g: &Ellipsoid) -> usize {
        let k = self.cell_of(g.center);
        let slot = self.cursor[k];
        self.cursor[k] += 1;
        let (lo, hi) = g.bounds();
        let r = g.radii.max_element();
        self.cell[k] = Some(match self.cell[k] {
            None => (lo, hi, 0.0f64.max(r)),
            Some((a, b, m)) => (a.min(lo), b.max(hi), m.max(r)),
        });
        slot as usize
    }

    /// The bricks, in cell order: one per cell that holds glyphs.
    pub fn finish(self) -> Vec<Brick> {
        (0..self.cell.len())
            .filter_map(|k| {
                let (blo, bhi, max_r) = self.cell[k]?;
                Some(Brick {
                    first: self.start[k],
                    count: self.cursor[k] - self.start[k],
                    center: (blo + bhi) * 0.5,
                    radius: ((bhi - blo) * 0.5).length(),
                    max_glyph_radius: max_r,
                })
            })
            .collect()
    }
}

/// Sorts glyphs into bricks. Returns the new order (indices into `glyphs`) and the bricks.
pub fn build_bricks(glyphs: &[Ellipsoid]) -> (Vec<usize>, Vec<Brick>) {
    let Some(mut sorter) = BrickSorter::new(|| glyphs.iter().map(|g| g.center)) else {
        return (Vec::new(), Vec::new());
    };
    let mut order = vec![0; glyphs.len()];
    for (i, g) in glyphs.iter().enumerate() {
        order[sorter.place(g)] = i;
    }
    (order, sorter.finish())
}

/// The four side planes and the near plane of a camera's frustum (no far plane: the
/// perspective projection is infinite, and the orthographic far plane lies beyond the scene).
pub struct Frustum {
    eye: DVec3,
    forward: DVec3,
    near: f64,
    /// Outward unit normals of the side planes and their distances from the eye: through the
    /// eye (perspective, 0) or parallel to the view direction (orthographic, half the view's
    /// width or height).
    sides: [(DVec3, f64); 4],
}

impl Frustum {
    /// The frustum of `camera` at aspect ratio width/height, from `near` on (no far plane).
    pub fn new(camera: &Camera, aspect: f64, near: f64) -> Self {
        let (f, r, u) = camera.basis();
        let sides = match camera.projection {
            Projection::Perspective => {
                let ty = (camera.fov_y_deg.to_radians() * 0.5).tan();
                let tx = ty * aspect;
                [
                    ((r - f * tx).normalize(), 0.0),
                    ((-r - f * tx).normalize(), 0.0),
                    ((u - f * ty).normalize(), 0.0),
                    ((-u - f * ty).normalize(), 0.0),
                ]
            }
            Projection::Orthographic => {
                let hy = 0.5 * camera.ortho_height();
                let hx = hy * aspect;
                [(r, hx), (-r, hx), (u, hy), (-u, hy)]
            }
        };
        Frustum {
            eye: camera.eye,
            forward: f,
            near,
            sides,
        }
    }

    /// Whether a sphere may show (conservative: never false for a visible one).
    pub fn sphere_visible(&self, center: DVec3, radius: f64) -> bool {
        let v = center - self.eye;
        if v.dot(self.forward) < self.near - radius {
            return false;
        }
        self.sides.iter().all(|(n, d)| v.dot(*n) - d <= radius)
    }

    /// Distance from the eye to the nearest point of a sphere (0 inside it).
    pub fn distance(&self, center: DVec3, radius: f64) -> f64 {
        ((center - self.eye).length() - radius).max(0.0)
    }
}

/// Visible bricks merged into maximal runs of consecutive instances.
pub fn visible_ranges(bricks: &[Brick], frustum: &Frustum) -> Vec<(u32, u32)> {
    let mut out: Vec<(u32, u32)> = Vec::new();
    for b in bricks
        .iter()
        .filter(|b| frustum.sphere_visible(b.center, b.radius))
    {
        match out.last_mut() {
            Some((first, count)) if *first + *count == b.first => *count += b.count,
            _ => out.push((b.first, b.count)),
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scene::TensorGrid;

    #[test]
    fn bricks_partition_the_glyphs() {
        let g = TensorGrid {
            count: 5000,
            seed: 1,
            spacing: 1.0,
            scale: 0.9,
            center: DVec3::ZERO,
        }
        .generate();
        let (order, bricks) = build_bricks(&g);
        let mut seen = order.clone();
        seen.sort_unstable();
        assert_eq!(seen, (0..5000).collect::<Vec<_>>());
        assert_eq!(bricks.iter().map(|b| b.count).sum::<u32>(), 5000);
        for b in &bricks {
            for &i in &order[b.first as usize..(b.first + b.count) as usize] {
                let (lo, hi) = g[i].bounds();
                for corner in [lo, hi] {
                    assert!((corner - b.center).length() <= b.radius + 1e-9);
                }
            }
        }
    }

    #[test]
    fn frustum_keeps_what_is_in_front_and_drops_what_is_behind() {
        let cam = Camera::new(DVec3::new(0.0, 0.0, 10.0), DVec3::ZERO, DVec3::Y, 40.0).unwrap();
        let f = Frustum::new(&cam, 1.0, 0.01);
        assert!(f.sphere_visible(DVec3::ZERO, 1.0));
        assert!(!f.sphere_visible(DVec3::new(0.0, 0.0, 20.0), 1.0));
        // Off to the side: x = 10 at distance 10 is 45° out, the half-angle is 20°.
        assert!(!f.sphere_visible(DVec3::new(10.0, 0.0, 0.0), 1.0));
        // A big sphere reaching into view is kept.
        assert!(f.sphere_visible(DVec3::new(10.0, 0.0, 0.0), 8.0));
        // The eye inside a sphere: kept.
        assert!(f.sphere_visible(DVec3::new(0.0, 0.0, 10.0), 0.5));
    }

    /// Orthographic: the sides are parallel planes half the view's size from the axis, so a
    /// sphere's visibility does not depend on its depth.
    #[test]
    fn orthographic_frustum_is_a_box() {
        let cam = Camera::new(DVec3::new(0.0, 0.0, 10.0), DVec3::ZERO, DVec3::Y, 40.0)
            .unwrap()
            .with_projection(Projection::Orthographic);
        let half = 0.5 * cam.ortho_height(); // 3.64 at aspect 1
        let f = Frustum::new(&cam, 1.0, 0.01);
        for z in [9.0, 0.0, -50.0] {
            assert!(f.sphere_visible(DVec3::new(half + 0.9, 0.0, z), 1.0));
            assert!(!f.sphere_visible(DVec3::new(half + 1.1, 0.0, z), 1.0));
            assert!(!f.sphere_visible(DVec3::new(0.0, -half - 1.1, z), 1.0));
        }
        // Behind the eye's plane: dropped, however close to the axis.
        assert!(!f.sphere_visible(DVec3::new(0.0, 0.0, 12.0), 1.0));
        // Perspective keeps x = half + 0.9 at z = 0 (the half-angle reaches 3.64) but not far
        // nearer the eye, where the orthographic view still shows it.
        let p = Frustum::new(&cam.with_projection(Projection::Perspective), 1.0, 0.01);
        assert!(!p.sphere_visible(DVec3::new(half + 1.5, 0.0, 8.0), 1.0));
        assert!(f.sphere_visible(DVec3::new(half + 0.5, 0.0, 8.0), 1.0));
    }
}
