//! Track recovery under anonymous detections (`detection.identity =
//! "unknown"`): a drone's tracker notices that a track has lost its castaway
//! and re-initiates it on a castaway no track is on.
//!
//! With known identities a track whose estimate drifts off its castaway is
//! pulled back by the next detection of that castaway, wherever it falls.
//! Without identities a detection outside every gate is taken for clutter,
//! so a track that lost its castaway (after a swap in a tight group, or
//! seduced by a false alarm) never finds it again while the castaway, seen
//! by the drones, goes untracked. Two standard track-management pieces
//! close the loop:
//!
//! - **Existence** (Mušicki, Evans and Stanković, "Integrated probabilistic
//!   data association", IEEE TAC 39(6), 1994): each track carries the
//!   probability q that its target is where it says. Each scan updates it
//!   with IPDA's `δ_t = P_D,t·P_G − Σ_m w_tm` (the same weights as the
//!   association, [`super::association`]): `q ← (1 − δ)q / (1 − δq)`. A scan
//!   that should have seen the track and did not (δ = P_D·P_G) lowers q,
//!   a gated detection raises it, a scan that could not see it (P_D = 0)
//!   leaves it. q is kept in [[`EXISTENCE_FLOOR`], [`EXISTENCE_CEILING`]] so
//!   that it can always turn; it starts at the ceiling (the cue).
//! - **Re-initiation** from two detections (the 2-of-2 rule of track
//!   initiation, Bar-Shalom and Li 1993, §3.4): a detection in no track's
//!   gate that lies within [`CONFIRM_DISTANCE_M`] of a detection in no gate
//!   at the step before is a castaway no track is on (false alarms seldom
//!   pair up: at 10⁻³ per m², about 4·10⁻³ pairs per drone and step in a
//!   300 m² footprint). The track of least existence, if below
//!   [`LOST_EXISTENCE`], restarts there: mean at the detection, zero
//!   velocity, the cue's covariance `estimator.initial_cov`, existence ½.
//!   One re-initiation per castaway and step: confirmed detections within
//!   [`CONFIRM_DISTANCE_M`] of one already used are skipped.
//!
//! The re-initiated track keeps its label: whether it now follows another
//! castaway than the one it was cued on is what the identity metrics count
//! ([`crate::mot`]).

use nalgebra::{Matrix4, Vector4};

use super::kalman::Estimate;

/// Existence below which a track may be re-initiated.
pub const LOST_EXISTENCE: f64 = 0.1;

/// Largest distance (m) between two unexplained detections one step apart
/// that makes them one castaway: about the 99 % gate of two detections of a
/// castaway drifting under the robust model (random walk of 0.71 m/√s,
/// noise of 0.2–0.6 m at 25–100 m).
pub const CONFIRM_DISTANCE_M: f64 = 2.0;

/// Bounds of a track's existence.
pub const EXISTENCE_FLOOR: f64 = 1e-3;
pub const EXISTENCE_CEILING: f64 = 0.999;

/// Existence given to a re-initiated track.
pub const REINITIATED_EXISTENCE: f64 = 0.5;

/// The existence of every track and the last step's unexplained detections.
#[derive(Debug, Clone, PartialEq)]
pub struct TrackRecovery {
    existence: Vec<f64>,
    unexplained: Vec<[f64; 2]>,
    /// Tracks re-initiated so far.
    pub reinitiations: u64,
}

impl TrackRecovery {
    /// `n` tracks, all at the cue (existence at the ceiling).
    pub fn new(n: usize) -> TrackRecovery {
        TrackRecovery {
            existence: vec![EXISTENCE_CEILING; n],
            unexplained: Vec::new(),
            reinitiations: 0,
        }
    }

    /// The existence of each track.
    pub fn existence(&self) -> &[f64] {
        &self.existence
    }

    /// IPDA's existence update with one scan's evidence `δ_t` per track.
    pub fn update_existence(&mut self, evidence: &[f64]) {
        for (q, &delta) in self.existence.iter_mut().zip(evidence) {
            let denominator = 1.0 - delta * *q;
            if denominator > 0.0 && delta.is_finite() {
                *q = ((1.0 - delta) * *q / denominator).clamp(EXISTENCE_FLOOR, EXISTENCE_CEILING);
            } else if delta.is_infinite() && delta < 0.0 {
                *q = EXISTENCE_CEILING;
            }
        }
    }

