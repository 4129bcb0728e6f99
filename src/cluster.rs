//! Target clustering and cluster assignment (paper §III-A, MODEL.md §6).
//!
//! Input: each target's current estimated position and its Kalman prediction
//! `K` steps ahead. Displacement and travel angle go from the first to the
//! second. The algorithm, fully deterministic (targets and groups are visited in
//! index order, ties go to the lower index):
//!
//! 1. *Split.* Start with one group of every target. While some group has a
//!    member farther than `d_g` from the group's centroid (of predicted
//!    positions), the farthest such member leaves to start a group of its own.
//! 2. *Merge.* While two groups have centroids closer than `d_g` and mean travel
//!    angles (the angle of the mean displacement) differing by less than `Δ_g`,
//!    the pair with the lowest indices merges. A group whose mean displacement
//!    is shorter than [`STILL_DISPLACEMENT`] has no meaningful angle and is
//!    compatible with any other.
//!
//! Assignment: agents in planning order take the nearest group (horizontal
//! distance from the agent to the centroid of the group's *current* estimates)
//! not yet taken; once every group is taken, an agent takes the group with the
//! most castaways (ties: the nearer, then the lower index).
//!
//! *Cover-all* assignment (`clustering.cover_all`, [`assign_cover_all`]), beyond
//! the paper: the same first pass, then no group is left without a drone and
//! spare drones go where they lower the objective most:
//! - with more groups than drones, every group left untaken joins the cluster
//!   of the drone nearest to its centroid (so one drone's MPC problem holds
//!   several groups and trades them off);
//! - with more drones than groups, each spare drone, in planning order, joins
//!   the group with the largest `S_g / (n_g (n_g + 1))`, where `S_g` is the sum
//!   of the group's fused `tr(P)` and `n_g` the drones it has: if information
//!   from `n` drones adds, a group's covariance sum scales as `S_g / n_g`, and
//!   one more drone lowers it by that amount (ties: the nearer, then the lower
//!   index).
//!
//! *Implementation and cost* ([`cluster_targets`]). The split peels the
//! farthest member off the first group with a running centroid and a
//! rigorous bound on its rounding, deciding literally only within the bound.
//! Each member is keyed by its distance at its last look less the
//! centroid's path length then, so that key plus path is an upper bound on
//! its distance now for every member at once and no move of the centroid
//! reorders the keys; members sit in buckets of keys (as many buckets as
//! members over the keys' first range), and a lookup reads buckets from the
//! top down to one holding a member whose bound is below the cut. A lookup
//! that would read more than an eighth of the members rebuilds the buckets
//! (a far outlier leaving moves the centroid far). The former method (the
//! members sorted by distance to a reference point moved to the centroid
//! every O(C) lookups, each move an O(C) pass) cost C^(4/3) on a dense
//! crowd. Callgrind, `cluster_targets` inclusive over 100 steps of
//! `scenarios/scale/dense-c1000-n10.toml` / `dense-c10000-n10.toml`: 518 M /
//! 9,377 M instructions before (18× for 10× the castaways), 337 M / 3,676 M
//! after (10.9×; the whole missions: 2,294 M / 18,944 M). What remains
//! grows with the number of splits (about log C looks per member) and the merge (linear: about 2,000 instructions per
//! join at C = 1,000 and 1,700 at C = 10,000, the partner search over the
//! 3 × 3 cells around a centroid being most of it); a finer merge grid, a
//! kd-tree for the farthest member and tighter bounds (a reference point per
//! bucket set instead of the path) were not tried.

use std::cell::Cell;

/// Mean displacements shorter than this (m) carry no travel direction.
pub const STILL_DISPLACEMENT: f64 = 1e-3;

/// One target as seen by the clustering.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ClusterInput {
    pub current: [f64; 2],
    pub predicted: [f64; 2],
}

/// Groups of target indices, each sorted, groups ordered by their smallest member.
///
/// The result is exactly that of the rules in the module docs applied one
/// split and one merge at a time (the literal loop is kept as the test
/// oracle), bit for bit. The split peels members off by a running centroid
/// with a rigorous rounding bound, falling back on the literal sequential
/// centroid only for decisions within the bound (see [`Peeling`]): each
/// split reads the members whose distance bound reaches the farthest
/// distance, found in buckets of keys that the centroid's movement never
/// reorders, instead of all C (O(C·S) for S splits at worst, when every
/// decision is within the bound, as the literal rule always costs). The
/// merge resumes its lowest-index scan instead of restarting it and finds
/// partners on a grid of cells a little wider than d_g: O(G·k) pair tests
/// for G groups with k neighbours each; a merge sums the joined group as it
/// joins the member chains, and reads a travel angle only when a test needs it.
///
/// Cost on a dense crowd (every target but a few dozen splits off): each
/// split recomputes the distances of the members whose bound — distance at
/// their last look plus the centroid's path since — reaches the farthest
/// distance, about 8 members per split at C = 1,000 and 13 at C = 10,000
/// (the count grows with log C: a member's bound is looked at again each
/// time the path and the shrinking farthest distance close the gap to it,
/// which halves the gap about every time), in buckets about as wide as the
/// farthest distance over C. Measured by callgrind over 100 steps of
/// `scenarios/scale/dense-c{1000,10000}-n10.toml`: see the module docs.
pub fn cluster_targets(targets: &[ClusterInput], distance: f64, angle_deg: f64) -> Vec<Vec<usize>> {
    if targets.is_empty() {
        return Vec::new();
    }
    let (first, singles) = split(targets, distance);
    let mut groups = merge(targets, &first, &singles, distance, angle_deg.to_radians());
    groups.sort_by_key(|g| g[0]);
    groups
}

/// Marks the end of a member chain in [`Chains`].
const END: usize = usize::MAX;

/// The merge phase's groups as chains of members in increasing order
/// through the targets (`next[j]`: the member after `j` in its group), so
/// that joining two groups merges their chains without allocating.
struct Chains {
    head: Vec<usize>,
    next: Vec<usize>,
}

impl Chains {
    /// The groups of the split: `first` (sorted), then each single.
    fn new(first: &[usize], singles: &[usize], targets: usize) -> Chains {
        let mut next = vec![END; targets];
        for w in first.windows(2) {
            next[w[0]] = w[1];
        }
        let mut head = Vec::with_capacity(singles.len() + 1);
        head.push(first.first().copied().unwrap_or(END));
        head.extend_from_slice(singles);
        Chains { head, next }
    }

    fn members(&self, g: usize) -> impl Iterator<Item = usize> + Clone + '_ {
        std::iter::successors(Some(self.head[g]).filter(|&j| j != END), |&j| {
            Some(self.next[j]).filter(|&k| k != END)
        })
    }

    /// Group `higher`'s members join group `lower`'s, in increasing order,
    /// each visited in that order.
    fn join(&mut self, lower: usize, higher: usize, mut visit: impl FnMut(usize)) {
        let (mut a, mut b) = (
            self.head[lower],
            std::mem::replace(&mut self.head[higher], END),
        );
        let mut tail = END;
        while a != END || b != END {
            let take = if b == END || (a != END && a < b) {
                let j = a;
                a = self.next[j];
                j
            } else {
                let j = b;
                b = self.next[j];
                j
            };
            visit(take);
            if tail == END {
                self.head[lower] = take;
            } else {
                self.next[tail] = take;
            }
            tail = take;
        }
        if tail != END {
            self.next[tail] = END;
        }
    }
}

/// Relative margin under which a squared distance decides a comparison of
/// `hypot` values without computing them (both roundings are far below it).
const SQUARED_MARGIN: f64 = 1e-12;

/// The split phase. Only the first group ever holds more than one member (a
/// member that leaves starts a singleton), so the phase peels members off
/// that group one at a time. Returns the first group's members and the
/// singletons' members in the order they left. [`Peeling`] does it when
/// every predicted coordinate and `distance` are moderate finite numbers,
/// the literal scans otherwise.
fn split(targets: &[ClusterInput], distance: f64) -> (Vec<usize>, Vec<usize>) {
    match Peeling::new(targets, distance) {
        Some(mut peeling) => peeling.run(),
        None => split_by_scans(targets, distance),
    }
}

