//! Every random choice comes from a ChaCha stream keyed by (seed, scene, sequence, frame,
//! purpose), so any split of the work into shards or threads draws the same numbers.

use rand::SeedableRng;
use rand_chacha::ChaCha12Rng;

/// FNV-1a 64: a stable hash (std's hasher may change between Rust releases).
fn fnv1a(parts: &[&[u8]]) -> u64 {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for part in parts {
        for &b in *part {
            h ^= b as u64;
            h = h.wrapping_mul(0x0000_0100_0000_01b3);
        }
        // Separator, so ("ab", "c") and ("a", "bc") differ.
        h ^= 0xff;
        h = h.wrapping_mul(0x0000_0100_0000_01b3);
    }
    h
}

/// A uniform draw from the inclusive range `[lo, hi]` of a config; `lo` when the range is
/// empty (a config turns a randomization off with `[v, v]`).
pub(crate) fn in_range(rng: &mut impl rand::Rng, [lo, hi]: [f64; 2]) -> f64 {
    if hi > lo {
        rng.random_range(lo..=hi)
    } else {
        lo
    }
}

/// The stream for one purpose. `frame` is `None` for per-sequence choices.
pub(crate) fn stream(seed: u64, scene: &str, sequence: usize, frame: Option<usize>, purpose: &str) -> ChaCha12Rng {
    let mut key = [0u8; 32];
    key[..8].copy_from_slice(&seed.to_le_bytes());
    key[8..16].copy_from_slice(b"arsynth1");
    let mut rng = ChaCha12Rng::from_seed(key);
    let frame_bytes = frame.map(|f| f as u64 + 1).unwrap_or(0).to_le_bytes();
    rng.set_stream(fnv1a(&[scene.as_bytes(), &(sequence as u64).to_le_bytes(), &frame_bytes, purpose.as_bytes()]));
    rng
}

/// Wellons' lowbias32 integer hash: the per-pixel noise's mixer (`shaders/composite.wgsl`
/// has the same).
pub(crate) fn pixel_hash(v: u32) -> u32 {
    let mut x = v;
    x ^= x >> 16;
    x = x.wrapping_mul(0x7feb_352d);
    x ^= x >> 15;
    x = x.wrapping_mul(0x846c_a68b);
    x ^ (x >> 16)
}

/// A frame's noise key from a 64-bit draw of its stream.
pub(crate) fn noise_key(draw: u64) -> u32 {
    pixel_hash(draw as u32 ^ pixel_hash((draw >> 32) as u32))
}

/// A standard normal draw for sample `n` of a frame's sensor noise (`n` = pixel × 3 +
/// channel), a pure function of (`key`, `n`): the CPU and the GPU (`shaders/composite.wgsl`)
/// draw the same numbers in any order and on any thread. Box–Muller over two hashed 24-bit
/// uniforms: samples 2k and 2k + 1 are the cosine and sine of pair k.
#[cfg(test)]
pub(crate) fn pixel_normal(key: u32, n: u32) -> f32 {
    normal_pair(key, n / 2)[(n & 1) as usize]
}

/// Pair `k` of the frame's standard normal draws (`pixel_normal`).
fn normal_pair(key: u32, k: u32) -> [f32; 2] {
    let u1 = ((pixel_hash(key ^ pixel_hash(k.wrapping_mul(2))) >> 8) as f32 + 0.5) / 16_777_216.0;
    let u2 = (pixel_hash(key ^ pixel_hash(k.wrapping_mul(2).wrapping_add(1))) >> 8) as f32 / 16_777_216.0;
    let r = (-2.0 * u1.ln()).sqrt();
    // The angle in [−π, π), where the GPU's sine and cosine are specified.
    let (sin, cos) = (std::f32::consts::TAU * u2 - std::f32::consts::PI).sin_cos();
    [r * cos, r * sin]
}

/// The frame's noise draws (`pixel_normal`) for samples taken in increasing order, each pair
/// computed once.
pub(crate) struct NoiseDraws {
    key: u32,
    pair: Option<(u32, [f32; 2])>,
}

impl NoiseDraws {
    pub(crate) fn new(key: u32) -> NoiseDraws {
        NoiseDraws { key, pair: None }
    }

    pub(crate) fn at(&mut self, n: u32) -> f32 {
        let k = n / 2;
        let pair = match self.pair {
            Some((at, pair)) if at == k => pair,
            _ => {
                let pair = normal_pair(self.key, k);
                self.pair = Some((k, pair));
                pair
            }
        };
        pair[(n & 1) as usize]
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::Rng;

    #[test]
    fn pixel_noise_is_standard_normal_and_differs_by_key() {
        let n = 200_000u32;
        let draws: Vec<f64> = (0..n).map(|i| pixel_normal(noise_key(42), i) as f64).collect();
        let mean = draws.iter().sum::<f64>() / n as f64;
        let var = draws.iter().map(|d| (d - mean) * (d - mean)).sum::<f64>() / n as f64;
        assert!(mean.abs() < 0.01, "mean {mean}");
        assert!((var - 1.0).abs() < 0.02, "variance {var}");
        // Tails as a normal's: P(|z| > 2) = 4.55 %, P(|z| > 3) = 0.27 %.
        let beyond = |t: f64| draws.iter().filter(|d| d.abs() > t).count() as f64 / n as f64;
        assert!((beyond(2.0) - 0.0455).abs() < 0.003 && (beyond(3.0) - 0.0027).abs() < 0.0006);
        // Neighbouring samples uncorrelated; another key, other numbers.
        let lag: f64 = draws.windows(2).map(|w| w[0] * w[1]).sum::<f64>() / n as f64;
        assert!(lag.abs() < 0.01, "lag-1 correlation {lag}");
        let other = (0..1000).filter(|&i| pixel_normal(noise_key(43), i) == pixel_normal(noise_key(42), i)).count();
        assert!(other < 5, "{other} of 1000 draws equal under another key");
        // The cached stream gives the same numbers.
        let mut draws = NoiseDraws::new(noise_key(42));
        assert!((0..1000).all(|i| draws.at(i) == pixel_normal(noise_key(42), i)));
    }

    #[test]
    fn streams_are_stable_and_distinct() {
        let a: u64 = stream(7, "s", 0, None, "placement").random();
        let b: u64 = stream(7, "s", 0, None, "placement").random();
        let c: u64 = stream(7, "s", 1, None, "placement").random();
        let d: u64 = stream(8, "s", 0, None, "placement").random();
        let e: u64 = stream(7, "s", 0, Some(0), "placement").random();
        assert_eq!(a, b);
        assert!(a != c && a != d && a != e && c != d);
    }
}
