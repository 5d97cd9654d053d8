//! 3D Morton (Z-order) codes: bit `3i` is x's bit `i`, `3i+1` y's, `3i+2` z's.
//!
//! With this interleaving the octant a voxel falls in at tree level `L` of a depth-`d` octree is
//! `(code >> 3(d-1-L)) & 7`, the same octant numbering as the packed cells.

/// Spreads the low 21 bits of `v` so that bit `i` lands at bit `3i`.
#[inline]
fn spread(v: u32) -> u64 {
    let mut x = u64::from(v) & 0x1f_ffff;
    x = (x | x << 32) & 0x001f_0000_0000_ffff;
    x = (x | x << 16) & 0x001f_0000_ff00_00ff;
    x = (x | x << 8) & 0x100f_00f0_0f00_f00f;
    x = (x | x << 4) & 0x10c3_0c30_c30c_30c3;
    x = (x | x << 2) & 0x1249_2492_4924_9249;
    x
}

/// Gathers every third bit of `x` (starting at bit 0) into the low bits.
#[inline]
fn compact(x: u64) -> u32 {
    let mut x = x & 0x1249_2492_4924_9249;
    x = (x | x >> 2) & 0x10c3_0c30_c30c_30c3;
    x = (x | x >> 4) & 0x100f_00f0_0f00_f00f;
    x = (x | x >> 8) & 0x001f_0000_ff00_00ff;
    x = (x | x >> 16) & 0x001f_0000_0000_ffff;
    x = (x | x >> 32) & 0x1f_ffff;
    x as u32
}

/// The Morton code of `(x, y, z)`; each coordinate must be below 2^21.
#[inline]
pub fn encode(x: u32, y: u32, z: u32) -> u64 {
    spread(x) | spread(y) << 1 | spread(z) << 2
}

/// The coordinates of a Morton code.
#[inline]
pub fn decode(code: u64) -> [u32; 3] {
    [compact(code), compact(code >> 1), compact(code >> 2)]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn round_trip_and_bit_order() {
        assert_eq!(encode(1, 0, 0), 1);
        assert_eq!(encode(0, 1, 0), 2);
        assert_eq!(encode(0, 0, 1), 4);
        assert_eq!(encode(2, 0, 0), 8);
        let mut s = 0x9e37_79b9_7f4a_7c15u64;
        for _ in 0..10_000 {
            s ^= s << 13;
            s ^= s >> 7;
            s ^= s << 17;
            let (x, y, z) = (s as u32 & 0x1f_ffff, (s >> 21) as u32 & 0x1f_ffff, (s >> 42) as u32 & 0x1f_ffff);
            assert_eq!(decode(encode(x, y, z)), [x, y, z]);
        }
    }

    #[test]
    fn order_follows_octants() {
        // Within a 4^3 cube, all of octant 0 (x, y, z < 2) precedes anything of octant 1.
        let max0 = (0..2).flat_map(|z| (0..2).flat_map(move |y| (0..2).map(move |x| encode(x, y, z)))).max();
        assert!(max0.unwrap() < encode(2, 0, 0));
    }
}
