//! Identity metrics of the tracks against the castaways, as in CLEAR MOT
//! (Bernardin and Stiefelhagen, "Evaluating multiple object tracking
//! performance: the CLEAR MOT metrics", EURASIP JIVP 2008) with the
//! fragmentation count of Li, Huang and Nevatia (CVPR 2009).
//!
//! At every step each castaway is matched to at most one track and each
//! track to at most one castaway, within [`MOT_THRESHOLD_M`]:
//!
//! 1. a castaway keeps its track of the step before while that track is
//!    still within the threshold (CLEAR MOT's persistence);
//! 2. the castaways and tracks left are matched by the assignment of least
//!    total distance among the pairs within the threshold
//!    ([`crate::estimate::assign`]).
//!
//! Then an **identity switch** is a castaway matched to a track other than
//! the last one it was matched to (the cue starts castaway `j` on track
//! `j`); a **fragmentation** is a castaway matched at one step and not at the
//! next; a **false-track step** is a track matched to no castaway at a step.
//! With known identities these are 0 unless two tracks cross.

use crate::estimate::assign::{min_cost_assignment, FORBIDDEN};

/// The largest distance (m) at which a track is on a castaway: under the
/// 5 m spread at which the scenarios place castaways, and a third of
/// [`crate::metrics::LOST_ERROR_M`]'s 10 m.
pub const MOT_THRESHOLD_M: f64 = 3.0;

/// The identity counters of a mission so far.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct IdentityCounts {
    pub switches: u64,
    pub fragmentations: u64,
    pub false_track_steps: u64,
}

/// CLEAR MOT's matching carried from step to step.
#[derive(Debug, Clone)]
pub struct IdentityTracker {
    /// Per castaway: its track at the last step recorded.
    matched: Vec<Option<usize>>,
    /// Per castaway: the last track it was matched to (the cue's at first).
    last: Vec<Option<usize>>,
    pub counts: IdentityCounts,
}

fn dist(a: [f64; 2], b: [f64; 2]) -> f64 {
    (a[0] - b[0]).hypot(a[1] - b[1])
}

impl IdentityTracker {
    /// `n` castaways, castaway `j` cued on track `j`.
    pub fn new(n: usize) -> IdentityTracker {
        IdentityTracker {
            matched: (0..n).map(Some).collect(),
            last: (0..n).map(Some).collect(),
            counts: IdentityCounts::default(),
        }
    }

    /// The castaway each track is on: the one matched to it at the last
    /// step recorded, else the last one matched to it, else its own index
    /// (the cue's).
    pub fn owners(&self) -> Vec<usize> {
        let n = self.matched.len();
        let mut owner: Vec<Option<usize>> = vec![None; n];
        for source in [&self.matched, &self.last] {
            for (j, k) in source.iter().enumerate() {
                if let Some(k) = *k {
                    if k < n && owner[k].is_none() {
                        owner[k] = Some(j);
                    }
                }
            }
        }
        owner
            .iter()
            .enumerate()
            .map(|(k, o)| o.unwrap_or(k))
            .collect()
    }

    /// Records one step: the tracks' and the castaways' positions.
    pub fn record(&mut self, tracks: &[[f64; 2]], truths: &[[f64; 2]]) {
        let within = |k: usize, j: usize| dist(tracks[k], truths[j]) <= MOT_THRESHOLD_M;
        let mut now: Vec<Option<usize>> = vec![None; truths.len()];
        let mut taken = vec![false; tracks.len()];
        for (j, m) in self.matched.iter().enumerate() {
            if let Some(k) = *m {
                if k < tracks.len() && !taken[k] && within(k, j) {
                    now[j] = Some(k);
                    taken[k] = true;
                }
            }
        }
        self.match_the_rest(tracks, truths, &mut now, &mut taken);
        for (j, m) in now.iter().enumerate() {
            match (*m, self.matched[j]) {
                (Some(k), _) => {
                    if self.last[j].is_some_and(|l| l != k) {
                        self.counts.switches += 1;
                    }
                    self.last[j] = Some(k);
                }
                (None, Some(_)) => self.counts.fragmentations += 1,
                (None, None) => {}
            }
        }
        self.counts.false_track_steps += taken.iter().filter(|t| !**t).count() as u64;
        self.matched = now;
    }

