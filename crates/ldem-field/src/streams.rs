//! Seeded, independent random streams, one per purpose, and the few primitive draws the
//! generators use (uniform and standard normal), written here so that their values depend
//! only on the ChaCha20 output and IEEE arithmetic (plus `libm`), not on the internals of a
//! distribution crate.
//!
//! # Derivation (stable: changing it changes every result)
//!
//! * The 32-byte ChaCha20 key is four successive SplitMix64 outputs of the case seed,
//!   each written little-endian (SplitMix64: `state += 0x9E3779B97F4A7C15; z = state;
//!   z = (z ^ z >> 30) * 0xBF58476D1CE4E5B9; z = (z ^ z >> 27) * 0x94D049BB133111EB;
//!   z ^ z >> 31`).
//! * Each [`Purpose`] selects a ChaCha20 *stream* (the 64-bit nonce, `set_stream`) given by
//!   [`Purpose::stream_id`]; the word position starts at 0.
//!
//! Every stream is therefore a pure function of `(seed, purpose)`: results do not depend on
//! the order in which streams are requested, on how many are requested, or on threads.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha20Rng;

/// The generator every stream is: ChaCha20 (rand_chacha).
pub type FieldRng = ChaCha20Rng;

/// What a random stream is used for. Each purpose has its own ChaCha20 stream.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Purpose {
    /// Field of the specific fracture energy `Gf` (stream 1).
    FractureEnergy,
    /// Field of Young's modulus `E` (stream 2).
    YoungModulus,
    /// Field of the density (stream 3).
    Density,
    /// Perturbation of the nodal coordinates (stream 4).
    Coordinates,
    /// Seed of Monte Carlo realization `k` (stream `2^32 + k`); see
    /// [`Streams::realization`].
    Realization(u32),
    /// Any other use, numbered by the caller (stream `2^33 + k`).
    Other(u32),
}

impl Purpose {
    /// The ChaCha20 stream number of this purpose (the table in the variants' docs).
    pub fn stream_id(self) -> u64 {
        match self {
            Purpose::FractureEnergy => 1,
            Purpose::YoungModulus => 2,
            Purpose::Density => 3,
            Purpose::Coordinates => 4,
            Purpose::Realization(k) => (1u64 << 32) + u64::from(k),
            Purpose::Other(k) => (1u64 << 33) + u64::from(k),
        }
    }
}

/// The family of random streams of one case seed.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Streams {
    seed: u64,
    key: [u8; 32],
}

impl Streams {
    /// The streams of `seed` (the seed of the case file).
    pub fn new(seed: u64) -> Self {
        let mut state = seed;
        let mut key = [0u8; 32];
        for chunk in key.chunks_exact_mut(8) {
            chunk.copy_from_slice(&splitmix64(&mut state).to_le_bytes());
        }
        Self { seed, key }
    }

    /// The seed these streams were made from.
    pub fn seed(&self) -> u64 {
        self.seed
    }

    /// A fresh generator for `purpose`, positioned at the start of its stream. Calling it twice
    /// gives two identical generators.
    pub fn stream(&self, purpose: Purpose) -> FieldRng {
        let mut rng = ChaCha20Rng::from_seed(self.key);
        rng.set_stream(purpose.stream_id());
        rng.set_word_pos(0);
        rng
    }

    /// The seed of Monte Carlo realization `k`: the high 53 bits of the first `u64` of the
    /// [`Purpose::Realization(k)`](Purpose::Realization) stream, so that it is at most
    /// [`MAX_SEED`] and every reader of a case, CSV or JSON file keeps it exactly.
    pub fn realization_seed(&self, k: u32) -> u64 {
        self.stream(Purpose::Realization(k)).next_u64() >> 11
    }

    /// The streams of Monte Carlo realization `k`: `Streams::new(self.realization_seed(k))`.
    pub fn realization(&self, k: u32) -> Streams {
        Streams::new(self.realization_seed(k))
    }
}

/// The largest seed: 2^53 - 1, the largest integer that a double (JSON readers, spreadsheets)
/// and a TOML integer both hold exactly.
pub const MAX_SEED: u64 = (1 << 53) - 1;