/// Unit roundoff of f64.
const UNIT_ROUNDOFF: f64 = f64::EPSILON / 2.0;

/// Absolute slack for underflow in the squares of a distance (a square
/// below the normal range loses at most this much of its root).
const UNDERFLOW_SLACK: f64 = 1e-150;

/// Relative slack that covers every rounding of one distance evaluation (a
/// subtraction, two squares, a sum and a root or `hypot`: about 6 units of
/// roundoff, taken 450 times over).
const DISTANCE_SLACK: f64 = 1e-13;

/// Peeling members off the first group without rescanning it at every
/// split. The literal rule computes the centroid as a sequential sum in
/// member order, which cannot be updated exactly when a member leaves; so
/// the peeling keeps a running sum instead and a rigorous bound on how far
/// the centroid it gives can be from the literal one (the sum's error as
/// each member leaves, plus the error of the literal sequential sum). Every
/// distance it computes is then within a margin of the literal distance.
///
/// The farthest member is looked up by a key per member that bounds its
/// distance to the centroid without going stale: its distance to the
/// centroid of the lookup that last computed it, less the length of the
/// path the centroid had travelled by then ([`Peeling::path`]). Key plus
/// the path travelled since bounds the distance now (the triangle
/// inequality along the path), for every member at once, so the order of
/// the keys never changes as the centroid moves. The members sit in
/// [`Buckets`] by key; a lookup computes the distances of the members of
/// the highest buckets, bucket by bucket, until a bucket holds a member
/// whose bound is below `distance` or below the farthest distance found
/// less twice the margin (every later bucket holds lower keys), and
/// re-keys each. Only when the decision (which member is the farthest,
/// whether it is beyond `distance`) is within the margin is the literal
/// centroid computed and the close candidates compared exactly as the
/// literal rule does. A lookup that would look at more than an eighth of
/// the members rebuilds the buckets instead (every key recomputed, the
/// path restarted).
struct Peeling<'a> {
    targets: &'a [ClusterInput],
    distance: f64,
    alive: Vec<bool>,
    count: usize,
    /// The running sum of the members' predicted positions.
    sum: [f64; 2],
    /// A bound on |sum − the exact real sum of the members| per coordinate.
    sum_error: [f64; 2],
    /// A bound on the sum of |coordinate| over any set of targets.
    abs_sum: [f64; 2],
    /// The members (but those the current lookup took out) by key.
    buckets: Buckets,
    /// The centroid of the last lookup.
    last: [f64; 2],
    /// A bound on the length of the centroid's path from lookup to lookup
    /// since the buckets were built.
    path: f64,
    /// A bound on every distance in a key.
    longest: f64,
    /// Members the current lookup took out of the buckets, with their distance.
    taken: Vec<(usize, f64)>,
    /// A member to start the next lookup with.
    hint: Option<usize>,
    candidates: Vec<(usize, f64)>,
    /// Members looked at by lookups, bucket rebuilds, and decisions taken literally.
    visits: usize,
    rebuilds: usize,
    literal_decisions: usize,
}

/// What a lookup found: the farthest distance computed and the margin of
/// every computed distance.
struct Lookup {
    best: f64,
    margin: f64,
}