    /// Step 2: the least-distance assignment of the unmatched castaways
    /// (rows) to the free tracks within the threshold, a castaway allowed
    /// none at the threshold's cost.
    fn match_the_rest(
        &self,
        tracks: &[[f64; 2]],
        truths: &[[f64; 2]],
        now: &mut [Option<usize>],
        taken: &mut [bool],
    ) {
        let rows: Vec<usize> = (0..truths.len()).filter(|&j| now[j].is_none()).collect();
        let free: Vec<usize> = (0..tracks.len()).filter(|&k| !taken[k]).collect();
        let near: Vec<(usize, usize, f64)> = rows
            .iter()
            .enumerate()
            .flat_map(|(r, &j)| {
                free.iter().enumerate().filter_map(move |(c, &k)| {
                    let d = dist(tracks[k], truths[j]);
                    (d <= MOT_THRESHOLD_M).then_some((r, c, d))
                })
            })
            .collect();
        if near.is_empty() {
            return;
        }
        let cols = free.len() + rows.len();
        let mut cost = vec![FORBIDDEN; rows.len() * cols];
        for r in 0..rows.len() {
            cost[r * cols + free.len() + r] = MOT_THRESHOLD_M;
        }
        for &(r, c, d) in &near {
            cost[r * cols + c] = d;
        }
        for (r, &c) in min_cost_assignment(&cost, rows.len(), cols)
            .iter()
            .enumerate()
        {
            if c < free.len() {
                now[rows[r]] = Some(free[c]);
                taken[free[c]] = true;
            }
        }
    }
}

/// The castaways no confident track is on, whatever its label: the truths
/// left unmatched by a largest matching of truths to tracks within
/// `max_error` (m) whose position-block trace is at most `max_trace` (m²),
/// found as the least-cost assignment with a miss cost above any matching's
/// total distance. The label-free twin of [`crate::metrics::is_lost`].
pub fn lost_unlabelled(
    tracks: &[[f64; 2]],
    traces_pos: &[f64],
    truths: &[[f64; 2]],
    max_error: f64,
    max_trace: f64,
) -> usize {
    let (rows, free) = (truths.len(), tracks.len());
    if rows == 0 {
        return 0;
    }
    let cols = free + rows;
    let miss = (rows as f64 + 1.0) * max_error.max(1.0);
    let mut cost = vec![FORBIDDEN; rows * cols];
    for (j, truth) in truths.iter().enumerate() {
        cost[j * cols + free + j] = miss;
        for (k, track) in tracks.iter().enumerate() {
            let d = dist(*track, *truth);
            if d <= max_error && traces_pos[k] <= max_trace {
                cost[j * cols + k] = d;
            }
        }
    }
    min_cost_assignment(&cost, rows, cols)
        .iter()
        .filter(|&&c| c >= free)
        .count()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn swapped_tracks_lose_no_castaway_unlabelled() {
        let truths = [[0.0, 0.0], [30.0, 0.0]];
        let swapped = [[30.5, 0.0], [0.5, 0.0]];
        assert_eq!(
            lost_unlabelled(&swapped, &[1.0, 1.0], &truths, 10.0, 100.0),
            0
        );
        // A track too uncertain does not cover its castaway.
        assert_eq!(
            lost_unlabelled(&swapped, &[1.0, 200.0], &truths, 10.0, 100.0),
            1
        );
        // Both tracks on one castaway: the other is lost.
        let merged = [[0.2, 0.0], [0.5, 0.0]];
        assert_eq!(
            lost_unlabelled(&merged, &[1.0, 1.0], &truths, 10.0, 100.0),
            1
        );
    }

    #[test]
    fn two_tracks_that_swap_count_two_switches() {
        let mut t = IdentityTracker::new(2);
        let truths = [[0.0, 0.0], [20.0, 0.0]];
        t.record(&[[0.5, 0.0], [19.5, 0.0]], &truths);
        assert_eq!(t.counts, IdentityCounts::default());
        t.record(&[[19.8, 0.0], [0.2, 0.0]], &truths);
        assert_eq!(t.counts.switches, 2);
        assert_eq!(t.counts.fragmentations, 0);
        // They stay swapped: no further switch.
        t.record(&[[19.9, 0.0], [0.1, 0.0]], &truths);
        assert_eq!(t.counts.switches, 2);
    }

    #[test]
    fn a_track_that_wanders_off_fragments_and_is_a_false_track() {
        let mut t = IdentityTracker::new(1);
        t.record(&[[0.0, 0.0]], &[[0.0, 0.0]]);
        t.record(&[[5.0, 0.0]], &[[0.0, 0.0]]);
        assert_eq!(t.counts.fragmentations, 1);
        assert_eq!(t.counts.false_track_steps, 1);
        // Back on its castaway: the same track, no switch.
        t.record(&[[1.0, 0.0]], &[[0.0, 0.0]]);
        assert_eq!(t.counts.switches, 0);
        assert_eq!(t.counts.fragmentations, 1);
    }

    #[test]
    fn persistence_keeps_a_match_a_closer_track_would_steal() {
        let mut t = IdentityTracker::new(2);
        // Castaway 0 far from castaway 1; track 1 drifts to within 1 m of
        // castaway 0 while track 0 stays within 2 m of it: castaway 0 keeps track 0.
        let truths = [[0.0, 0.0], [30.0, 0.0]];
        t.record(&[[2.0, 0.0], [1.0, 0.5]], &truths);
        assert_eq!(t.counts.switches, 0);
        assert_eq!(t.counts.false_track_steps, 1);
        assert_eq!(t.counts.fragmentations, 1);
    }
}