fn splitmix64(state: &mut u64) -> u64 {
    *state = state.wrapping_add(0x9E37_79B9_7F4A_7C15);
    let mut z = *state;
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

const TWO_POW_M53: f64 = 1.0 / (1u64 << 53) as f64;

/// Uniform on `[0, 1)`: the top 53 bits of one `u64`, times `2^-53`.
pub fn uniform01<R: Rng + ?Sized>(rng: &mut R) -> f64 {
    (rng.next_u64() >> 11) as f64 * TWO_POW_M53
}

/// Uniform on `(0, 1]`: `(top 53 bits + 1) * 2^-53`; never 0, so its logarithm is finite.
pub fn uniform_open0<R: Rng + ?Sized>(rng: &mut R) -> f64 {
    ((rng.next_u64() >> 11) + 1) as f64 * TWO_POW_M53
}

/// Fills `out` with independent standard normal values, by pairs, with Marsaglia's polar
/// method (`u, v` uniform on `(-1, 1)` from [`uniform01`], rejected unless
/// `0 < s = u^2 + v^2 < 1`, then `u f, v f` with `f = sqrt(-2 ln s / s)`). For an odd
/// length the second value of the last pair is discarded.
pub fn fill_standard_normal<R: Rng + ?Sized>(rng: &mut R, out: &mut [f64]) {
    let mut chunks = out.chunks_mut(2);
    for chunk in &mut chunks {
        let (a, b) = normal_pair(rng);
        chunk[0] = a;
        if let Some(second) = chunk.get_mut(1) {
            *second = b;
        }
    }
}

pub(crate) fn normal_pair<R: Rng + ?Sized>(rng: &mut R) -> (f64, f64) {
    loop {
        let u = 2.0 * uniform01(rng) - 1.0;
        let v = 2.0 * uniform01(rng) - 1.0;
        let s = u * u + v * v;
        if s > 0.0 && s < 1.0 {
            let f = libm::sqrt(-2.0 * libm::log(s) / s);
            return (u * f, v * f);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn first_words(mut rng: FieldRng) -> Vec<u64> {
        (0..8).map(|_| rng.next_u64()).collect()
    }

    #[test]
    fn streams_depend_only_on_seed_and_purpose() {
        let s = Streams::new(42);
        let a1 = first_words(s.stream(Purpose::FractureEnergy));
        let _ = first_words(s.stream(Purpose::YoungModulus));
        let a2 = first_words(Streams::new(42).stream(Purpose::FractureEnergy));
        assert_eq!(a1, a2, "same (seed, purpose) must give the same stream");
        let purposes = [
            Purpose::FractureEnergy,
            Purpose::YoungModulus,
            Purpose::Density,
            Purpose::Coordinates,
            Purpose::Realization(0),
            Purpose::Realization(1),
            Purpose::Other(0),
        ];
        let words: Vec<Vec<u64>> = purposes.iter().map(|&p| first_words(s.stream(p))).collect();
        for i in 0..words.len() {
            for j in 0..i {
                assert_ne!(words[i], words[j], "{:?} vs {:?}", purposes[i], purposes[j]);
            }
        }
        assert_ne!(
            a1,
            first_words(Streams::new(43).stream(Purpose::FractureEnergy))
        );
    }

    #[test]
    fn key_derivation_is_stable() {
        // SplitMix64 reference: from state 0 the first output is 0xE220A8397B1DCDAF
        // (Vigna's splitmix64.c). Pins the documented key derivation.
        let mut st = 0u64;
        assert_eq!(splitmix64(&mut st), 0xE220_A839_7B1D_CDAF);
        let s = Streams::new(0);
        assert_eq!(s.key[..8], 0xE220_A839_7B1D_CDAFu64.to_le_bytes());
    }

    #[test]
    fn realization_seeds_distinct_and_reproducible() {
        let s = Streams::new(1);
        let seeds: Vec<u64> = (0..100).map(|k| s.realization_seed(k)).collect();
        assert!(
            seeds.iter().all(|&x| x <= MAX_SEED),
            "every seed fits in 53 bits"
        );
        // Drawn from the whole range: the largest of 100 uniform 53-bit draws lies above
        // 2^52 but with probability 2^-100.
        assert!(seeds.iter().any(|&x| x > MAX_SEED / 2));
        let mut sorted = seeds.clone();
        sorted.sort_unstable();
        sorted.dedup();
        assert_eq!(sorted.len(), 100);
        assert_eq!(s.realization(5), Streams::new(seeds[5]));
        assert_eq!(seeds[7], Streams::new(1).realization_seed(7));
    }

    #[test]
    fn normals_have_unit_variance() {
        // 100 000 values: SE of the mean 1/sqrt(n) = 0.0032, of the variance
        // sqrt(2/n) = 0.0045; asserted within 4 SE.
        let mut rng = Streams::new(3).stream(Purpose::Other(9));
        let mut v = vec![0.0; 100_001];
        fill_standard_normal(&mut rng, &mut v);
        let n = v.len() as f64;
        let mean = v.iter().sum::<f64>() / n;
        let var = v.iter().map(|x| (x - mean) * (x - mean)).sum::<f64>() / (n - 1.0);
        assert!(mean.abs() < 4.0 * 0.0032, "mean {mean}");
        assert!((var - 1.0).abs() < 4.0 * 0.0045, "var {var}");
        let u = uniform_open0(&mut rng);
        assert!(u > 0.0 && u <= 1.0);
    }
}