impl<'a> Peeling<'a> {
    /// `None` unless `distance` and every predicted coordinate are finite
    /// and moderate (so no square overflows and every bound holds).
    fn new(targets: &'a [ClusterInput], distance: f64) -> Option<Peeling<'a>> {
        let moderate = |x: f64| x.is_finite() && x.abs() <= 1e100;
        let suits = moderate(distance)
            && distance >= 1e-100
            && targets.len() <= 1_000_000
            && targets
                .iter()
                .all(|t| t.predicted.iter().all(|&x| moderate(x)));
        if !suits {
            return None;
        }
        let n = targets.len();
        let mut abs_sum = [0.0f64; 2];
        for t in targets {
            abs_sum[0] += t.predicted[0].abs();
            abs_sum[1] += t.predicted[1].abs();
        }
        // A sum of n ≤ 10^6 non-negative terms is within γ_n < 10^-9 of exact.
        let abs_sum = abs_sum.map(|a| a * (1.0 + 1e-9) + UNDERFLOW_SLACK);
        let mut peeling = Peeling {
            targets,
            distance,
            alive: vec![true; n],
            count: n,
            sum: [0.0; 2],
            sum_error: [0.0; 2],
            abs_sum,
            buckets: Buckets::new(n),
            last: [0.0; 2],
            path: 0.0,
            longest: 0.0,
            taken: Vec::new(),
            hint: None,
            candidates: Vec::new(),
            visits: 0,
            rebuilds: 0,
            literal_decisions: 0,
        };
        let c = peeling.sum_members_in_order();
        peeling.rebuild(c);
        Some(peeling)
    }

    /// Sets the running sum to the literal sequential sum of the members and
    /// returns the literal centroid (both as [`centroid`] computes them: the
    /// sums in member order from 0, over the count).
    fn sum_members_in_order(&mut self) -> [f64; 2] {
        let (mut sx, mut sy) = (0.0, 0.0);
        for (t, _) in self.targets.iter().zip(&self.alive).filter(|(_, &a)| a) {
            sx += t.predicted[0];
            sy += t.predicted[1];
        }
        self.sum = [sx, sy];
        self.sum_error = self.sequential_sum_error();
        self.centroid()
    }

    /// A bound on the error of the literal sequential sum of the members:
    /// γ_{n−1} Σ|x| ≤ 1.01 (n − 1) u Σ|x|.
    fn sequential_sum_error(&self) -> [f64; 2] {
        let k = self.count.saturating_sub(1) as f64;
        self.abs_sum.map(|a| 1.01 * k * UNIT_ROUNDOFF * a)
    }

    /// The centroid from the running sum.
    fn centroid(&self) -> [f64; 2] {
        let n = self.count as f64;
        [self.sum[0] / n, self.sum[1] / n]
    }

    /// A bound on |centroid() − the literal centroid|, summed over both
    /// coordinates: both are within their sums' errors over n, plus one
    /// rounding of the division, of the exact centroid.
    fn centroid_gap(&self) -> f64 {
        let n = self.count as f64;
        let literal = self.sequential_sum_error();
        let gap: f64 = (0..2)
            .map(|k| {
                (literal[k] + 1.01 * self.sum_error[k] + 3.0 * UNIT_ROUNDOFF * self.abs_sum[k]) / n
            })
            .sum();
        gap * 1.01
    }

    /// Adds the centroid's move to `c` to the path: the computed step,
    /// widened past its rounding, and the sum rounded up.
    fn move_to(&mut self, c: [f64; 2]) {
        if c != self.last {
            let step =
                distance_to(c, self.last) * (1.0 + 2.0 * DISTANCE_SLACK) + 2.0 * UNDERFLOW_SLACK;
            self.path = (self.path + step) * (1.0 + 4.0 * UNIT_ROUNDOFF);
            self.last = c;
        }
    }

    /// An upper bound on the computed distance from the centroid to a
    /// member with a key, as a function of the key (increasing). With `d_k`
    /// a distance computed at path `p_k`, the true distance now is at most
    /// `d_k (1 + 2s) + 2v + path − p_k` (s, v: [`DISTANCE_SLACK`],
    /// [`UNDERFLOW_SLACK`]); the key and the sum below round by less than
    /// `s (longest + path)`.
    fn bound(&self) -> impl Fn(f64) -> f64 {
        let path = self.path;
        let slack = DISTANCE_SLACK * (3.0 * self.longest + 2.0 * path) + 2.0 * UNDERFLOW_SLACK;
        move |key| (key + path + slack) * (1.0 + DISTANCE_SLACK) + UNDERFLOW_SLACK
    }

    /// A key below which [`bound`](Self::bound) is below a threshold, as a
    /// function of the threshold: the bound inverted, less a relative 10^-12
    /// for its roundings. Members whose key is not below it may or may not
    /// reach the threshold.
    fn key_below(&self) -> impl Fn(f64) -> f64 {
        let path = self.path;
        let slack = DISTANCE_SLACK * (3.0 * self.longest + 2.0 * path) + 2.0 * UNDERFLOW_SLACK;
        move |t| {
            let key = (t - UNDERFLOW_SLACK) / (1.0 + DISTANCE_SLACK) - slack - path;
            key - 1e-12 * (key.abs() + path + slack + t.abs())
        }
    }

    /// Recomputes every member's key at centroid `c`, with the path
    /// restarted, into buckets about as many as the members.
    fn rebuild(&mut self, c: [f64; 2]) {
        self.path = 0.0;
        self.last = c;
        self.taken.clear();
        let (targets, alive) = (self.targets, &self.alive);
        let keys = &mut self.buckets.key;
        let mut longest = 0.0f64;
        for j in (0..targets.len()).filter(|&j| alive[j]) {
            keys[j] = distance_to(targets[j].predicted, c);
            longest = longest.max(keys[j]);
        }
        self.longest = longest;
        self.buckets.refill(longest, self.count, alive);
    }

    /// Target `j` leaves the first group.
    fn remove(&mut self, j: usize) {
        self.alive[j] = false;
        self.count -= 1;
        for k in 0..2 {
            self.sum[k] -= self.targets[j].predicted[k];
            // One rounding of the subtraction: at most u |result| (1 + u).
            self.sum_error[k] += 1.01 * UNIT_ROUNDOFF * self.sum[k].abs();
        }
    }

    /// The member the literal rule splits off next, if any.
    fn farthest_beyond_distance(&mut self) -> Option<usize> {
        let c = self.centroid();
        self.move_to(c);
        let found = match self.look_up(c, self.count / 8 + 64) {
            Some(found) => found,
            None => {
                self.rebuilds += 1;
                self.rebuild(c);
                self.look_up(c, usize::MAX)?
            }
        };
        let (floor, low) = (
            self.distance - found.margin,
            found.best - 2.0 * found.margin,
        );
        // Members left out are below the literal farthest distance or at most `distance`.
        self.candidates.clear();
        self.candidates
            .extend(self.taken.iter().filter(|&&(_, d)| d > floor && d >= low));
        match self.candidates.as_slice() {
            [] => None,
            &[(j, d)] if d - found.margin > self.distance => Some(j),
            _ => self.decide_literally(),
        }
    }

    /// Computes the distances of the members of the highest buckets, down
    /// to a bucket with a member whose bound shows it (and every later
    /// bucket) below `distance` or below the farthest found by more than
    /// twice the margin. Members whose new key could still reach that cut
    /// are taken out (into `taken`), the others re-keyed. The farthest
    /// member put back by the last lookup starts the search (its distance
    /// now is a farthest distance found). `None` once past `limit` members
    /// looked at (the buckets are then to be rebuilt).
    fn look_up(&mut self, c: [f64; 2], limit: usize) -> Option<Lookup> {
        let gap = self.centroid_gap();
        // Every key is at most `longest`: its bound is one on every computed distance.
        let reach = self.bound()(self.longest);
        // |computed distance − literal distance| ≤ margin for every member.
        let margin =
            gap * (1.0 + DISTANCE_SLACK) + DISTANCE_SLACK * (reach + gap) + 2.0 * UNDERFLOW_SLACK;
        let floor = self.distance - margin;
        let key_below = self.key_below();
        let (targets, path, taken) = (self.targets, self.path, &mut self.taken);
        let mut best = self
            .hint
            .map_or(f64::NEG_INFINITY, |j| distance_to(targets[j].predicted, c));
        // Keys below this cannot reach the cut.
        let mut cut = key_below(floor.max(best - 2.0 * margin));
        let looked_at = self.buckets.scan(limit, |j, key| {
            if key < cut {
                return Verdict::Below;
            }
            let d = distance_to(targets[j].predicted, c);
            if d > best {
                best = d;
                cut = key_below(floor.max(best - 2.0 * margin));
            }
            if d - path >= cut {
                taken.push((j, d));
                Verdict::Take
            } else {
                Verdict::Rekey(d - path)
            }
        })?;
        self.visits += looked_at;
        self.longest = self.longest.max(best);
        Some(Lookup { best, margin })
    }

    /// Puts the members taken out by the last lookup back (keyed by the
    /// distances it computed), the farthest of them as the next hint.
    fn put_back(&mut self) {
        let mut farthest = f64::NEG_INFINITY;
        self.hint = None;
        for (j, d) in self.taken.drain(..) {
            if self.alive[j] {
                self.buckets.insert(j, d - self.path);
                if d > farthest {
                    farthest = d;
                    self.hint = Some(j);
                }
            }
        }
    }

    /// The literal rule on the candidates: the literal centroid, then the
    /// first in member order of the farthest beyond `distance`.
    fn decide_literally(&mut self) -> Option<usize> {
        self.literal_decisions += 1;
        let c = self.sum_members_in_order();
        self.candidates.sort_unstable_by_key(|&(j, _)| j);
        let mut far: Option<(usize, f64)> = None;
        for &(j, _) in &self.candidates {
            let d = dist(self.targets[j].predicted, c);
            if d > self.distance && far.is_none_or(|(_, fd)| d > fd) {
                far = Some((j, d));
            }
        }
        far.map(|(j, _)| j)
    }

    /// The first group and the singletons in the order they left.
    fn run(&mut self) -> (Vec<usize>, Vec<usize>) {
        let mut singles = Vec::new();
        while self.count >= 2 {
            match self.farthest_beyond_distance() {
                Some(j) => {
                    self.remove(j);
                    self.put_back();
                    singles.push(j);
                }
                None => break,
            }
        }
        let first = (0..self.targets.len()).filter(|&j| self.alive[j]).collect();
        (first, singles)
    }
}

/// What [`Buckets::scan`] does with a target.
enum Verdict {
    /// It stays: its key cannot reach the scan's cut.
    Below,
    /// It takes a new key.
    Rekey(f64),
    /// It leaves the buckets.
    Take,
}

/// Targets in buckets by a key, highest keys first: bucket
/// `⌊(origin − key) / width⌋` (clamped to the buckets), a computation
/// monotone in the key, so every key in a bucket is above every key in a
/// later bucket. Each bucket is a list linked through the targets.
struct Buckets {
    key: Vec<f64>,
    /// The next target in the same bucket, [`NONE`] for none.
    next: Vec<u32>,
    /// The first target of each bucket, [`NONE`] for none.
    first: Vec<u32>,
    /// Buckets before this one are empty.
    top: usize,
    origin: f64,
    /// One over the width of a bucket.
    per_width: f64,
}

/// The end of a list in [`Buckets`].
const NONE: u32 = u32::MAX;

impl Buckets {
    /// Room for `targets` targets (at most [`NONE`]).
    fn new(targets: usize) -> Buckets {
        Buckets {
            key: vec![0.0; targets],
            next: vec![NONE; targets],
            first: Vec::new(),
            top: 0,
            origin: 0.0,
            per_width: 1.0,
        }
    }

    /// Empties the buckets and puts in every target of `members` by its
    /// key (at most `highest`): about `count` buckets over the keys down to
    /// 0, and room for as many again below.
    fn refill(&mut self, highest: f64, count: usize, members: &[bool]) {
        let buckets = 2 * count + 64;
        self.first.clear();
        self.first.resize(buckets, NONE);
        self.top = buckets;
        self.origin = highest;
        self.per_width = if highest > 1e-200 {
            count.max(1) as f64 / highest
        } else {
            1.0
        };
        for j in (0..members.len()).filter(|&j| members[j]) {
            let b = self.bucket(self.key[j]);
            self.link(j, b);
        }
    }

    fn bucket(&self, key: f64) -> usize {
        clamped_floor((self.origin - key) * self.per_width, self.first.len() - 1)
    }

    /// Target `j` with a new key.
    fn insert(&mut self, j: usize, key: f64) {
        self.key[j] = key;
        let b = self.bucket(key);
        self.link(j, b);
    }

    /// Links `j` at the front of bucket `b`.
    fn link(&mut self, j: usize, b: usize) {
        self.next[j] = self.first[b];
        self.first[b] = j as u32;
        self.top = self.top.min(b);
    }

