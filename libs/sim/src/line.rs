//! A noisy serial line: bytes a device sends are corrupted (one bit flipped) or lost at a rate,
//! independently per byte. robot-sim applies it to what its devices send (`--corrupt-rate`,
//! `--drop-rate`); driver tests apply it to frames whose content they know.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// Corrupts and drops bytes a device sends, independently per byte.
#[derive(Debug)]
pub struct LineNoise {
    corrupt_rate: f64,
    drop_rate: f64,
    rng: ChaCha8Rng,
    pub corrupted: u64,
    pub dropped: u64,
}

impl LineNoise {
    pub fn new(corrupt_rate: f64, drop_rate: f64, seed: u64) -> LineNoise {
        LineNoise {
            corrupt_rate,
            drop_rate,
            rng: ChaCha8Rng::seed_from_u64(seed),
            corrupted: 0,
            dropped: 0,
        }
    }

    pub fn apply(&mut self, bytes: &mut Vec<u8>) {
        if self.corrupt_rate == 0.0 && self.drop_rate == 0.0 {
            return;
        }
        let mut kept = Vec::with_capacity(bytes.len());
        for &b in bytes.iter() {
            if self.rng.random_bool(self.drop_rate) {
                self.dropped += 1;
                continue;
            }
            if self.rng.random_bool(self.corrupt_rate) {
                self.corrupted += 1;
                // Flip one bit: a line error, not a different valid character by design.
                kept.push(b ^ (1 << self.rng.random_range(0..8)));
            } else {
                kept.push(b);
            }
        }
        *bytes = kept;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn noise_rates_are_close_to_the_asked_ones() {
        let mut n = LineNoise::new(0.01, 0.02, 3);
        let mut bytes = vec![b'A'; 100_000];
        n.apply(&mut bytes);
        assert!((n.dropped as f64 / 100_000.0 - 0.02).abs() < 0.003);
        assert!((n.corrupted as f64 / 98_000.0 - 0.01).abs() < 0.002);
        assert_eq!(bytes.len() as u64, 100_000 - n.dropped);
        assert_eq!(
            bytes.iter().filter(|&&b| b != b'A').count() as u64,
            n.corrupted
        );
    }
}
