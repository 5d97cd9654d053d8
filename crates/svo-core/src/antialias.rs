//! Adaptive anti-aliasing ([`RenderOptions::aa`](crate::RenderOptions::aa)), what every
//! renderer that builds it shares: which pixels of a frame of one ray per pixel are traced
//! again ([`edges`]: where the displayed luminance steps to a neighbour's), and where in the
//! pixel their rays go ([`offset`]). Such a pixel becomes the mean radiance of its rays, so a
//! voxel's silhouette, a colour edge or a shadow's edge covers its pixels by how much of them
//! it covers, as a path tracer's jittered rays do; the rest keep their one ray.
//!
//! Only the modes that show light take it ([`active`]): the data modes (normals, depth, mask,
//! the steps heat map) and the baseline's `primary` stay one ray through each pixel's centre.

use crate::Mode;

/// A pixel is traced again where its displayed luminance ([`luma`]) differs from one of its
/// eight neighbours' by more than this many 8-bit levels (13 of 255: 0.05). Measured on the
/// five scenes of the cone tracer's comparison at 320x180 (docs/CONE_TRACING.md): 0.05 flags
/// 7-31% of the pixels and keeps within 0.0003 of the mean FLIP that tracing every pixel again
/// gives; 0.2 loses a third of that gain on monu9.
pub const EDGE_LEVELS: u32 = 13;

/// Rec. 709's luminance weights in 256ths ([`crate::contract::LUMINANCE`], each within one 256th, summing to
/// 256), so that [`luma`] is exact integer arithmetic, the same on every device.
pub const LUMA_WEIGHTS: [u32; 3] = [54, 183, 19];

/// The most rays [`RenderOptions::aa`](crate::RenderOptions::aa) may ask for per pixel.
pub const MAX_AA: u32 = 64;

/// Whether `n` rays per edge pixel can be laid out: 1 (off), or a square of 2 to 8 a side
/// (4 is a rotated grid).
pub fn valid(n: u32) -> bool {
    let k = side(n);
    n >= 1 && k * k == n && n <= MAX_AA
}

/// The side of the square grid of `n` rays.
fn side(n: u32) -> u32 {
    (n as f64).sqrt().round() as u32
}

/// Whether a frame of `mode` asking for `n` rays per edge pixel is anti-aliased: `n` above 1,
/// in the modes that show light (`shaded`, `vct`, `vct-indirect`).
pub fn active(mode: Mode, n: u32) -> bool {
    n > 1 && matches!(mode, Mode::Shaded | Mode::Vct | Mode::VctIndirect)
}

/// The rotated grid of four rays ([`offset`]).
pub const ROTATED: [(f32, f32); 4] = [(0.375, 0.125), (0.875, 0.375), (0.625, 0.875), (0.125, 0.625)];

/// Where ray `i` of `n` ([`valid`]) crosses the pixel, from its top-left corner, in pixels (each
/// coordinate in (0, 1)). Four rays take the rotated grid (each of four rows and four columns of
/// the pixel holds one: a near-horizontal or near-vertical edge, which voxel faces give, is
/// resolved in four steps, where a 2x2 grid gives two); other counts a `k x k` grid of the
/// cells' centres.
pub fn offset(n: u32, i: u32) -> (f32, f32) {
    if n == 4 {
        return ROTATED[i as usize % 4];
    }
    let k = side(n).max(1);
    (((i % k) as f32 + 0.5) / k as f32, ((i / k % k) as f32 + 0.5) / k as f32)
}

/// The displayed luminance of an 8-bit sRGB pixel in 256ths of a level (0 to 255 x 256): the
/// weights of [`LUMA_WEIGHTS`] on the encoded values, as edge filters measure contrast.
#[inline]
pub fn luma(rgb: [u8; 3]) -> u32 {
    let [r, g, b] = LUMA_WEIGHTS;
    r * u32::from(rgb[0]) + g * u32::from(rgb[1]) + b * u32::from(rgb[2])
}