    /// Visits the targets bucket by bucket from the first, each bucket
    /// whole, up to a bucket with a target found [`Verdict::Below`] (every
    /// later bucket holds lower keys); a target re-keyed moves to the bucket
    /// of its new key, one taken leaves. Returns the number of visits, or
    /// `None` (with the buckets left incomplete) at the visit past `limit`.
    fn scan(
        &mut self,
        limit: usize,
        mut visit: impl FnMut(usize, f64) -> Verdict,
    ) -> Option<usize> {
        let Buckets {
            key,
            next,
            first,
            top,
            origin,
            per_width,
        } = self;
        let last = first.len() - 1;
        let mut visits = 0;
        // Set again to the first bucket a target is linked into.
        let start = std::mem::replace(top, last);
        for b in start..=last {
            let mut j = std::mem::replace(&mut first[b], NONE);
            let mut below = false;
            while j != NONE {
                let at = j as usize;
                let after = next[at];
                if visits == limit {
                    return None;
                }
                visits += 1;
                let to = match visit(at, key[at]) {
                    Verdict::Below => {
                        below = true;
                        b
                    }
                    Verdict::Rekey(k) => {
                        key[at] = k;
                        clamped_floor((*origin - k) * *per_width, last)
                    }
                    Verdict::Take => {
                        j = after;
                        continue;
                    }
                };
                next[at] = first[to];
                first[to] = j;
                *top = (*top).min(to);
                j = after;
            }
            if below {
                break;
            }
        }
        Some(visits)
    }
}

/// `⌊x⌋` clamped to `0..=last` (NaN to 0), for `last` below 2^31.
fn clamped_floor(x: f64, last: usize) -> usize {
    // The cast truncates toward zero (a floor for x ≥ 0) and saturates,
    // NaN to 0.
    (x as i64).clamp(0, last as i64) as usize
}

/// The distance as the peeling computes it (a square root, cheaper than `hypot`).
fn distance_to(a: [f64; 2], b: [f64; 2]) -> f64 {
    let (dx, dy) = (a[0] - b[0], a[1] - b[1]);
    (dx * dx + dy * dy).sqrt()
}

/// The split phase by full scans, O(C) per split: the fallback of
/// [`split`] for inputs outside [`Peeling`]'s range. Each split scans the
/// first group once: its centroid, then its farthest member beyond
/// `distance` (the first in member order among equals).
fn split_by_scans(targets: &[ClusterInput], distance: f64) -> (Vec<usize>, Vec<usize>) {
    let mut members: Vec<usize> = (0..targets.len()).collect();
    let mut singles = Vec::new();
    // d ≤ distance for sure when d² is below this (no filter for odd thresholds).
    let below = if distance >= 0.0 && (distance * distance).is_finite() {
        distance * distance * (1.0 - SQUARED_MARGIN)
    } else {
        f64::NEG_INFINITY
    };
    while members.len() >= 2 {
        let c = centroid(members.iter().map(|&j| targets[j].predicted));
        let mut far: Option<(usize, f64)> = None;
        // d < the farthest d so far for sure when d² is below this.
        let mut beaten = below;
        for (pos, &j) in members.iter().enumerate() {
            let p = targets[j].predicted;
            let (dx, dy) = (p[0] - c[0], p[1] - c[1]);
            let sq = dx * dx + dy * dy;
            if sq < beaten {
                continue;
            }
            let d = dx.hypot(dy);
            if d > distance && far.is_none_or(|(_, fd)| d > fd) {
                far = Some((pos, d));
                beaten = beaten.max(sq * (1.0 - SQUARED_MARGIN));
            }
        }
        match far {
            Some((pos, _)) => singles.push(members.remove(pos)),
            None => break,
        }
    }
    (members, singles)
}

/// What the merge rule reads of a group: computed once per group version.
#[derive(Debug, Clone)]
struct GroupSummary {
    centroid: [f64; 2],
    /// No meaningful travel direction ([`STILL_DISPLACEMENT`]).
    still: bool,
    /// The mean displacement.
    displacement: [f64; 2],
    /// Its angle once a merge test has read it.
    angle: Cell<Option<f64>>,
}

impl GroupSummary {
    fn of(targets: &[ClusterInput], members: impl Iterator<Item = usize>) -> GroupSummary {
        let mut sums = GroupSums::default();
        for j in members {
            sums.add(&targets[j]);
        }
        sums.summary()
    }

    /// The angle of the mean displacement.
    fn angle(&self) -> f64 {
        let angle = self
            .angle
            .get()
            .unwrap_or_else(|| self.displacement[1].atan2(self.displacement[0]));
        self.angle.set(Some(angle));
        angle
    }
}

/// The sums behind a [`GroupSummary`], added member by member in increasing
/// order (the sequential sums of [`centroid`] and [`mean_displacement`]).
#[derive(Default)]
struct GroupSums {
    predicted: [f64; 2],
    displacement: [f64; 2],
    count: usize,
}

impl GroupSums {
    fn add(&mut self, t: &ClusterInput) {
        for k in 0..2 {
            self.predicted[k] += t.predicted[k];
            self.displacement[k] += t.predicted[k] - t.current[k];
        }
        self.count += 1;
    }

    fn summary(&self) -> GroupSummary {
        let n = self.count as f64;
        let d = self.displacement.map(|x| x / n);
        GroupSummary {
            centroid: self.predicted.map(|x| x / n),
            still: shorter_than(d, STILL_DISPLACEMENT),
            displacement: d,
            angle: Cell::new(None),
        }
    }
}

/// Whether `hypot(v) < limit`, decided by the squared length when it is
/// far enough from the squared limit (for a limit of moderate size).
fn shorter_than(v: [f64; 2], limit: f64) -> bool {
    let (sq, squared) = (v[0] * v[0] + v[1] * v[1], limit * limit);
    // Both roundings are far below the margin (NaN falls through to `hypot`).
    if limit > 0.0 && (1e-280..=1e280).contains(&squared) {
        if sq < squared * (1.0 - SQUARED_MARGIN) {
            return true;
        }
        if sq > squared * (1.0 + SQUARED_MARGIN) {
            return false;
        }
    }
    v[0].hypot(v[1]) < limit
}

/// The merge test of groups `a` (the lower index) and `b`: centroids closer
/// than `distance` and compatible travel angles, as the literal rule computes them.
fn mergeable(a: &GroupSummary, b: &GroupSummary, distance: f64, max_angle: f64) -> bool {
    let gap = [a.centroid[0] - b.centroid[0], a.centroid[1] - b.centroid[1]];
    if !shorter_than(gap, distance) {
        return false;
    }
    if a.still || b.still {
        return true;
    }
    let diff = (a.angle() - b.angle()).rem_euclid(std::f64::consts::TAU);
    let diff = diff.min(std::f64::consts::TAU - diff);
    diff < max_angle
}

/// Where merge partners are looked up: a dense grid of group centroids over
/// the box of the predicted positions, with cells a little wider than the
/// merge distance (so a partner is in one of the 3 × 3 cells around a
/// centroid, with room for rounding; wider still when the box would need
/// too many cells), or every group when the coordinates do not suit a grid
/// (a non-finite value, a huge coordinate, an unbounded or zero distance).
enum Partners {
    Grid(Grid),
    All,
}

/// The merge grid: each cell's live groups in a list linked through the
/// groups, in increasing order.
struct Grid {
    cell: f64,
    origin: [f64; 2],
    /// Cells per row and per column.
    size: [usize; 2],
    /// The first group of each cell (row-major), `END` for none.
    first: Vec<usize>,
    /// The next and previous group in the same cell.
    next: Vec<usize>,
    previous: Vec<usize>,
}

/// Cells of the merge grid per side at most (so that a centroid's cell
/// coordinate is at most this, and rounding moves it by far less than the
/// slack of [`CELL_WIDENING`]).
const MAX_CELLS_PER_SIDE: f64 = 4096.0;

/// Cell width over the merge distance: two centroids closer than the
/// distance (as `hypot` computes it) lie in neighbouring cells.
const CELL_WIDENING: f64 = 1.001;

impl Partners {
    fn new(targets: &[ClusterInput], summaries: &[GroupSummary], distance: f64) -> Partners {
        let moderate = |x: f64| x.is_finite() && x.abs() <= 1e100;
        let suits = moderate(distance)
            && distance > 0.0
            && targets
                .iter()
                .all(|t| t.predicted.iter().all(|&x| moderate(x)));
        if !suits {
            return Partners::All;
        }
        let (mut lo, mut hi) = ([f64::INFINITY; 2], [f64::NEG_INFINITY; 2]);
        for t in targets {
            for k in 0..2 {
                lo[k] = lo[k].min(t.predicted[k]);
                hi[k] = hi[k].max(t.predicted[k]);
            }
        }
        let span = [hi[0] - lo[0], hi[1] - lo[1]];
        // About four cells per group at most, and at most MAX_CELLS_PER_SIDE a side.
        let budget = (4 * summaries.len() + 64) as f64;
        let cell = (distance * CELL_WIDENING)
            .max((span[0] * span[1] / budget).sqrt())
            .max(span[0].max(span[1]) / (MAX_CELLS_PER_SIDE - 1.0));
        let size = span.map(|w| (w / cell).floor() as usize + 1);
        let mut grid = Grid {
            cell,
            origin: lo,
            size,
            first: vec![END; size[0] * size[1]],
            next: vec![END; summaries.len()],
            previous: vec![END; summaries.len()],
        };
        // Inserted in decreasing order, each at the front of its cell.
        for (g, s) in summaries.iter().enumerate().rev() {
            let c = grid.cell_of(s);
            grid.next[g] = grid.first[c];
            if grid.first[c] != END {
                grid.previous[grid.first[c]] = g;
            }
            grid.first[c] = g;
        }
        Partners::Grid(grid)
    }

