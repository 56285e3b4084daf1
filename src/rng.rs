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

#[cfg(test)]
mod tests {
    use super::*;
    use rand::Rng;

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