/// Whether pixel `(x, y)` of a `width x height` image of 8-bit sRGB (`rgb`, 3 bytes a pixel, rows
/// top down) is an edge: its [`luma`] differs from a neighbour's, of the eight around it, by more
/// than [`EDGE_LEVELS`]. Both sides of a step are edges.
#[inline]
pub fn is_edge(rgb: &[u8], width: u32, height: u32, x: u32, y: u32) -> bool {
    let at = |x: u32, y: u32| {
        let i = (y as usize * width as usize + x as usize) * 3;
        luma([rgb[i], rgb[i + 1], rgb[i + 2]])
    };
    let l = at(x, y);
    (y.saturating_sub(1)..(y + 2).min(height))
        .any(|ny| (x.saturating_sub(1)..(x + 2).min(width)).any(|nx| at(nx, ny).abs_diff(l) > EDGE_LEVELS * 256))
}

/// [`is_edge`] of every pixel, rows top down.
pub fn edges(rgb: &[u8], width: u32, height: u32) -> Vec<bool> {
    assert_eq!(rgb.len(), width as usize * height as usize * 3, "an image of {width}x{height} pixels");
    (0..height).flat_map(|y| (0..width).map(move |x| is_edge(rgb, width, height, x, y))).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Every valid count lays out distinct rays inside the pixel, one in each row and each
    /// column of its strata, centred on the pixel's centre.
    #[test]
    fn rays_are_stratified_over_the_pixel() {
        let valid_counts: Vec<u32> = (0..=80).filter(|&n| valid(n)).collect();
        assert_eq!(valid_counts, [1, 4, 9, 16, 25, 36, 49, 64]);
        for n in valid_counts {
            let at: Vec<(f32, f32)> = (0..n).map(|i| offset(n, i)).collect();
            let strata = if n == 4 { 4 } else { side(n) };
            for axis in 0..2 {
                let mut count = vec![0; strata as usize];
                for &(u, v) in &at {
                    let c = if axis == 0 { u } else { v };
                    assert!(c > 0.0 && c < 1.0, "{n} rays: {c}");
                    count[(c * strata as f32) as usize] += 1;
                }
                let each = n / strata;
                assert!(count.iter().all(|&c| c == each), "{n} rays, axis {axis}: {count:?}");
            }
            let mean = at.iter().fold((0.0, 0.0), |m, &(u, v)| (m.0 + u / n as f32, m.1 + v / n as f32));
            assert!((mean.0 - 0.5).abs() < 1e-5 && (mean.1 - 0.5).abs() < 1e-5, "{n}: {mean:?}");
            for i in 0..at.len() {
                assert!(!at[..i].contains(&at[i]), "{n} rays: {:?} twice", at[i]);
            }
        }
        assert!(!valid(0) && !valid(2) && !valid(81));
    }

    /// A step in luminance flags the pixels on both sides of it and nothing else; a step under
    /// the threshold flags nothing.
    #[test]
    fn edges_are_both_sides_of_a_step() {
        let (w, h) = (7u32, 4u32);
        let image = |split: usize, dark: u8, light: u8| -> Vec<u8> {
            (0..(w * h) as usize).flat_map(|i| [if i % w as usize >= split { light } else { dark }; 3]).collect()
        };
        let flagged = edges(&image(3, 40, 200), w, h);
        for (i, &e) in flagged.iter().enumerate() {
            let x = i % w as usize;
            assert_eq!(e, x == 2 || x == 3, "pixel {i}");
        }
        assert!(edges(&image(3, 100, 112), w, h).iter().all(|&e| !e), "a step of 12/255 is no edge");
        assert!(edges(&image(3, 100, 114), w, h).iter().any(|&e| e), "a step of 14/255 is one");
        assert_eq!(LUMA_WEIGHTS.iter().sum::<u32>(), 256);
        for (q, f) in LUMA_WEIGHTS.iter().zip(crate::contract::LUMINANCE) {
            assert!((*q as f32 / 256.0 - f).abs() < 1.0 / 256.0, "{q} is {f} in 256ths");
        }
        // A lone bright pixel flags itself and its eight neighbours.
        let mut dot = vec![0u8; (w * h * 3) as usize];
        dot[(2 * w as usize + 4) * 3..][..3].copy_from_slice(&[255, 255, 255]);
        assert_eq!(edges(&dot, w, h).iter().filter(|&&e| e).count(), 9);
    }
}
