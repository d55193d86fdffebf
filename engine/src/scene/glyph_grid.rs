//! A uniform grid of glyph indices, built once per scene when an effect asks for it: every
//! glyph is listed in each cell its bounding sphere, grown by a reach, overlaps, so the glyphs
//! that can matter near a point are found from that point's cell (README, "Effects").

use std::collections::HashMap;

use glam::DVec3;

/// Glyphs whose grown sphere covers more cells than this are kept in one list every query
/// sees (a huge glyph among small ones must not fill millions of cells).
const MAX_CELLS_PER_GLYPH: i64 = 4096;

/// Glyph spheres (centre, radius) indexed by cell.
pub struct GlyphGrid {
    cell: f64,
    reach: f64,
    cells: HashMap<[i64; 3], Vec<u32>>,
    everywhere: Vec<u32>,
    spheres: Vec<(DVec3, f64)>,
}

impl GlyphGrid {
    /// The grid of `spheres` (centre, bounding radius), each grown by `reach`, in cells of side
    /// `cell` (> 0).
    pub fn new(spheres: Vec<(DVec3, f64)>, reach: f64, cell: f64) -> Self {
        let mut cells: HashMap<[i64; 3], Vec<u32>> = HashMap::new();
        let mut everywhere = Vec::new();
        for (i, &(c, r)) in spheres.iter().enumerate() {
            let grow = r + reach;
            let lo = ((c - DVec3::splat(grow)) / cell).floor();
            let hi = ((c + DVec3::splat(grow)) / cell).floor();
            let span = (hi - lo + DVec3::ONE).max(DVec3::ONE);
            if !span.is_finite() || span.x * span.y * span.z > MAX_CELLS_PER_GLYPH as f64 {
                everywhere.push(i as u32);
                continue;
            }
            let (lo, hi) = (lo.as_i64vec3(), hi.as_i64vec3());
            for z in lo.z..=hi.z {
                for y in lo.y..=hi.y {
                    for x in lo.x..=hi.x {
                        cells.entry([x, y, z]).or_default().push(i as u32);
                    }
                }
            }
        }
        GlyphGrid {
            cell,
            reach,
            cells,
            everywhere,
            spheres,
        }
    }

    /// Every glyph whose grown sphere may contain a point of the box `lo..=hi` (a superset,
    /// sorted, each once).
    pub fn candidates_in_box(&self, lo: DVec3, hi: DVec3) -> Vec<u32> {
        let mut out = self.everywhere.clone();
        let (a, b) = ((lo / self.cell).floor(), (hi / self.cell).floor());
        let span = b - a + DVec3::ONE;
        if !span.is_finite() || span.x * span.y * span.z > self.cells.len() as f64 {
            for list in self.cells.values() {
                out.extend_from_slice(list);
            }
        } else {
            let (a, b) = (a.as_i64vec3(), b.as_i64vec3());
            for z in a.z..=b.z {
                for y in a.y..=b.y {
                    for x in a.x..=b.x {
                        if let Some(list) = self.cells.get(&[x, y, z]) {
                            out.extend_from_slice(list);
                        }
                    }
                }
            }
        }
        out.sort_unstable();
        out.dedup();
        out
    }

    /// The glyphs whose grown sphere contains `x`.
    pub fn containing(&self, x: DVec3) -> impl Iterator<Item = u32> + '_ {
        let key = (x / self.cell).floor().as_i64vec3().to_array();
        self.cells
            .get(&key)
            .map(|v| v.as_slice())
            .unwrap_or(&[])
            .iter()
            .chain(self.everywhere.iter())
            .copied()
            .filter(move |&i| {
                let (c, r) = self.spheres[i as usize];
                (x - c).length() <= r + self.reach
            })
    }

    /// The grid of `spheres` grown by `reach`, its cells twice the median radius plus the
    /// reach (a few glyphs per cell in a dense field).
    pub fn with_median_cells(spheres: Vec<(DVec3, f64)>, reach: f64) -> Self {
        let median = super::effects::median(spheres.iter().map(|s| s.1).collect()).unwrap_or(1.0);
        let cell = 2.0 * (median + reach).max(1e-30);
        Self::new(spheres, reach, cell)
    }

    /// Glyph `i`'s bounding sphere.
    pub fn sphere(&self, i: u32) -> (DVec3, f64) {
        self.spheres[i as usize]
    }

    /// The reach the spheres were grown by.
    pub fn reach(&self) -> f64 {
        self.reach
    }
}

/// Distance from `p` to the segment `a`..`b`.
pub fn segment_distance(p: DVec3, a: DVec3, b: DVec3) -> f64 {
    let ab = b - a;
    let len2 = ab.length_squared();
    let s = if len2 > 0.0 {
        ((p - a).dot(ab) / len2).clamp(0.0, 1.0)
    } else {
        0.0
    };
    (p - (a + s * ab)).length()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn finds_exactly_the_spheres_in_reach() {
        let spheres: Vec<_> = (0..200)
            .map(|i| {
                let f = i as f64;
                (
                    DVec3::new((f * 1.7).sin() * 10.0, (f * 0.3).cos() * 10.0, f * 0.05),
                    0.2 + (i % 7) as f64 * 0.3,
                )
            })
            .chain([(DVec3::ZERO, 1e6)])
            .collect();
        let grid = GlyphGrid::new(spheres.clone(), 0.5, 2.0);
        for k in 0..500 {
            let f = k as f64;
            let x = DVec3::new((f * 0.77).sin() * 11.0, (f * 1.3).cos() * 11.0, f * 0.02);
            let mut got: Vec<u32> = grid.containing(x).collect();
            got.sort_unstable();
            let want: Vec<u32> = (0..spheres.len() as u32)
                .filter(|&i| {
                    let (c, r) = spheres[i as usize];
                    (x - c).length() <= r + 0.5
                })
                .collect();
            assert_eq!(got, want);
            let boxed = grid.candidates_in_box(x - DVec3::ONE, x + DVec3::ONE);
            assert!(want.iter().all(|i| boxed.contains(i)));
        }
        assert!((segment_distance(DVec3::Y, DVec3::ZERO, DVec3::X * 2.0) - 1.0).abs() < 1e-12);
    }
}
