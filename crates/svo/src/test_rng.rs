//! A xorshift generator for this crate's unit tests (the batch walk's, its kernels' and the skip
//! codes'): deterministic scenes and rays. (The integration tests keep their own: a splitmix64
//! in the property tests, an xorshift64* in the fuzzer.)

pub(crate) struct Rng(pub u64);

impl Rng {
    pub(crate) fn next(&mut self) -> u64 {
        self.0 ^= self.0 << 13;
        self.0 ^= self.0 >> 7;
        self.0 ^= self.0 << 17;
        self.0
    }

    /// Uniform in `[0, 1)`.
    pub(crate) fn unit(&mut self) -> f32 {
        (self.next() >> 40) as f32 / (1u64 << 24) as f32
    }
}