    /// Re-initiates lost tracks on the detections `now` (in no track's gate
    /// this step, in a fixed order) confirmed by the step before's, and
    /// keeps `now` for the next step. Returns the tracks re-initiated.
    pub fn reinitiate(
        &mut self,
        tracks: &mut [Estimate],
        now: Vec<[f64; 2]>,
        initial_cov: &Matrix4<f64>,
    ) -> Vec<usize> {
        let near =
            |a: [f64; 2], b: [f64; 2]| (a[0] - b[0]).hypot(a[1] - b[1]) <= CONFIRM_DISTANCE_M;
        let mut used: Vec<[f64; 2]> = Vec::new();
        let mut restarted = Vec::new();
        for &y in &now {
            let confirmed = self.unexplained.iter().any(|&p| near(p, y));
            if !confirmed || used.iter().any(|&u| near(u, y)) {
                continue;
            }
            let Some(t) = self.most_lost(&restarted) else {
                break;
            };
            tracks[t] = Estimate {
                mean: Vector4::new(y[0], y[1], 0.0, 0.0),
                cov: *initial_cov,
            };
            self.existence[t] = REINITIATED_EXISTENCE;
            used.push(y);
            restarted.push(t);
        }
        self.reinitiations += restarted.len() as u64;
        self.unexplained = now;
        restarted
    }

    /// The track of least existence below [`LOST_EXISTENCE`] (the lowest
    /// index among ties), not in `skip`.
    fn most_lost(&self, skip: &[usize]) -> Option<usize> {
        self.existence
            .iter()
            .enumerate()
            .filter(|&(t, &q)| q < LOST_EXISTENCE && !skip.contains(&t))
            .min_by(|a, b| a.1.total_cmp(b.1).then(a.0.cmp(&b.0)))
            .map(|(t, _)| t)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn track(x: f64, y: f64) -> Estimate {
        Estimate {
            mean: Vector4::new(x, y, 0.0, 0.0),
            cov: Matrix4::identity() * 0.5,
        }
    }

    #[test]
    fn misses_under_the_camera_lower_existence_and_a_detection_restores_it() {
        let mut r = TrackRecovery::new(2);
        // Track 0 seen and missed (δ = P_D·P_G = 0.9·0.99), track 1 out of view.
        for _ in 0..5 {
            r.update_existence(&[0.891, 0.0]);
        }
        assert!(r.existence()[0] < LOST_EXISTENCE, "{:?}", r.existence());
        assert_eq!(r.existence()[1], EXISTENCE_CEILING);
        // A gated detection of weight 30: δ = 0.891 − 30.
        r.update_existence(&[0.891 - 30.0, 0.0]);
        assert!(r.existence()[0] > 0.2, "{:?}", r.existence());
        // Four misses are not enough from the ceiling.
        let mut fresh = TrackRecovery::new(1);
        for _ in 0..3 {
            fresh.update_existence(&[0.891]);
        }
        assert!(fresh.existence()[0] > LOST_EXISTENCE);
    }

    #[test]
    fn a_lost_track_restarts_on_two_unexplained_detections_one_step_apart() {
        let mut r = TrackRecovery::new(3);
        for _ in 0..6 {
            r.update_existence(&[0.0, 0.891, 0.0]);
        }
        let mut tracks = vec![track(0.0, 0.0), track(40.0, 40.0), track(5.0, 0.0)];
        let p0 = Matrix4::identity();
        // First sighting: nothing confirmed yet.
        assert!(r
            .reinitiate(&mut tracks, vec![[10.0, 10.0]], &p0)
            .is_empty());
        // A false alarm far away and the castaway again, 1 m on; a second
        // detection of it by another drone is not a second castaway.
        let restarted = r.reinitiate(
            &mut tracks,
            vec![[-30.0, 7.0], [10.5, 10.8], [10.7, 10.6]],
            &p0,
        );
        assert_eq!(restarted, vec![1]);
        assert_eq!(tracks[1].position(), [10.5, 10.8]);
        assert_eq!(tracks[1].cov, p0);
        assert_eq!(r.existence()[1], REINITIATED_EXISTENCE);
        assert_eq!(r.reinitiations, 1);
        assert_eq!(tracks[0].position(), [0.0, 0.0]);
    }

    #[test]
    fn no_track_restarts_while_every_track_is_confident() {
        let mut r = TrackRecovery::new(2);
        let mut tracks = vec![track(0.0, 0.0), track(5.0, 0.0)];
        let before = tracks.clone();
        let p0 = Matrix4::identity();
        r.reinitiate(&mut tracks, vec![[20.0, 20.0]], &p0);
        assert!(r
            .reinitiate(&mut tracks, vec![[20.2, 20.1]], &p0)
            .is_empty());
        assert_eq!(tracks, before);
    }
}