    /// Group `g`'s summary changed from `before` to `after`.
    fn moved(&mut self, g: usize, before: &GroupSummary, after: &GroupSummary) {
        if let Partners::Grid(grid) = self {
            if grid.cell_of(before) != grid.cell_of(after) {
                grid.remove(g, before);
                grid.insert(g, after);
            }
        }
    }

    fn remove(&mut self, g: usize, s: &GroupSummary) {
        if let Partners::Grid(grid) = self {
            grid.remove(g, s);
        }
    }

    /// The merge partner of `g` the literal scan meets first: the lowest
    /// live `x < g` mergeable with it (when `below`), else the lowest live
    /// `y > g`; with whether it is below.
    fn partner(
        &self,
        g: usize,
        below: bool,
        summaries: &[GroupSummary],
        alive: &[bool],
        distance: f64,
        max_angle: f64,
    ) -> Option<(usize, bool)> {
        let lower = |x: usize| mergeable(&summaries[x], &summaries[g], distance, max_angle);
        let higher = |y: usize| mergeable(&summaries[g], &summaries[y], distance, max_angle);
        match self {
            Partners::All => {
                let found_below = if below {
                    (0..g).find(|&x| alive[x] && lower(x))
                } else {
                    None
                };
                match found_below {
                    Some(x) => Some((x, true)),
                    None => (g + 1..alive.len())
                        .find(|&y| alive[y] && higher(y))
                        .map(|y| (y, false)),
                }
            }
            Partners::Grid(grid) => {
                // The (up to) 3 × 3 cells around g's, each list read up to
                // the first mergeable group or the best so far.
                let [kx, ky] = grid.key(&summaries[g]);
                let mut cells = [END; 9];
                let mut n = 0;
                for iy in ky.saturating_sub(1)..=(ky + 1).min(grid.size[1] - 1) {
                    for ix in kx.saturating_sub(1)..=(kx + 1).min(grid.size[0] - 1) {
                        cells[n] = iy * grid.size[0] + ix;
                        n += 1;
                    }
                }
                let cells = &cells[..n];
                if below {
                    let mut best = g;
                    for &c in cells {
                        let mut x = grid.first[c];
                        while x < best {
                            if lower(x) {
                                best = x;
                                break;
                            }
                            x = grid.next[x];
                        }
                    }
                    if best < g {
                        return Some((best, true));
                    }
                }
                let mut best = alive.len();
                for &c in cells {
                    let mut y = grid.first[c];
                    while y <= g {
                        y = grid.next[y];
                    }
                    while y < best {
                        if higher(y) {
                            best = y;
                            break;
                        }
                        y = grid.next[y];
                    }
                }
                (best < alive.len()).then_some((best, false))
            }
        }
    }
}

impl Grid {
    /// The cell of a centroid, clamped to the grid (a centroid can round to
    /// just outside the box of the positions).
    fn key(&self, s: &GroupSummary) -> [usize; 2] {
        [0, 1].map(|k| {
            clamped_floor(
                (s.centroid[k] - self.origin[k]) / self.cell,
                self.size[k] - 1,
            )
        })
    }

    fn cell_of(&self, s: &GroupSummary) -> usize {
        let [x, y] = self.key(s);
        y * self.size[0] + x
    }

    /// Links `g` into its cell's list, in increasing order.
    fn insert(&mut self, g: usize, s: &GroupSummary) {
        let c = self.cell_of(s);
        let (mut before, mut after) = (END, self.first[c]);
        while after < g {
            before = after;
            after = self.next[after];
        }
        self.next[g] = after;
        self.previous[g] = before;
        if after != END {
            self.previous[after] = g;
        }
        if before == END {
            self.first[c] = g;
        } else {
            self.next[before] = g;
        }
    }

    fn remove(&mut self, g: usize, s: &GroupSummary) {
        let (before, after) = (self.previous[g], self.next[g]);
        if after != END {
            self.previous[after] = before;
        }
        if before == END {
            let c = self.cell_of(s);
            self.first[c] = after;
        } else {
            self.next[before] = after;
        }
    }
}

/// The merge phase: repeatedly merges the lowest-index mergeable pair (the
/// higher group joins the lower), as the literal rule does, without
/// restarting the scan. Pairs of unchanged groups keep their verdict, so after
/// group `a` absorbed another, only pairs with `a` can have become mergeable:
/// the lowest `x < a` mergeable with `a` comes first, then `a`'s own row,
/// then the rows from the frontier on (every pair of a row below the frontier
/// was found unmergeable). Merged groups stay in place, emptied.
/// Returns the merged groups (each sorted) in index order.
fn merge(
    targets: &[ClusterInput],
    first: &[usize],
    singles: &[usize],
    distance: f64,
    max_angle: f64,
) -> Vec<Vec<usize>> {
    let summaries: Vec<GroupSummary> =
        std::iter::once(GroupSummary::of(targets, first.iter().copied()))
            .chain(
                singles
                    .iter()
                    .map(|&j| GroupSummary::of(targets, std::iter::once(j))),
            )
            .collect();
    let groups = Chains::new(first, singles, targets.len());
    let mut m = Merge {
        partners: Partners::new(targets, &summaries, distance),
        alive: vec![true; summaries.len()],
        summaries,
        targets,
        groups,
        distance,
        max_angle,
    };
    let mut frontier = 0;
    let mut changed: Option<usize> = None;
    loop {
        match changed {
            Some(a) => match m.partner(a, true) {
                Some((x, true)) => {
                    m.absorb(x, a);
                    changed = Some(x);
                }
                Some((y, _)) => m.absorb(a, y),
                None => {
                    frontier = frontier.max(a + 1);
                    changed = None;
                }
            },
            None => {
                while frontier < m.alive.len() && !m.alive[frontier] {
                    frontier += 1;
                }
                if frontier >= m.alive.len() {
                    break;
                }
                if let Some((y, _)) = m.partner(frontier, false) {
                    m.absorb(frontier, y);
                    changed = Some(frontier);
                } else {
                    frontier += 1;
                }
            }
        }
    }
    (0..m.alive.len())
        .filter(|&g| m.alive[g])
        .map(|g| m.groups.members(g).collect())
        .collect()
}

/// The state of the merge phase.
struct Merge<'a> {
    targets: &'a [ClusterInput],
    groups: Chains,
    summaries: Vec<GroupSummary>,
    alive: Vec<bool>,
    partners: Partners,
    distance: f64,
    max_angle: f64,
}

