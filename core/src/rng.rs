//! Deterministic random streams: every random choice in the project comes from a seed.

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

/// The project's RNG: ChaCha8, portable and reproducible across platforms.
pub type Rng = ChaCha8Rng;

/// An RNG for `(seed, stream)`: distinct streams of one seed are independent.
pub fn rng(seed: u64, stream: u64) -> Rng {
    let mut r = ChaCha8Rng::seed_from_u64(seed);
    r.set_stream(stream);
    r
}
