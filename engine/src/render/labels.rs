//! Orientation letters (R/L/A/P/S/I) at the edges of an image, the directions each edge points
//! to in world RAS space (`scene::view::edge_letters`): what mrview, FSLeyes and Slicer show so
//! a reader knows the subject's right from left. A 5×7 bitmap font, scaled with the image,
//! light letters with a dark outline so they read on any background.
//!
//! The renderer draws them on the device ([`super::label_overlay`], `render --labels` and the
//! viewer's `l`); [`draw_orientation_labels`] draws the same pixels on the CPU, the reference
//! the overlay is tested against.

use super::target::RenderedImage;
use crate::scene::view::edge_letters;
use crate::scene::Camera;

/// Rows of a 5-wide glyph, top first, bit 4 the leftmost column.
pub(crate) fn glyph(c: char) -> [u8; 7] {
    match c {
        'R' => [0x1e, 0x11, 0x11, 0x1e, 0x14, 0x12, 0x11],
        'L' => [0x10, 0x10, 0x10, 0x10, 0x10, 0x10, 0x1f],
        'A' => [0x0e, 0x11, 0x11, 0x1f, 0x11, 0x11, 0x11],
        'P' => [0x1e, 0x11, 0x11, 0x1e, 0x10, 0x10, 0x10],
        'S' => [0x0f, 0x10, 0x10, 0x0e, 0x01, 0x01, 0x1e],
        'I' => [0x0e, 0x04, 0x04, 0x04, 0x04, 0x04, 0x0e],
        _ => [0; 7],
    }
}

/// Letter colour (linear RGB, 8-bit) and its outline's (`shaders/label.frag` writes the same).
const INK: [u8; 3] = [235, 235, 235];
const OUTLINE: [u8; 3] = [0, 0, 0];

/// Where the four edge letters of `camera` go in a `w`×`h` image: left and right at mid-height,
/// top and bottom at mid-width, each (letter, left column, top row); and the cell size `scale`
/// = max(1, h / 160) pixels. A letter's ink covers 5×7 cells, its outline one cell more around.
pub fn label_places(camera: &Camera, w: u32, h: u32) -> (i64, [(char, i64, i64); 4]) {
    let [left, right, top, bottom] = edge_letters(camera);
    let (w, h) = (w as i64, h as i64);
    let scale = (h / 160).max(1);
    let (gw, gh) = (5 * scale, 7 * scale);
    let margin = 3 * scale;
    (
        scale,
        [
            (left, margin, (h - gh) / 2),
            (right, w - margin - gw, (h - gh) / 2),
            (top, (w - gw) / 2, margin),
            (bottom, (w - gw) / 2, h - margin - gh),
        ],
    )
}

/// Draws the four edge letters of `camera` into `image` on the CPU ([`label_places`]).
pub fn draw_orientation_labels(image: &mut RenderedImage, camera: &Camera) {
    let (scale, places) = label_places(camera, image.width, image.height);
    let (w, h) = (image.width as i64, image.height as i64);
    let (gw, gh) = (5 * scale, 7 * scale);
    for (c, x0, y0) in places {
        let rows = glyph(c);
        let ink = |x: i64, y: i64| {
            let (cx, cy) = ((x - x0).div_euclid(scale), (y - y0).div_euclid(scale));
            (0..5).contains(&cx) && (0..7).contains(&cy) && rows[cy as usize] >> (4 - cx) & 1 == 1
        };
        // Outline first (a pixel next to ink that is not ink), then the ink.
        for y in y0 - scale..y0 + gh + scale {
            for x in x0 - scale..x0 + gw + scale {
                if !(0..w).contains(&x) || !(0..h).contains(&y) {
                    continue;
                }
                let colour = if ink(x, y) {
                    INK
                } else if (-scale..=scale).any(|dy| (-scale..=scale).any(|dx| ink(x + dx, y + dy)))
                {
                    OUTLINE
                } else {
                    continue;
                };
                let o = ((y * w + x) * 4) as usize;
                image.rgba[o..o + 3].copy_from_slice(&colour);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scene::AnatomicalView;
    use glam::DVec3;

    fn blank(w: u32, h: u32) -> RenderedImage {
        RenderedImage {
            width: w,
            height: h,
            rgba: vec![50; (w * h * 4) as usize],
            depth: vec![0.0; (w * h) as usize],
            depth_map: crate::scene::DepthMap::Perspective { near: 1.0 },
            debug: None,
        }
    }

    /// The letter drawn in a region, read back by matching the font's ink pixels.
    fn letter_at(img: &RenderedImage, x0: u32, y0: u32, scale: u32) -> Option<char> {
        "RLAPSI".chars().find(|&c| {
            let rows = glyph(c);
            (0..7).all(|cy| {
                (0..5).all(|cx| {
                    let (x, y) = (x0 + cx * scale, y0 + cy * scale);
                    let o = ((y * img.width + x) * 4) as usize;
                    let inked = img.rgba[o] == INK[0];
                    inked == (rows[cy as usize] >> (4 - cx) & 1 == 1)
                })
            })
        })
    }

    #[test]
    fn each_edge_shows_its_direction() {
        let b = (DVec3::splat(-1.0), DVec3::splat(1.0));
        let cases = [
            (AnatomicalView::Axial, false, ['L', 'R', 'A', 'P']),
            (AnatomicalView::Coronal, true, ['R', 'L', 'S', 'I']),
            (AnatomicalView::Sagittal, false, ['A', 'P', 'S', 'I']),
        ];
        for (view, radio, want) in cases {
            let mut img = blank(320, 320);
            draw_orientation_labels(&mut img, &view.camera(radio, b, 30.0));
            let s = 2; // 320 / 160
            let (gw, gh, m) = (5 * s, 7 * s, 3 * s);
            let got = [
                letter_at(&img, m, (320 - gh) / 2, s),
                letter_at(&img, 320 - m - gw, (320 - gh) / 2, s),
                letter_at(&img, (320 - gw) / 2, m, s),
                letter_at(&img, (320 - gw) / 2, 320 - m - gh, s),
            ];
            assert_eq!(got, want.map(Some), "{view} radiological={radio}");
        }
    }
}
