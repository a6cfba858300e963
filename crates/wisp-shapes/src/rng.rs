//! Counter-based random numbers: every draw is a pure function of
//! (seed, sample index, draw number), so results never depend on how rayon
//! schedules the work or on the thread count.

#[inline]
fn mix64(mut z: u64) -> u64 {
    // SplitMix64 finaliser: a bijection with full avalanche.
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    z ^ (z >> 31)
}

/// The stream of draws for sample `index` of the sampling run `seed`.
#[derive(Debug, Clone)]
pub struct Stream {
    base: u64,
    counter: u64,
}

impl Stream {
    /// The stream for (seed, index).
    #[inline]
    pub fn new(seed: u64, index: u64) -> Self {
        let base =
            mix64(mix64(seed ^ 0x5157_4953_505f_5348) ^ index.wrapping_mul(0xd6e8_feb8_6659_fd93));
        Self { base, counter: 0 }
    }

    /// Next 64 random bits.
    #[inline]
    pub fn next_u64(&mut self) -> u64 {
        self.counter += 1;
        mix64(
            self.base
                .wrapping_add(self.counter.wrapping_mul(0x9e37_79b9_7f4a_7c15)),
        )
    }

    /// Uniform in [0, 1) with 53 bits.
    #[inline]
    pub fn uniform(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
    }
}
