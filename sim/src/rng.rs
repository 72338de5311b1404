//! A small seeded random source, so a run is the same for a seed on every machine and
//! every version of the project's dependencies (SplitMix64, Steele et al. 2014).

#[derive(Debug, Clone)]
pub struct Rng {
    state: u64,
    spare_normal: Option<f64>,
}

impl Rng {
    pub fn new(seed: u64) -> Self {
        Self {
            state: seed,
            spare_normal: None,
        }
    }

    /// A new generator for a sub-system, independent of this one's later draws.
    pub fn fork(&mut self) -> Self {
        Self::new(self.next_u64())
    }

    pub fn next_u64(&mut self) -> u64 {
        self.state = self.state.wrapping_add(GAMMA);
        mix(self.state)
    }

    /// Uniform in [0, 1).
    pub fn uniform(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
    }

    /// Standard normal (Box–Muller, both values used).
    pub fn normal(&mut self) -> f64 {
        if let Some(z) = self.spare_normal.take() {
            return z;
        }
        let u1 = 1.0 - self.uniform(); // (0, 1]: ln is finite
        let u2 = self.uniform();
        let r = (-2.0 * u1.ln()).sqrt();
        let (s, c) = (std::f64::consts::TAU * u2).sin_cos();
        self.spare_normal = Some(r * s);
        r * c
    }

    /// Normal with standard deviation `std`.
    pub fn gauss(&mut self, std: f64) -> f64 {
        if std == 0.0 {
            0.0
        } else {
            std * self.normal()
        }
    }
}

/// SplitMix64's increment.
const GAMMA: u64 = 0x9E37_79B9_7F4A_7C15;

/// SplitMix64's output function.
#[inline]
fn mix(mut z: u64) -> u64 {
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// The `i`-th draw of the stream `Rng::new(key)` would give, without drawing the ones
/// before it (SplitMix is a counter): for noise per pixel, drawn in any order.
#[inline]
pub fn draw_at(key: u64, i: u64) -> u64 {
    mix(key.wrapping_add(i.wrapping_add(1).wrapping_mul(GAMMA)))
}

/// Nearly standard normal from one draw `r`, for per-pixel noise where Box–Muller's
/// logarithm and sine would cost more than the rest of the frame: the sum of four 16-bit
/// uniforms (Irwin–Hall), centred and scaled to unit variance. Its tails end at ±3.46 and
/// its excess kurtosis is −0.3; mean and variance are exact.
#[inline]
pub fn quick_normal(r: u64) -> f64 {
    let lanes = (r & 0xffff) + ((r >> 16) & 0xffff) + ((r >> 32) & 0xffff) + (r >> 48);
    // Each lane is uniform on {0, …, 65535}: mean 32767.5, variance (65536² − 1)/12.
    const MEAN: f64 = 4.0 * 32_767.5;
    const SCALE: f64 = 1.0 / 37_837.227; // 1 / sqrt(4 · (65536² − 1) / 12)
    (lanes as i64 as f64 - MEAN) * SCALE
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn same_seed_same_stream_and_sane_moments() {
        let mut a = Rng::new(7);
        let mut b = Rng::new(7);
        assert!((0..100).all(|_| a.next_u64() == b.next_u64()));
        let mut c = Rng::new(7);
        assert!((0..100).all(|i| c.next_u64() == draw_at(7, i)));
        let mut r = Rng::new(1);
        let n = 20_000;
        let xs: Vec<f64> = (0..n).map(|_| r.normal()).collect();
        let mean = xs.iter().sum::<f64>() / n as f64;
        let var = xs.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / n as f64;
        assert!(
            mean.abs() < 0.03 && (var - 1.0).abs() < 0.05,
            "{mean} {var}"
        );
        let xs: Vec<f64> = (0..n).map(|_| quick_normal(r.next_u64())).collect();
        let mean = xs.iter().sum::<f64>() / n as f64;
        let var = xs.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / n as f64;
        let within_1 = xs.iter().filter(|x| x.abs() < 1.0).count() as f64 / n as f64;
        assert!(
            mean.abs() < 0.03 && (var - 1.0).abs() < 0.05 && (within_1 - 0.683).abs() < 0.015,
            "{mean} {var} {within_1}"
        );
    }
}
