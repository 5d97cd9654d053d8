//! Colour summaries for mip cells: sums of linear-light colour and voxel counts.
//!
//! Sums are exact integers, so the same voxels give the same mip cells whatever builder or
//! order produced them.

use crate::format::{Mip, encode_mip};
use std::sync::LazyLock;

/// sRGB byte to linear light, scaled to 0..=65535.
static TO_LINEAR: LazyLock<[u32; 256]> = LazyLock::new(|| {
    let mut t = [0u32; 256];
    for (i, v) in t.iter_mut().enumerate() {
        let c = i as f64 / 255.0;
        let l = if c <= 0.04045 { c / 12.92 } else { ((c + 0.055) / 1.055).powf(2.4) };
        *v = (l * 65535.0).round() as u32;
    }
    t
});

/// [`nearest_srgb`] of every linear value 0..=65535, looked up where a mip cell is made (once
/// per grid a builder writes, so the search's branches were a tenth of a build).
static TO_SRGB: LazyLock<Box<[u8; 65536]>> = LazyLock::new(|| {
    let mut t = Box::new([0u8; 65536]);
    for (l, v) in t.iter_mut().enumerate() {
        *v = nearest_srgb(l as u32);
    }
    t
});

/// The sRGB byte whose linear value is nearest to `l` (0..=65535).
fn to_srgb(l: u32) -> u8 {
    TO_SRGB.get(l as usize).copied().unwrap_or(255)
}

/// The sRGB byte whose linear value is nearest to `l`, by search.
fn nearest_srgb(l: u32) -> u8 {
    let t = &*TO_LINEAR;
    let i = t.partition_point(|&v| v < l);
    if i == 0 {
        return 0;
    }
    if i >= 256 {
        return 255;
    }
    if l - t[i - 1] <= t[i] - l { (i - 1) as u8 } else { i as u8 }
}

/// The voxels below a node: how many, and their summed linear colour.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct ColorSum {
    /// Number of voxels.
    pub count: u64,
    /// Sum of each channel's linear value (0..=65535 per voxel).
    pub linear: [u128; 3],
}

impl ColorSum {
    /// The summary of one voxel of sRGB colour `c`.
    pub fn of(c: [u8; 3]) -> Self {
        let t = &*TO_LINEAR;
        ColorSum {
            count: 1,
            linear: [u128::from(t[c[0] as usize]), u128::from(t[c[1] as usize]), u128::from(t[c[2] as usize])],
        }
    }

    /// Adds another summary.
    pub fn add(&mut self, o: &ColorSum) {
        self.count += o.count;
        for k in 0..3 {
            self.linear[k] += o.linear[k];
        }
    }

    /// The mip cell of a grid spanning `8^log8_volume` voxel slots with these voxels below it.
    pub fn mip_cell(&self, log8_volume: u32) -> u32 {
        if self.count == 0 {
            return 0;
        }
        let n = u128::from(self.count);
        // The rounded average, in 64 bits wherever the sum fits (every grid below 2^47
        // voxels), as a 128-bit division is a library call.
        let avg = |k: usize| {
            let l = match u64::try_from(self.linear[k] + n / 2) {
                Ok(s) => s / self.count,
                Err(_) => ((self.linear[k] + n / 2) / n) as u64,
            };
            to_srgb(l as u32)
        };
        let shift = 3 * log8_volume;
        let coverage = ((n * 255 + (1u128 << shift) - 1) >> shift).min(255) as u8;
        encode_mip(Mip { color: [avg(0), avg(1), avg(2)], coverage })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::format::decode_mip;

    #[test]
    fn srgb_table_is_the_search() {
        for l in 0..=65535u32 {
            assert_eq!(to_srgb(l), nearest_srgb(l), "{l}");
        }
        assert_eq!(to_srgb(70000), nearest_srgb(70000));
    }

    #[test]
    fn srgb_round_trips() {
        for i in 0..=255u8 {
            assert_eq!(to_srgb(TO_LINEAR[i as usize]), i);
        }
    }

    #[test]
    fn average_is_in_linear_light() {
        let mut s = ColorSum::of([0, 0, 0]);
        s.add(&ColorSum::of([255, 255, 255]));
        let m = decode_mip(s.mip_cell(1));
        // Half of white in linear light is sRGB 188, not 128.
        assert_eq!(m.color, [188, 188, 188]);
        assert_eq!(m.coverage, 64); // 2 of 8 slots: 255/4 rounded up
    }

    #[test]
    fn tiny_coverage_is_not_zero() {
        let s = ColorSum::of([10, 20, 30]);
        let m = decode_mip(s.mip_cell(20));
        assert_eq!(m.coverage, 1);
        assert_eq!(m.color, [10, 20, 30]);
    }
}