impl Merge<'_> {
    fn partner(&self, g: usize, below: bool) -> Option<(usize, bool)> {
        self.partners.partner(
            g,
            below,
            &self.summaries,
            &self.alive,
            self.distance,
            self.max_angle,
        )
    }

    /// Group `higher` joins group `lower`.
    fn absorb(&mut self, lower: usize, higher: usize) {
        self.partners.remove(higher, &self.summaries[higher]);
        let mut sums = GroupSums::default();
        let targets = self.targets;
        self.groups.join(lower, higher, |j| sums.add(&targets[j]));
        self.alive[higher] = false;
        let before = std::mem::replace(&mut self.summaries[lower], sums.summary());
        self.partners.moved(lower, &before, &self.summaries[lower]);
    }
}

#[cfg(test)]
fn mean_displacement(targets: &[ClusterInput], members: impl Iterator<Item = usize>) -> [f64; 2] {
    let (mut dx, mut dy, mut n) = (0.0, 0.0, 0usize);
    for j in members {
        dx += targets[j].predicted[0] - targets[j].current[0];
        dy += targets[j].predicted[1] - targets[j].current[1];
        n += 1;
    }
    let n = n as f64;
    [dx / n, dy / n]
}

pub fn centroid(points: impl Iterator<Item = [f64; 2]>) -> [f64; 2] {
    let (mut sx, mut sy, mut n) = (0.0, 0.0, 0.0);
    for p in points {
        sx += p[0];
        sy += p[1];
        n += 1.0;
    }
    if n == 0.0 {
        [0.0, 0.0]
    } else {
        [sx / n, sy / n]
    }
}

fn dist(a: [f64; 2], b: [f64; 2]) -> f64 {
    (a[0] - b[0]).hypot(a[1] - b[1])
}

/// Assigns a group to each agent: `result[agent] = group index`.
/// `agent_xy[agent]` is the agent's horizontal position; `order` the planning order.
pub fn assign_groups(
    groups: &[Vec<usize>],
    targets: &[ClusterInput],
    agent_xy: &[[f64; 2]],
    order: &[usize],
) -> Vec<usize> {
    let centroids: Vec<[f64; 2]> = groups
        .iter()
        .map(|g| centroid(g.iter().map(|&j| targets[j].current)))
        .collect();
    let mut taken = vec![false; groups.len()];
    let mut out = vec![0; agent_xy.len()];
    for &a in order {
        let p = agent_xy[a];
        let free = (0..groups.len()).filter(|&g| !taken[g]).min_by(|&x, &y| {
            dist(p, centroids[x])
                .total_cmp(&dist(p, centroids[y]))
                .then(x.cmp(&y))
        });
        let g = match free {
            Some(g) => g,
            None => (0..groups.len())
                .min_by(|&x, &y| {
                    groups[y]
                        .len()
                        .cmp(&groups[x].len())
                        .then(dist(p, centroids[x]).total_cmp(&dist(p, centroids[y])))
                        .then(x.cmp(&y))
                })
                .unwrap_or(0),
        };
        taken[g] = true;
        out[a] = g;
    }
    out
}

/// Cover-all assignment (see the module docs): `result[agent]` lists the
/// groups in the agent's cluster, its own first. `traces[j]` is target `j`'s
/// fused `tr(P)`.
pub fn assign_cover_all(
    groups: &[Vec<usize>],
    targets: &[ClusterInput],
    traces: &[f64],
    agent_xy: &[[f64; 2]],
    order: &[usize],
) -> Vec<Vec<usize>> {
    let centroids: Vec<[f64; 2]> = groups
        .iter()
        .map(|g| centroid(g.iter().map(|&j| targets[j].current)))
        .collect();
    let mut drones = vec![0usize; groups.len()];
    let mut out: Vec<Vec<usize>> = vec![Vec::new(); agent_xy.len()];
    let mut spare = Vec::new();
    for &a in order {
        let p = agent_xy[a];
        let free = (0..groups.len())
            .filter(|&g| drones[g] == 0)
            .min_by(|&x, &y| {
                dist(p, centroids[x])
                    .total_cmp(&dist(p, centroids[y]))
                    .then(x.cmp(&y))
            });
        match free {
            Some(g) => {
                drones[g] = 1;
                out[a].push(g);
            }
            None => spare.push(a),
        }
    }
    // More groups than drones: each untaken group joins the nearest drone.
    for g in 0..groups.len() {
        if drones[g] > 0 {
            continue;
        }
        let nearest = order.iter().copied().min_by(|&x, &y| {
            dist(agent_xy[x], centroids[g])
                .total_cmp(&dist(agent_xy[y], centroids[g]))
                .then(x.cmp(&y))
        });
        if let Some(a) = nearest {
            out[a].push(g);
        }
    }
    // More drones than groups: the largest marginal reduction S_g / (n_g (n_g + 1)).
    let sums: Vec<f64> = groups
        .iter()
        .map(|g| g.iter().map(|&j| traces[j]).sum())
        .collect();
    for a in spare {
        let p = agent_xy[a];
        let gain = |g: usize| {
            let n = drones[g] as f64;
            sums[g] / (n * (n + 1.0))
        };
        let best = (0..groups.len()).min_by(|&x, &y| {
            gain(y)
                .total_cmp(&gain(x))
                .then(dist(p, centroids[x]).total_cmp(&dist(p, centroids[y])))
                .then(x.cmp(&y))
        });
        if let Some(g) = best {
            drones[g] += 1;
            out[a].push(g);
        }
    }
    out
}

/// The literal loop of the rules (one split or merge per full rescan, every
/// centroid recomputed): the oracle [`cluster_targets`] is tested against.
#[cfg(test)]
pub(crate) mod oracle {
    use super::{centroid, dist, mean_displacement, ClusterInput, STILL_DISPLACEMENT};

