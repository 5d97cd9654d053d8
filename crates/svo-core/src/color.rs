//! Colour: sRGB encoding, luminance, the ACES tone curve, the Turbo ramp.

use glam::Vec3;

/// sRGB byte to linear: a table of [`srgb_decode`] (every shaded hit decodes its voxel's colour,
/// and three `powf` a hit were a tenth of an anti-aliased `shaded` frame).
#[inline]
pub fn srgb_to_linear(c: u8) -> f32 {
    static TABLE: std::sync::LazyLock<[f32; 256]> =
        std::sync::LazyLock::new(|| std::array::from_fn(|c| srgb_decode(c as u8)));
    TABLE[c as usize]
}

/// sRGB byte to linear, computed (the GPU's formula).
pub fn srgb_decode(c: u8) -> f32 {
    use crate::contract::{SRGB_GAMMA, SRGB_KNEE, SRGB_OFFSET, SRGB_SLOPE};
    let c = c as f32 / 255.0;
    if c <= SRGB_KNEE { c / SRGB_SLOPE } else { ((c + SRGB_OFFSET) / (1.0 + SRGB_OFFSET)).powf(SRGB_GAMMA) }
}

/// Linear (clamped to [0, 1]) to an sRGB byte.
#[inline]
pub fn linear_to_srgb(l: f32) -> u8 {
    let l = l.clamp(0.0, 1.0);
    let c = if l <= 0.003_130_8 { l * 12.92 } else { 1.055 * l.powf(1.0 / 2.4) - 0.055 };
    (c * 255.0 + 0.5) as u8
}

/// An sRGB colour to linear.
#[inline]
pub fn rgb_to_linear(c: [u8; 3]) -> Vec3 {
    Vec3::new(srgb_to_linear(c[0]), srgb_to_linear(c[1]), srgb_to_linear(c[2]))
}

/// A linear colour to sRGB bytes.
#[inline]
pub fn linear_to_rgb(c: Vec3) -> [u8; 3] {
    [linear_to_srgb(c.x), linear_to_srgb(c.y), linear_to_srgb(c.z)]
}

/// The ACES filmic curve (Narkowicz's fit): linear radiance to display-linear [0, 1].
#[inline]
pub fn aces(x: Vec3) -> Vec3 {
    let x = x * 0.8;
    ((x * (x * 2.51 + 0.03)) / (x * (x * 2.43 + 0.59) + 0.14)).clamp(Vec3::ZERO, Vec3::ONE)
}

/// Luminance (Rec. 709) of linear RGB.
#[inline]
pub fn luminance(c: Vec3) -> f32 {
    c.dot(Vec3::from(crate::contract::LUMINANCE))
}

/// The Turbo colour map (Google, 2019; polynomial fit), `t` in [0, 1]: blue, green, yellow, red.
#[inline]
pub fn turbo(t: f32) -> [u8; 3] {
    let t = t.clamp(0.0, 1.0);
    let r = 0.135_721_38 + t * (4.615_392_6 + t * (-42.660_32 + t * (132.131_08 + t * (-152.942_4 + t * 59.286_38))));
    let g =
        0.091_402_61 + t * (2.194_188_4 + t * (4.842_966_6 + t * (-14.185_033 + t * (4.277_298_6 + t * 2.829_566))));
    let b = 0.106_673_3 + t * (12.641_946 + t * (-60.582_05 + t * (110.362_77 + t * (-89.903_11 + t * 27.348_25))));
    [r, g, b].map(|c| (c.clamp(0.0, 1.0) * 255.0 + 0.5) as u8)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn srgb_round_trip() {
        for i in 0..=255u8 {
            assert_eq!(linear_to_srgb(srgb_to_linear(i)), i);
            assert_eq!(srgb_to_linear(i).to_bits(), srgb_decode(i).to_bits(), "the table is the formula");
        }
    }

    #[test]
    fn turbo_runs_blue_to_red() {
        let lo = turbo(0.15);
        let hi = turbo(1.0);
        assert!(lo[2] > lo[0] && hi[0] > hi[2]);
    }
}
