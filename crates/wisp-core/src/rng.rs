//! Counter-based random numbers.
//!
//! Every draw is a pure function of (seed, particle id, step, purpose): no
//! generator state is shared between particles or threads, so the order in
//! which rayon schedules work can never change a result.

/// What a random draw is for. Distinct purposes give independent streams.
#[repr(u32)]
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[allow(missing_docs)]
pub enum Purpose {
    EmitPosition = 1,
    EmitVelocity = 2,
    Randomness = 3,
    Select = 4,
    Assign = 5,
    AttributeDelay = 6,
    Noise = 7,
    Sample = 8,
    Plausibility = 9,
    HoldJitter = 10,
    Density = 11,
    Stagger = 12,
    Spin = 13,
    Lifetime = 14,
}

#[inline]
fn mix64(mut z: u64) -> u64 {
    // SplitMix64 finaliser: a bijection with full avalanche.
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    z ^ (z >> 31)
}

/// A 64-bit hash of the key. `purpose` also carries a small index (for
/// example the keyframe number) in its upper bits via [`key`].
#[inline]
pub fn hash(seed: u64, id: u64, step: u64, purpose: u64) -> u64 {
    let mut h = mix64(seed ^ 0x9e37_79b9_7f4a_7c15);
    h = mix64(h ^ id.wrapping_mul(0xd6e8_feb8_6659_fd93));
    h = mix64(h ^ step.wrapping_mul(0xa076_1d64_78bd_642f));
    mix64(h ^ purpose.wrapping_mul(0xe703_7ed1_a0b4_28db))
}

/// Combine a purpose with an index (keyframe number, sample slot, ...).
#[inline]
pub fn key(purpose: Purpose, index: u32) -> u64 {
    ((index as u64) << 32) | purpose as u64
}

/// A source of draws for one (seed, id, step, purpose) key; each call to a
/// draw method advances a local counter, so one key yields a stream.
#[derive(Debug, Clone)]
pub struct Stream {
    base: u64,
    counter: u64,
}

impl Stream {
    /// The stream for this key.
    #[inline]
    pub fn new(seed: u64, id: u64, step: u64, purpose: u64) -> Self {
        Self {
            base: hash(seed, id, step, purpose),
            counter: 0,
        }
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

    /// Uniform in [0, 1).
    #[inline]
    pub fn uniform(&mut self) -> f32 {
        to_unit(self.next_u64())
    }

    /// Uniform in [0, 1) as f64.
    #[inline]
    pub fn uniform_f64(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
    }

    /// Uniform integer in [0, n) (n > 0), without modulo bias worth noting.
    #[inline]
    pub fn below(&mut self, n: u64) -> u64 {
        ((self.next_u64() as u128 * n as u128) >> 64) as u64
    }

    /// A point uniform in the unit ball.
    pub fn in_unit_ball(&mut self) -> glam::Vec3 {
        loop {
            let p = glam::Vec3::new(
                2.0 * self.uniform() - 1.0,
                2.0 * self.uniform() - 1.0,
                2.0 * self.uniform() - 1.0,
            );
            if p.length_squared() <= 1.0 {
                return p;
            }
        }
    }

    /// Standard normal draw (Box–Muller).
    pub fn normal(&mut self) -> f32 {
        let u1 = 1.0 - self.uniform_f64(); // (0, 1]
        let u2 = self.uniform_f64();
        ((-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()) as f32
    }
}

/// The top 24 bits of `bits` as a float in [0, 1).
#[inline]
pub fn to_unit(bits: u64) -> f32 {
    (bits >> 40) as f32 * (1.0 / (1u32 << 24) as f32)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn draws_depend_on_every_key_part() {
        let a = hash(1, 2, 3, 4);
        assert_ne!(a, hash(0, 2, 3, 4));
        assert_ne!(a, hash(1, 0, 3, 4));
        assert_ne!(a, hash(1, 2, 0, 4));
        assert_ne!(a, hash(1, 2, 3, 0));
        assert_eq!(a, hash(1, 2, 3, 4));
    }

    #[test]
    fn uniform_is_in_range_and_roughly_flat() {
        let mut s = Stream::new(7, 0, 0, 1);
        let mut bins = [0u32; 10];
        for _ in 0..100_000 {
            let u = s.uniform();
            assert!((0.0..1.0).contains(&u));
            bins[(u * 10.0) as usize] += 1;
        }
        for b in bins {
            assert!((9_000..11_000).contains(&b), "{bins:?}");
        }
    }
}