    pub fn cluster_targets(
        targets: &[ClusterInput],
        distance: f64,
        angle_deg: f64,
    ) -> Vec<Vec<usize>> {
        if targets.is_empty() {
            return Vec::new();
        }
        let mut groups: Vec<Vec<usize>> = vec![(0..targets.len()).collect()];
        // 1. Split.
        loop {
            let mut split: Option<(usize, usize)> = None;
            for (g, members) in groups.iter().enumerate() {
                if members.len() < 2 {
                    continue;
                }
                let c = centroid(members.iter().map(|&j| targets[j].predicted));
                let mut far: Option<(usize, f64)> = None;
                for (pos, &j) in members.iter().enumerate() {
                    let d = dist(targets[j].predicted, c);
                    if d > distance && far.is_none_or(|(_, fd)| d > fd) {
                        far = Some((pos, d));
                    }
                }
                if let Some((pos, _)) = far {
                    split = Some((g, pos));
                    break;
                }
            }
            match split {
                Some((g, pos)) => {
                    let j = groups[g].remove(pos);
                    groups.push(vec![j]);
                }
                None => break,
            }
        }
        // 2. Merge.
        let max_angle = angle_deg.to_radians();
        loop {
            let mut pair: Option<(usize, usize)> = None;
            'outer: for a in 0..groups.len() {
                for b in a + 1..groups.len() {
                    let ca = centroid(groups[a].iter().map(|&j| targets[j].predicted));
                    let cb = centroid(groups[b].iter().map(|&j| targets[j].predicted));
                    if dist(ca, cb) < distance
                        && angles_compatible(targets, &groups[a], &groups[b], max_angle)
                    {
                        pair = Some((a, b));
                        break 'outer;
                    }
                }
            }
            match pair {
                Some((a, b)) => {
                    let moved = groups.remove(b);
                    groups[a].extend(moved);
                    groups[a].sort_unstable();
                }
                None => break,
            }
        }
        for g in &mut groups {
            g.sort_unstable();
        }
        groups.sort_by_key(|g| g[0]);
        groups
    }

    fn angles_compatible(
        targets: &[ClusterInput],
        a: &[usize],
        b: &[usize],
        max_angle: f64,
    ) -> bool {
        let da = mean_displacement(targets, a.iter().copied());
        let db = mean_displacement(targets, b.iter().copied());
        if da[0].hypot(da[1]) < STILL_DISPLACEMENT || db[0].hypot(db[1]) < STILL_DISPLACEMENT {
            return true;
        }
        let diff = (da[1].atan2(da[0]) - db[1].atan2(db[0])).rem_euclid(std::f64::consts::TAU);
        let diff = diff.min(std::f64::consts::TAU - diff);
        diff < max_angle
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn t(cx: f64, cy: f64, px: f64, py: f64) -> ClusterInput {
        ClusterInput {
            current: [cx, cy],
            predicted: [px, py],
        }
    }

    #[test]
    fn a_far_target_splits_off() {
        // Two targets together, one 30 m away, all drifting +x.
        let ts = [
            t(0.0, 0.0, 1.0, 0.0),
            t(2.0, 0.0, 3.0, 0.0),
            t(30.0, 0.0, 31.0, 0.0),
        ];
        // Centroid of predictions (11.67, 0): target 2 is 19.3 m away, the farthest.
        let g = cluster_targets(&ts, 10.0, 45.0);
        assert_eq!(g, vec![vec![0, 1], vec![2]]);
    }

    #[test]
    fn split_targets_with_the_same_heading_merge_and_opposite_ones_do_not() {
        // Four targets at x = 0 and two at x = 10 (d_g = 6): the two split off one
        // at a time (6.7 m, then 8 m from the shrinking centroid), and then merge
        // with each other, being 0 m apart, when their headings agree.
        let mut same: Vec<ClusterInput> = (0..4).map(|_| t(-1.0, 0.0, 0.0, 0.0)).collect();
        same.push(t(9.0, 0.0, 10.0, 0.0));
        same.push(t(9.0, 0.0, 10.0, 0.0));
        assert_eq!(
            cluster_targets(&same, 6.0, 45.0),
            vec![vec![0, 1, 2, 3], vec![4, 5]]
        );
        let mut opposite = same.clone();
        opposite[5] = t(11.0, 0.0, 10.0, 0.0);
        assert_eq!(
            cluster_targets(&opposite, 6.0, 45.0),
            vec![vec![0, 1, 2, 3], vec![4], vec![5]]
        );
    }

    #[test]
    fn agents_take_nearest_free_group_then_the_largest() {
        let ts = [
            t(0.0, 0.0, 0.0, 0.0),
            t(1.0, 0.0, 1.0, 0.0),
            t(50.0, 0.0, 50.0, 0.0),
        ];
        let groups = vec![vec![0, 1], vec![2]];
        let a = assign_groups(
            &groups,
            &ts,
            &[[45.0, 0.0], [40.0, 0.0], [49.0, 0.0]],
            &[0, 1, 2],
        );
        assert_eq!(a, vec![1, 0, 0]);
    }

    #[test]
    fn cover_all_gives_every_group_a_drone() {
        // Three groups, one drone: it keeps the nearest and adds the others.
        let ts = [
            t(0.0, 0.0, 0.0, 0.0),
            t(50.0, 0.0, 50.0, 0.0),
            t(100.0, 0.0, 100.0, 0.0),
        ];
        let groups = vec![vec![0], vec![1], vec![2]];
        let a = assign_cover_all(&groups, &ts, &[1.0; 3], &[[60.0, 0.0]], &[0]);
        assert_eq!(a, vec![vec![1, 0, 2]]);
        // Two drones: the untaken group 2 joins the drone nearer to it (agent 1).
        let a = assign_cover_all(&groups, &ts, &[1.0; 3], &[[0.0, 0.0], [40.0, 0.0]], &[0, 1]);
        assert_eq!(a, vec![vec![0], vec![1, 2]]);
    }

    #[test]
    fn spare_drones_go_where_uncertainty_is_largest() {
        // Two groups, four drones: group 0 holds two targets with tr(P) 1 each
        // (S = 2), group 1 one target with tr(P) 10 (S = 10). After one drone each,
        // the gains are 2/2 = 1 and 10/2 = 5: the third drone joins group 1; then
        // 1 against 10/6 ≈ 1.67: the fourth joins group 1 too. The literal rule
        // would put both spares on the bigger group 0.
        let ts = [
            t(0.0, 0.0, 0.0, 0.0),
            t(1.0, 0.0, 1.0, 0.0),
            t(50.0, 0.0, 50.0, 0.0),
        ];
        let groups = vec![vec![0, 1], vec![2]];
        let agents = [[0.0, 0.0], [50.0, 0.0], [0.0, 1.0], [0.0, 2.0]];
        let a = assign_cover_all(&groups, &ts, &[1.0, 1.0, 10.0], &agents, &[0, 1, 2, 3]);
        assert_eq!(a, vec![vec![0], vec![1], vec![1], vec![1]]);
        assert_eq!(
            assign_groups(&groups, &ts, &agents, &[0, 1, 2, 3]),
            vec![0, 1, 0, 0]
        );
        // With equal uncertainty per target the bigger group gets the first spare.
        let a = assign_cover_all(&groups, &ts, &[5.0, 5.0, 5.0], &agents, &[0, 1, 2, 3]);
        assert_eq!(a[2], vec![0]);
    }
}

/// Inputs that hit the rules' edges: coordinates on a coarse lattice (exact
/// ties of distance and of angle, displacements of zero), spread over a few
/// merge distances.
#[cfg(test)]
fn lattice_inputs(max: usize) -> impl proptest::strategy::Strategy<Value = Vec<ClusterInput>> {
    use proptest::prelude::*;
    proptest::collection::vec(((-12i32..=12, -12i32..=12), (-2i32..=2, -2i32..=2)), 0..max)
        .prop_map(|v| {
            v.into_iter()
                .map(|((x, y), (dx, dy))| {
                    let (x, y) = (f64::from(x) * 2.5, f64::from(y) * 2.5);
                    ClusterInput {
                        current: [x, y],
                        predicted: [x + f64::from(dx) * 0.5, y + f64::from(dy) * 0.5],
                    }
                })
                .collect()
        })
}

