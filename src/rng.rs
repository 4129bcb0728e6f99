//! Named, seeded random streams.
//!
//! Every random draw of a run comes from one of the streams below, each a
//! ChaCha8 generator (portable: the same numbers on every platform and rand
//! version that keeps `rand_chacha` 0.9). A stream's seed is its own field in
//! the scenario's `[seeds]` table or, by default, derived from `seeds.master`
//! and the stream's name with [`derive_seed`]. Streams are independent, so the
//! planner cannot change the drift or the cue: two solvers on the same seed see
//! the same sea and the same measurement noise draws (common random numbers).

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

/// The random streams of a mission.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Stream {
    /// Generated castaway starts.
    Castaways,
    /// Generated drone starts.
    Fleet,
    /// Error of the initial cue.
    Cue,
    /// Detection draws and measurement noise.
    Measurement,
    /// Per-step drift noise.
    Drift,
    /// Per-castaway leeway crosswind sign.
    Wind,
    /// A planner's own draws (`mcts` rollouts), seeded per solve from it.
    Planner,
    /// Random drone dropouts (`faults.dropout_probability`).
    Faults,
    /// False alarms (`detection.clutter_density`): their number and places.
    Clutter,
}

impl Stream {
    /// Every stream, in the order of the `[seeds]` table.
    pub const ALL: [Stream; 9] = [
        Stream::Castaways,
        Stream::Fleet,
        Stream::Cue,
        Stream::Measurement,
        Stream::Drift,
        Stream::Wind,
        Stream::Planner,
        Stream::Faults,
        Stream::Clutter,
    ];

    pub fn name(self) -> &'static str {
        match self {
            Stream::Castaways => "castaways",
            Stream::Fleet => "fleet",
            Stream::Cue => "cue",
            Stream::Measurement => "measurement",
            Stream::Drift => "drift",
            Stream::Wind => "wind",
            Stream::Planner => "planner",
            Stream::Faults => "faults",
            Stream::Clutter => "clutter",
        }
    }
}

/// SplitMix64 finaliser: a bijective mix of 64 bits.
pub fn splitmix64(mut x: u64) -> u64 {
    x = x.wrapping_add(0x9E37_79B9_7F4A_7C15);
    x = (x ^ (x >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    x = (x ^ (x >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    x ^ (x >> 31)
}

/// FNV-1a hash of a label (stable across platforms and Rust versions).
pub fn fnv1a(label: &str) -> u64 {
    label.bytes().fold(0xcbf2_9ce4_8422_2325u64, |h, b| {
        (h ^ u64::from(b)).wrapping_mul(0x0000_0100_0000_01B3)
    })
}

/// Seed of the stream `label` under `master`.
pub fn derive_seed(master: u64, label: &str) -> u64 {
    splitmix64(master ^ splitmix64(fnv1a(label)))
}

/// A generator for a stream seed.
pub fn stream_rng(seed: u64) -> ChaCha8Rng {
    ChaCha8Rng::seed_from_u64(seed)
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::Rng;

    #[test]
    fn streams_are_distinct_and_reproducible() {
        let a = derive_seed(7, "cue");
        let b = derive_seed(7, "fleet");
        assert_ne!(a, b);
        assert_eq!(a, derive_seed(7, "cue"));
        let x: f64 = stream_rng(a).random();
        let y: f64 = stream_rng(a).random();
        assert_eq!(x, y);
    }
}
