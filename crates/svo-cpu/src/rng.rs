//! A small deterministic random number generator (PCG32, O'Neill 2014), seeded per pixel and
//! sample so that images do not depend on how work is spread over threads.

/// PCG-XSH-RR with 64-bit state.
#[derive(Clone, Debug)]
pub struct Pcg32 {
    state: u64,
    inc: u64,
}

/// SplitMix64's finaliser: spreads seeds that differ in few bits.
fn mix(mut z: u64) -> u64 {
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    z ^ (z >> 31)
}

impl Pcg32 {
    /// The stream of pixel `pixel`, sample `sample`, under a user `seed`.
    pub fn for_sample(seed: u64, pixel: u64, sample: u64) -> Self {
        let s = mix(seed ^ mix(pixel.wrapping_mul(0x9e37_79b9_7f4a_7c15) ^ mix(sample)));
        let mut r = Pcg32 { state: 0, inc: (mix(s ^ 0x5851_f42d_4c95_7f2d) << 1) | 1 };
        r.next_u32();
        r.state = r.state.wrapping_add(s);
        r.next_u32();
        r
    }

    /// The next 32 random bits.
    #[inline]
    pub fn next_u32(&mut self) -> u32 {
        let old = self.state;
        self.state = old.wrapping_mul(6_364_136_223_846_793_005).wrapping_add(self.inc);
        let xorshifted = (((old >> 18) ^ old) >> 27) as u32;
        let rot = (old >> 59) as u32;
        xorshifted.rotate_right(rot)
    }

    /// A uniform float in `[0, 1)`.
    #[inline]
    pub fn next_f32(&mut self) -> f32 {
        (self.next_u32() >> 8) as f32 * (1.0 / (1u32 << 24) as f32)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn uniform_and_decorrelated() {
        let mut r = Pcg32::for_sample(1, 2, 3);
        let n = 100_000;
        let mean = (0..n).map(|_| r.next_f32() as f64).sum::<f64>() / n as f64;
        assert!((mean - 0.5).abs() < 0.005, "mean {mean}");
        // Neighbouring pixels and samples start different streams.
        let a = Pcg32::for_sample(1, 2, 3).next_u32();
        assert_ne!(a, Pcg32::for_sample(1, 3, 3).next_u32());
        assert_ne!(a, Pcg32::for_sample(1, 2, 4).next_u32());
        assert_ne!(a, Pcg32::for_sample(2, 2, 3).next_u32());
        assert_eq!(a, Pcg32::for_sample(1, 2, 3).next_u32());
    }
}