#[cfg(test)]
mod oracle_props {
    use super::*;
    use proptest::prelude::*;

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(400))]

        #[test]
        fn lattice_groups_equal_the_literal_rule(
            ts in lattice_inputs(60),
            distance in prop::sample::select(vec![0.0, 2.5, 5.0, 7.5, 10.0, 25.0, 1e6]),
            angle in prop::sample::select(vec![0.0, 45.0, 90.0, 135.0, 180.0]),
        ) {
            prop_assert_eq!(cluster_targets(&ts, distance, angle), oracle::cluster_targets(&ts, distance, angle));
        }

        #[test]
        fn random_groups_equal_the_literal_rule(
            raw in proptest::collection::vec(
                ((-60.0f64..60.0, -60.0f64..60.0), (-3.0f64..3.0, -3.0f64..3.0)), 0..80),
            distance in 0.5f64..30.0,
            angle in 0.0f64..180.0,
        ) {
            let ts: Vec<ClusterInput> = raw
                .iter()
                .map(|&((x, y), (dx, dy))| ClusterInput { current: [x, y], predicted: [x + dx, y + dy] })
                .collect();
            prop_assert_eq!(cluster_targets(&ts, distance, angle), oracle::cluster_targets(&ts, distance, angle));
        }
    }

    /// Points whose distances to the centroid tie or nearly tie (mirror
    /// images moved by a few units in the last place), far from the origin
    /// (so the centroid's rounding matters at the scale of the spacing):
    /// the peeling must fall back on the literal centroid to decide.
    fn near_tie_inputs() -> impl Strategy<Value = (Vec<ClusterInput>, f64)> {
        (
            proptest::collection::vec(((0.0f64..20.0, 0.0f64..20.0), -3i64..=3, 0usize..4), 1..40),
            prop::sample::select(vec![0.0, 1e3, 1e6, 1e9]),
            prop::sample::select(vec![1.0, 4.0, 9.0, 15.0]),
        )
            .prop_map(|(raw, offset, distance)| {
                let ulps = |x: f64, k: i64| f64::from_bits((x.to_bits() as i64 + k) as u64);
                let mut ts = Vec::new();
                for ((x, y), k, mirror) in raw {
                    // The point and a mirror image (through an axis or the
                    // centre), one of them moved by k ulps.
                    let (mx, my) = match mirror {
                        0 => (-x, y),
                        1 => (x, -y),
                        2 => (-x, -y),
                        _ => (y, x),
                    };
                    for (px, py) in [(x, y), (ulps(mx + offset, k) - offset, my)] {
                        let p = [px + offset, py];
                        ts.push(ClusterInput {
                            current: [p[0] - 0.5, p[1]],
                            predicted: p,
                        });
                    }
                }
                (ts, distance)
            })
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(300))]

        #[test]
        fn near_ties_equal_the_literal_rule(
            (ts, distance) in near_tie_inputs(),
            angle in prop::sample::select(vec![0.0, 45.0, 180.0]),
        ) {
            prop_assert_eq!(cluster_targets(&ts, distance, angle), oracle::cluster_targets(&ts, distance, angle));
        }

        #[test]
        fn far_offsets_and_wide_spans_equal_the_literal_rule(
            raw in proptest::collection::vec(
                ((0usize..4, -2.0f64..2.0, -2.0f64..2.0), (-0.5f64..0.5, -0.5f64..0.5)), 1..70),
            offset in prop::sample::select(vec![-1e8, 0.0, 3e5, 7e11]),
            span in prop::sample::select(vec![1.0, 1e4, 1e7]),
            distance in prop::sample::select(vec![0.3, 1.0, 2.5]),
        ) {
            // Blobs at the corners of a square of side `span` (a wide span
            // widens the merge grid's cells) far from the origin.
            let ts: Vec<ClusterInput> = raw
                .iter()
                .map(|&((corner, x, y), (dx, dy))| {
                    let base = [offset + span * (corner % 2) as f64, span * (corner / 2) as f64];
                    let p = [base[0] + x, base[1] + y];
                    ClusterInput { current: [p[0] - dx, p[1] - dy], predicted: p }
                })
                .collect();
            prop_assert_eq!(cluster_targets(&ts, distance, 45.0), oracle::cluster_targets(&ts, distance, 45.0));
        }
    }

    /// Four members tied at the farthest distance: the running centroid
    /// cannot tell them apart, the literal rule takes the first.
    #[test]
    fn exact_ties_are_decided_literally() {
        let mut ts: Vec<ClusterInput> = (0..10)
            .map(|i| {
                let p = [0.1 * f64::from(i % 3) - 0.1, 0.1 * f64::from(i % 2)];
                ClusterInput {
                    current: p,
                    predicted: p,
                }
            })
            .collect();
        for p in [[20.0, 0.05], [-20.0, 0.05], [0.0, 20.05], [0.0, -19.95]] {
            ts.push(ClusterInput {
                current: p,
                predicted: p,
            });
        }
        let mut peeling = Peeling::new(&ts, 5.0).expect("moderate coordinates");
        let (_, singles) = peeling.run();
        assert!(peeling.literal_decisions > 0);
        assert_eq!(singles[0], 10);
        assert_eq!(
            cluster_targets(&ts, 5.0, 45.0),
            oracle::cluster_targets(&ts, 5.0, 45.0)
        );
    }

    /// A mission-sized crowd: hundreds of splits, so the peeling moves its
    /// reference point several times, then hundreds of merges.
    #[test]
    fn a_large_crowd_equals_the_literal_rule() {
        use rand::{Rng, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
        for (count, spread) in [(300, 100.0), (400, 30.0)] {
            let ts: Vec<ClusterInput> = (0..count)
                .map(|_| {
                    let p = [
                        rng.random_range(-spread..spread),
                        rng.random_range(-spread..spread),
                    ];
                    let v = [rng.random_range(-2.0..2.0), rng.random_range(-2.0..2.0)];
                    ClusterInput {
                        current: [p[0] - v[0], p[1] - v[1]],
                        predicted: p,
                    }
                })
                .collect();
            let mut peeling = Peeling::new(&ts, 10.0).expect("moderate coordinates");
            let (_, singles) = peeling.run();
            assert!(
                singles.len() > count / 2,
                "{} singletons after the split",
                singles.len()
            );
            // A few dozen looks per member: the path bound keeps lookups short.
            assert!(
                peeling.visits < 30 * count,
                "{} members looked at",
                peeling.visits
            );
            assert_eq!(
                cluster_targets(&ts, 10.0, 45.0),
                oracle::cluster_targets(&ts, 10.0, 45.0)
            );
        }
    }

    fn at(p: [f64; 2], v: [f64; 2]) -> ClusterInput {
        ClusterInput {
            current: [p[0] - v[0], p[1] - v[1]],
            predicted: p,
        }
    }

    /// The peeling's buckets at their edges: every key in one bucket (all
    /// targets at one point, or tied on a circle), two targets, and a clump
    /// with far outliers whose departure moves the centroid far (the
    /// lookups then outgrow their limit and the buckets are rebuilt).
    #[test]
    fn bucket_edge_cases_equal_the_literal_rule() {
        let check = |ts: &[ClusterInput], d: f64| {
            assert_eq!(
                cluster_targets(ts, d, 45.0),
                oracle::cluster_targets(ts, d, 45.0)
            );
        };
        let one_point = vec![at([3.0, -2.0], [1.0, 0.0]); 50];
        check(&one_point, 1.0);
        check(&one_point[..2], 1.0);
        let circle: Vec<ClusterInput> = (0..16)
            .map(|i| {
                let a = f64::from(i) * std::f64::consts::TAU / 16.0;
                at([5.0 * a.cos(), 5.0 * a.sin()], [0.5, 0.5])
            })
            .collect();
        for d in [1.0, 4.999, 5.0, 6.0] {
            check(&circle, d);
        }
        let two = [at([0.0, 0.0], [1.0, 0.0]), at([3.0, 0.0], [1.0, 0.0])];
        for d in [1.0, 1.5, 3.0] {
            check(&two, d);
        }
        let mut clump: Vec<ClusterInput> = (0..300)
            .map(|i| {
                let (x, y) = (f64::from(i % 17) * 0.01, f64::from(i % 13) * 0.01);
                at([x, y], [0.1, 0.2])
            })
            .collect();
        for k in 0..12 {
            let a = f64::from(k);
            clump.push(at([1e6 * a.cos(), 1e6 * a.sin()], [0.1, 0.2]));
        }
        let mut peeling = Peeling::new(&clump, 0.05).expect("moderate coordinates");
        peeling.run();
        assert!(peeling.rebuilds > 0, "no rebuild");
        check(&clump, 0.05);
        // NaN in a current position only reaches the merge's angles.
        clump[5].current = [f64::NAN, 0.0];
        check(&clump, 0.05);
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(120))]

        /// Clumps of repeated points (equal keys) with outliers at several
        /// scales: bucket borders, rebuilds, long centroid paths.
        #[test]
        fn clumps_and_outliers_equal_the_literal_rule(
            clump in proptest::collection::vec((0u8..6, 0u8..6), 1..60),
            outliers in proptest::collection::vec((-1.0f64..1.0, -1.0f64..1.0), 0..8),
            scale in prop::sample::select(vec![1.0, 30.0, 1e3, 1e6]),
            distance in prop::sample::select(vec![0.05, 0.3, 2.0]),
        ) {
            let mut ts: Vec<ClusterInput> = clump
                .iter()
                .map(|&(x, y)| at([f64::from(x) * 0.1, f64::from(y) * 0.1], [0.3, -0.1]))
                .collect();
            ts.extend(outliers.iter().map(|&(x, y)| at([x * scale, y * scale], [-0.2, 0.4])));
            prop_assert_eq!(cluster_targets(&ts, distance, 45.0), oracle::cluster_targets(&ts, distance, 45.0));
        }
    }

    #[test]
    fn non_finite_and_huge_coordinates_equal_the_literal_rule() {
        let mut ts: Vec<ClusterInput> = (0..20)
            .map(|i| {
                let x = f64::from(i) * 4.0;
                ClusterInput {
                    current: [x, 0.0],
                    predicted: [x + 1.0, 0.5],
                }
            })
            .collect();
        for d in [3.0, 10.0, f64::INFINITY] {
            assert_eq!(
                cluster_targets(&ts, d, 45.0),
                oracle::cluster_targets(&ts, d, 45.0)
            );
        }
        ts[3].predicted = [f64::NAN, 0.0];
        ts[7].predicted = [1e300, 0.0];
        ts[9].predicted = [f64::INFINITY, 2.0];
        for d in [3.0, 10.0, f64::INFINITY] {
            assert_eq!(
                cluster_targets(&ts, d, 45.0),
                oracle::cluster_targets(&ts, d, 45.0)
            );
        }
    }
}
