//! The generalised optimal sub-pattern assignment (GOSPA) metric between two
//! finite sets of 2-D points (Rahmathullah, García-Fernández and Svensson,
//! "Generalized optimal sub-pattern assignment metric", FUSION 2017), with
//! α = 2 fixed:
//!
//! ```text
//! d(X, Y) = ( min over assignments γ of  Σ_{(i,j)∈γ} d_c(x_i, y_j)^p
//!             + (c^p / 2) · (|X| + |Y| − 2|γ|) )^(1/p)
//! ```
//!
//! where γ pairs some elements of X with distinct elements of Y and
//! `d_c = min(‖x − y‖, c)`. With α = 2 the unassigned terms are the costs of
//! missed and false targets, `c^p / 2` each; a pair at distance ≥ c costs
//! `c^p`, exactly what leaving both unassigned costs, so only pairs closer
//! than c matter. The optimum therefore decomposes over the connected
//! components of the bipartite graph of such pairs:
//!
//! 1. the pairs closer than c are found on a grid of cell size c
//!    ([`pairs`]): the truths by cell, each estimate reads the 3 × 3 cells
//!    around its own, O(|X| + |Y|) plus the pairs (a counting sort into a
//!    dense array of cells when the truths span at most a few cells each,
//!    else a sort and binary searches; small sets are simply tested pair by
//!    pair);
//! 2. if every estimate's closest truth is a different one, that pairing is
//!    optimal (each estimate takes its best saving, a lower bound on any
//!    assignment) and the search stops — the usual case of well-separated
//!    tracks;
//! 3. otherwise components are formed by union–find, which counts each
//!    component's estimates and truths in its own passes (a walk over the
//!    pair graph in both directions, from each truth's estimates by a
//!    counting sort, was measured and left out: 139 M instructions over the
//!    100 recorded steps of the dense 1,000-castaway crowd against 104 M for
//!    union–find and the counts as they then were, each part compiled out of
//!    line). A component with a
//!    single estimate or a single truth is solved by a minimum over its
//!    pairs, one with at most [`LARGE_COMPONENT`] estimates or truths on its
//!    smaller side by an exact assignment on its local pairs ([`component`]),
//!    and the large ones — a dense crowd, where every point has a dozen or
//!    more neighbours within c and the whole crowd is one component — by an
//!    exact assignment on the pairs as they come, without local indices or
//!    sorting, whose searches skip what lies beyond the nearest free column
//!    ([`large`]). The dense Hungarian method is kept in the tests as the
//!    oracle of both.
//!
//! Every component's cost is summed in one fixed order whichever solver
//! found its assignment: the assigned `d^p` of its smaller side (estimates
//! when the sides are equal) in increasing index, the components in
//! increasing order of their smallest estimate, so that a component gets the
//! same bits from either solver (its optimal assignment is unique unless two
//! assignments tie exactly). Points with a non-finite coordinate are never
//! assigned (they count as a missed or false target). [`Workspace`] keeps the
//! buffers between calls, so a metric evaluated every step allocates nothing
//! once warm.

mod component;
mod large;
mod pairs;
mod search;

pub use large::LargeStats;

use component::{counting_sort, Component};
use pairs::{all_close_pairs, grid_close_pairs, Grid};

/// α of GOSPA: fixed at 2, the value for which the metric splits into a
/// localisation term and `c^p / 2` per missed or false target.
pub const ALPHA: f64 = 2.0;

/// GOSPA with α = 2 between `estimates` and `truths` (either may be empty,
/// cardinalities may differ), cut-off `c` (m) and order `p`. See
/// [`Workspace::gospa`] to reuse buffers across calls.
///
/// # Panics
/// Unless `c` is positive and finite and `p` is finite and at least 1.
pub fn gospa(estimates: &[[f64; 2]], truths: &[[f64; 2]], c: f64, p: f64) -> f64 {
    Workspace::default().gospa(estimates, truths, c, p)
}

/// Up to this many (estimate, truth) combinations, every one is tested
/// instead of building the grid.
const SMALL: usize = 64;

/// A pair closer than c: (estimate, truth, distance^p).
type Pair = (usize, usize, f64);

/// Components with more estimates and more truths than this on their
/// smaller side go to the large-component solver ([`large`]); the others to
/// [`component`] (so a small mission's values come from the same code as
/// before the crowd solver, bit for bit, ties included).
pub const LARGE_COMPONENT: usize = 32;

/// The buffers of [`gospa`], reusable across calls.
#[derive(Debug, Clone)]
pub struct Workspace {
    pairs: Vec<Pair>,
    grid: Grid,
    /// Union–find over estimates `0..m` and truths `m..m+n`, then each
    /// node's root (its component's smallest estimate).
    parent: Vec<usize>,
    /// Per root: distinct estimates and truths of the component, and its cost.
    estimates_in: Vec<usize>,
    truths_in: Vec<usize>,
    cost_of: Vec<f64>,
    /// Per node: whether its component goes to the large-component solver.
    large_node: Vec<bool>,
    /// (component root, pair index) of the small components, sorted.
    by_root: Vec<(usize, usize)>,
    roots: Vec<usize>,
    /// Pair indices behind `roots`.
    small_pairs: Vec<usize>,
    /// Counting-sort offsets.
    offsets: Vec<usize>,
    /// Estimates with a pair.
    with_pairs: Vec<bool>,
    /// Truths taken by some estimate's closest pair (the fast path); truths
    /// with a pair.
    taken: Vec<bool>,
    component: Component,
    large_solver: large::LargeAssignment,
    /// The smaller side above which a component is large.
    large: usize,
}

impl Default for Workspace {
    fn default() -> Workspace {
        Workspace::with_large_component(LARGE_COMPONENT)
    }
}

impl Workspace {
    /// As [`gospa`], with this workspace's buffers.
    ///
    /// # Panics
    /// Unless `c` is positive and finite and `p` is finite and at least 1.
    pub fn gospa(&mut self, estimates: &[[f64; 2]], truths: &[[f64; 2]], c: f64, p: f64) -> f64 {
        self.gospa_with(estimates, truths, c, p, true)
    }

    /// [`Workspace::gospa`]; `fast` tries the closest-pair shortcut first.
    fn gospa_with(
        &mut self,
        estimates: &[[f64; 2]],
        truths: &[[f64; 2]],
        c: f64,
        p: f64,
        fast: bool,
    ) -> f64 {
        assert!(
            c > 0.0 && c.is_finite(),
            "GOSPA cut-off c = {c} must be positive and finite"
        );
        assert!(
            p >= 1.0 && p.is_finite(),
            "GOSPA order p = {p} must be finite and >= 1"
        );
        let (m, n) = (estimates.len(), truths.len());
        let metric = Metric { c, p };
        self.pairs.clear();
        if m.saturating_mul(n) <= SMALL {
            all_close_pairs(estimates, truths, metric, &mut self.pairs);
        } else {
            grid_close_pairs(estimates, truths, metric, &mut self.grid, &mut self.pairs);
        }
        let cp = metric.pow_c();
        if fast {
            if let Some((localisation, assigned)) = self.closest_pairs_if_distinct(n) {
                let unassigned = (m + n - 2 * assigned) as f64;
                return metric.root(localisation + cp / ALPHA * unassigned);
            }
        }

        let (localisation, assigned) = self.assign(m, n, cp);
        let unassigned = (m + n - 2 * assigned) as f64;
        metric.root(localisation + cp / ALPHA * unassigned)
    }

    /// A workspace whose components with more than `large` estimates and
    /// truths on their smaller side go to the large-component solver (the
    /// tests run both solvers on small sets with it).
    pub fn with_large_component(large: usize) -> Workspace {
        Workspace {
            pairs: Vec::new(),
            grid: Grid::default(),
            parent: Vec::new(),
            estimates_in: Vec::new(),
            truths_in: Vec::new(),
            cost_of: Vec::new(),
            large_node: Vec::new(),
            by_root: Vec::new(),
            roots: Vec::new(),
            small_pairs: Vec::new(),
            offsets: Vec::new(),
            with_pairs: Vec::new(),
            taken: Vec::new(),
            component: Component::default(),
            large_solver: large::LargeAssignment::default(),
            large,
        }
    }

    /// The work counts of the large-component solver so far.
    pub fn large_stats(&self) -> LargeStats {
        self.large_solver.stats
    }

    /// The optimal assignment over the components of the pairs: (Σ d^p over
    /// the assigned pairs, in the order of the module docs, and their number).
    fn assign(&mut self, m: usize, n: usize, cp: f64) -> (f64, usize) {
        self.components(m, n);
        self.component_sizes(m);
        let mut assigned = self.solve_small(m, cp);
        if self.large_node.iter().any(|&w| w) {
            assigned += self.solve_large(m, n, cp);
        }
        // Components in increasing order of their root.
        let mut localisation = 0.0;
        for r in 0..m {
            if self.parent[r] == r && self.estimates_in[r] > 0 {
                localisation += self.cost_of[r];
            }
        }
        (localisation, assigned)
    }

    /// Union–find over the pairs (each root its component's smallest node,
    /// an estimate), then `parent` holds every node's root, and each root's
    /// distinct estimates and truths are counted in the same pass.
    fn components(&mut self, m: usize, n: usize) {
        let parent = &mut self.parent;
        parent.clear();
        parent.extend(0..m + n);
        let (with_pairs, taken) = (&mut self.with_pairs, &mut self.taken);
        with_pairs.clear();
        with_pairs.resize(m, false);
        taken.clear();
        taken.resize(n, false);
        for group in self.pairs.chunk_by(|a, b| a.0 == b.0) {
            with_pairs[group[0].0] = true;
            let mut a = find(parent, group[0].0);
            for &(_, j, _) in group {
                taken[j] = true;
                let b = find(parent, m + j);
                if a != b {
                    parent[a.max(b)] = a.min(b);
                    a = a.min(b);
                }
            }
        }
        let reset = |v: &mut Vec<usize>| {
            v.clear();
            v.resize(m, 0);
        };
        reset(&mut self.estimates_in);
        reset(&mut self.truths_in);
        for x in 0..m + n {
            let r = find(parent, x);
            parent[x] = r;
            if x < m {
                self.estimates_in[r] += usize::from(with_pairs[x]);
            } else if taken[x - m] {
                self.truths_in[r] += 1;
            }
        }
    }

    /// Which nodes go to the large-component solver.
    fn component_sizes(&mut self, m: usize) {
        let large = self.large;
        let (e, t) = (&self.estimates_in, &self.truths_in);
        let is_large = |r: usize| r < m && e[r].min(t[r]) > large;
        self.large_node.clear();
        self.large_node
            .extend(self.parent.iter().map(|&r| is_large(r)));
        self.cost_of.clear();
        self.cost_of.resize(m, 0.0);
    }

    /// The small components, each on its own (in
    /// increasing order of root, their pairs in order): their costs into
    /// `cost_of`; returns the pairs assigned.
    fn solve_small(&mut self, m: usize, cp: f64) -> usize {
        self.roots.clear();
        self.small_pairs.clear();
        for (k, pair) in self.pairs.iter().enumerate() {
            if !self.large_node[pair.0] {
                self.roots.push(self.parent[pair.0]);
                self.small_pairs.push(k);
            }
        }
        counting_sort(&self.roots, m, &mut self.offsets, &mut self.by_root);
        for entry in self.by_root.iter_mut() {
            entry.1 = self.small_pairs[entry.1];
        }
        let mut assigned = 0;
        for group in self.by_root.chunk_by(|a, b| a.0 == b.0) {
            let (cost, count) = self.component.solve(&self.pairs, group, cp);
            self.cost_of[group[0].0] = cost;
            assigned += count;
        }
        assigned
    }

    /// The large components: their costs into `cost_of`, each summed
    /// over its smaller side in increasing index; returns the pairs assigned.
    fn solve_large(&mut self, m: usize, n: usize, cp: f64) -> usize {
        self.large_solver
            .solve(&self.pairs, m, n, cp, &self.large_node);
        let transposed = |r: usize| self.estimates_in[r] > self.truths_in[r];
        let mut assigned = 0;
        for i in (0..m).filter(|&i| self.large_node[i]) {
            let Some(j) = self.large_solver.truth_of(i, n) else {
                continue;
            };
            let r = self.parent[i];
            assigned += 1;
            if !transposed(r) {
                self.cost_of[r] += self.pair_cost(i, j);
            }
        }
        for j in (0..n).filter(|&j| self.large_node[m + j]) {
            let r = self.parent[m + j];
            if let Some(i) = self.large_solver.estimate_of(j).filter(|_| transposed(r)) {
                self.cost_of[r] += self.pair_cost(i, j);
            }
        }
        assigned
    }

    /// `d^p` of the pair `(i, j)` of a large component (which exists).
    fn pair_cost(&self, i: usize, j: usize) -> f64 {
        self.large_solver.pair_cost(i, j)
    }

    /// The shortcut of the common case: if the closest truth of every
    /// estimate that has one is a different truth, pairing each estimate with
    /// it is optimal — the sum over estimates of their best saving
    /// `min_j (d_ij^p − c^p)` bounds every assignment from below, and this one
    /// attains it. Returns (Σ d^p, pairs), or `None` when two estimates share
    /// a closest truth. Needs the pairs grouped by estimate (as both searches
    /// give them).
    fn closest_pairs_if_distinct(&mut self, n: usize) -> Option<(f64, usize)> {
        self.taken.clear();
        self.taken.resize(n, false);
        let (mut total, mut count) = (0.0, 0usize);
        for group in self.pairs.chunk_by(|a, b| a.0 == b.0) {
            let mut best = group[0];
            for &q in &group[1..] {
                if q.2 < best.2 {
                    best = q;
                }
            }
            if std::mem::replace(&mut self.taken[best.1], true) {
                return None;
            }
            total += best.2;
            count += 1;
        }
        Some((total, count))
    }
}

/// Cut-off and order, with the powers specialised for p = 2.
#[derive(Debug, Clone, Copy)]
struct Metric {
    c: f64,
    p: f64,
}

impl Metric {
    /// `d^p` of a pair closer than c, from its squared distance; `None` for a
    /// pair at or beyond c (or with a non-finite coordinate: NaN fails the test).
    fn pair_cost(&self, x: &[f64; 2], y: &[f64; 2]) -> Option<f64> {
        let (dx, dy) = (x[0] - y[0], x[1] - y[1]);
        let d2 = dx * dx + dy * dy;
        // An overflow to ∞ is at least c anyway.
        (d2 < self.c * self.c).then(|| {
            if self.p == 2.0 {
                d2
            } else {
                d2.powf(self.p / 2.0)
            }
        })
    }

    fn pow_c(&self) -> f64 {
        if self.p == 2.0 {
            self.c * self.c
        } else {
            self.c.powf(self.p)
        }
    }

    fn root(&self, x: f64) -> f64 {
        if self.p == 2.0 {
            x.sqrt()
        } else {
            x.powf(1.0 / self.p)
        }
    }
}

/// Root of `x`, halving the path on the way.
fn find(parent: &mut [usize], mut x: usize) -> usize {
    while parent[x] != x {
        parent[x] = parent[parent[x]];
        x = parent[x];
    }
    x
}

#[cfg(test)]
mod tests {
    use super::*;
    /// The former dense solver, kept as the oracle of the sparse one: the
    /// Hungarian method (shortest augmenting paths with potentials) on the
    /// whole `min(d^p − c^p, 0)` matrix, smaller side as rows.
    fn dense_reference(x: &[[f64; 2]], y: &[[f64; 2]], c: f64, p: f64) -> f64 {
        let metric = Metric { c, p };
        let cp = metric.pow_c();
        let (a, b) = if x.len() <= y.len() { (x, y) } else { (y, x) };
        let (nr, nc) = (a.len(), b.len());
        let mut saving = vec![0.0; nr * nc];
        let mut cost = vec![f64::NAN; nr * nc];
        for (r, q) in a.iter().enumerate() {
            for (s, w) in b.iter().enumerate() {
                if let Some(d) = metric.pair_cost(q, w) {
                    saving[r * nc + s] = (d - cp).min(0.0);
                    cost[r * nc + s] = d;
                }
            }
        }
        let mut lap = Assignment::default();
        let col_of = if nr == 0 {
            &[][..]
        } else {
            lap.solve(&saving, nr, nc)
        };
        let (mut total, mut count) = (0.0, 0usize);
        for (r, &s) in col_of.iter().enumerate() {
            if cost[r * nc + s].is_finite() && saving[r * nc + s] < 0.0 {
                total += cost[r * nc + s];
                count += 1;
            }
        }
        metric.root(total + cp / ALPHA * (nr + nc - 2 * count) as f64)
    }

    /// The buffers of [`Assignment::solve`].
    #[derive(Debug, Clone, Default)]
    struct Assignment {
        u: Vec<f64>,
        v: Vec<f64>,
        row_of: Vec<usize>,
        way: Vec<usize>,
        min_slack: Vec<f64>,
        used: Vec<bool>,
        matched: Vec<bool>,
        col_of: Vec<usize>,
    }

    impl Assignment {
        /// Minimum-cost assignment of each of `rows` rows to a distinct one of
        /// `cols` columns (`rows ≤ cols`), row-major finite `cost`: shortest
        /// augmenting paths with row and column potentials, one row added at a
        /// time. Returns the column of each row.
        fn solve(&mut self, cost: &[f64], rows: usize, cols: usize) -> &[usize] {
            debug_assert!(rows <= cols && cost.len() == rows * cols);
            let reset = |v: &mut Vec<f64>, n: usize| {
                v.clear();
                v.resize(n, 0.0);
            };
            // 1-based internally: column 0 and row 0 are the virtual start of each search.
            reset(&mut self.u, rows + 1);
            reset(&mut self.v, cols + 1);
            reset(&mut self.min_slack, cols + 1);
            self.row_of.clear();
            self.row_of.resize(cols + 1, 0);
            self.way.clear();
            self.way.resize(cols + 1, 0);
            self.used.clear();
            self.used.resize(cols + 1, false);
            self.matched.clear();
            self.matched.resize(rows + 1, false);
            let (u, v, row_of, way) = (&mut self.u, &mut self.v, &mut self.row_of, &mut self.way);
            let (min_slack, used, matched) =
                (&mut self.min_slack, &mut self.used, &mut self.matched);
            if rows == cols {
                // Column reduction (Jonker–Volgenant): v_j = min_i c_ij keeps every
                // reduced cost c_ij − u_i − v_j ≥ 0, and each column takes its
                // cheapest row if that row is still free (a tight edge). A start for
                // the square problem only: with free columns left over, optimality
                // would need v_j = 0 on them.
                for j in 1..=cols {
                    let (mut best, mut arg) = (f64::INFINITY, 0);
                    for i in 1..=rows {
                        let c = cost[(i - 1) * cols + j - 1];
                        if c < best {
                            (best, arg) = (c, i);
                        }
                    }
                    v[j] = best;
                    if !matched[arg] {
                        matched[arg] = true;
                        row_of[j] = arg;
                    }
                }
            }
            for (i, _) in matched.iter().enumerate().skip(1).filter(|(_, &m)| !m) {
                row_of[0] = i;
                let mut j0 = 0usize;
                min_slack.fill(f64::INFINITY);
                used.fill(false);
                loop {
                    used[j0] = true;
                    let i0 = row_of[j0];
                    let mut delta = f64::INFINITY;
                    let mut j1 = 0usize;
                    let base = (i0 - 1) * cols;
                    for j in 1..=cols {
                        if used[j] {
                            continue;
                        }
                        let slack = cost[base + j - 1] - u[i0] - v[j];
                        if slack < min_slack[j] {
                            min_slack[j] = slack;
                            way[j] = j0;
                        }
                        if min_slack[j] < delta {
                            delta = min_slack[j];
                            j1 = j;
                        }
                    }
                    // rows ≤ cols and finite costs: an unused column always exists.
                    debug_assert!(j1 != 0, "no column to extend the path to");
                    for j in 0..=cols {
                        if used[j] {
                            u[row_of[j]] += delta;
                            v[j] -= delta;
                        } else {
                            min_slack[j] -= delta;
                        }
                    }
                    j0 = j1;
                    if row_of[j0] == 0 {
                        break;
                    }
                }
                // Flip the augmenting path.
                while j0 != 0 {
                    let j1 = way[j0];
                    row_of[j0] = row_of[j1];
                    j0 = j1;
                }
            }
            self.col_of.clear();
            self.col_of.resize(rows, 0);
            for (j, &r) in row_of.iter().enumerate().skip(1) {
                if r != 0 {
                    self.col_of[r - 1] = j - 1;
                }
            }
            &self.col_of
        }
    }

    use proptest::prelude::*;

    const C: f64 = 10.0;
    const P: f64 = 2.0;

    fn near(a: f64, b: f64) -> bool {
        (a - b).abs() <= 1e-9 * (1.0 + b.abs())
    }

    /// GOSPA with and without the closest-pair shortcut, which must agree.
    fn both(x: &[[f64; 2]], y: &[[f64; 2]], c: f64, p: f64) -> f64 {
        let fast = gospa(x, y, c, p);
        let full = Workspace::default().gospa_with(x, y, c, p, false);
        assert!(near(fast, full), "shortcut {fast} vs components {full}");
        fast
    }

    /// Every partial assignment, distances capped at c.
    fn brute_force(x: &[[f64; 2]], y: &[[f64; 2]], c: f64, p: f64) -> f64 {
        fn go(i: usize, x: &[[f64; 2]], y: &[[f64; 2]], used: &mut [bool], c: f64, p: f64) -> f64 {
            if i == x.len() {
                return used.iter().filter(|u| !**u).count() as f64 * c.powf(p) / 2.0;
            }
            // x_i unassigned …
            let mut best = c.powf(p) / 2.0 + go(i + 1, x, y, used, c, p);
            // … or paired with a free y_j.
            for j in 0..y.len() {
                if !used[j] {
                    let d = (x[i][0] - y[j][0]).hypot(x[i][1] - y[j][1]).min(c);
                    used[j] = true;
                    best = best.min(d.powf(p) + go(i + 1, x, y, used, c, p));
                    used[j] = false;
                }
            }
            best
        }
        go(0, x, y, &mut vec![false; y.len()], c, p).powf(1.0 / p)
    }

    #[test]
    fn empty_sets_are_at_distance_zero() {
        assert_eq!(both(&[], &[], C, P), 0.0);
    }

    #[test]
    fn identical_sets_are_at_distance_zero() {
        let a = [[1.0, 2.0], [3.0, -4.0], [3.5, -4.0]];
        assert_eq!(both(&a, &a, C, P), 0.0);
    }

    #[test]
    fn a_missed_or_false_target_costs_half_c_to_the_p() {
        let one = (C.powf(P) / 2.0).powf(1.0 / P);
        assert!(near(one, 50f64.sqrt()));
        assert!(near(both(&[], &[[1.0, 1.0]], C, P), one));
        assert!(near(both(&[[1.0, 1.0]], &[], C, P), one));
        // Three missed: sqrt(3 · 50).
        let t = [[0.0, 0.0], [100.0, 0.0], [0.0, 100.0]];
        assert!(near(both(&[], &t, C, P), 150f64.sqrt()));
    }

    #[test]
    fn one_pair_is_its_distance() {
        assert!(near(both(&[[0.0, 0.0]], &[[3.0, 4.0]], C, P), 5.0));
        assert!(near(both(&[[0.0, 0.0]], &[[3.0, 4.0]], C, 1.0), 5.0));
        // p = 1, c = 4: capped at c, the same as a miss and a false target.
        assert!(near(both(&[[0.0, 0.0]], &[[3.0, 4.0]], 4.0, 1.0), 4.0));
    }

    #[test]
    fn the_optimal_assignment_beats_index_order_and_greedy() {
        // On a line: x = 0, 3 and y = 5, 2. Index order (0–5, 3–2) and the
        // closest pair first (3–2, then 0–5) both cost 25 + 1 = 26; the
        // optimum pairs 0–2 and 3–5 for 4 + 4 = 8.
        let x = [[0.0, 0.0], [3.0, 0.0]];
        let y = [[5.0, 0.0], [2.0, 0.0]];
        assert!(near(both(&x, &y, C, P), 8f64.sqrt()));
        // A swapped pair: each estimate sits 0.5 m from the other's truth.
        let x = [[0.0, 0.0], [5.0, 0.0]];
        let y = [[5.5, 0.0], [0.5, 0.0]];
        assert!(near(both(&x, &y, C, P), 0.5f64.sqrt()));
    }

    #[test]
    fn far_pairs_cost_a_miss_and_a_false_target() {
        // 100 m apart: 50 + 50.
        assert!(near(both(&[[0.0, 0.0]], &[[100.0, 0.0]], C, P), 10.0));
        // Exactly c apart: d_c^p = c^p, the same.
        assert!(near(both(&[[0.0, 0.0]], &[[10.0, 0.0]], C, P), 10.0));
        // Two far groups add up: 5² + (50 + 50).
        let x = [[0.0, 0.0], [500.0, 500.0]];
        let y = [[3.0, 4.0], [-500.0, 500.0]];
        assert!(near(both(&x, &y, C, P), 125f64.sqrt()));
    }

    #[test]
    fn unequal_cardinalities() {
        // (0,0)–(0,1) at 1 m is the best pair (not (3,4)–(0,1) at 4.24 m);
        // the other two estimates are false: 1 + 2 · 50.
        let x = [[0.0, 0.0], [50.0, 50.0], [3.0, 4.0]];
        let y = [[0.0, 1.0]];
        assert!(near(both(&x, &y, C, P), 101f64.sqrt()));
        assert!(near(both(&y, &x, C, P), 101f64.sqrt()));
        // Two estimates compete for one truth in a larger component:
        // x0–y0 (1), x1–y1 (1), x2 false (50), y2 missed (50).
        let x = [[0.0, 0.0], [6.0, 0.0], [7.0, 0.0]];
        let y = [[1.0, 0.0], [5.0, 0.0], [40.0, 0.0]];
        assert!(near(both(&x, &y, C, P), 102f64.sqrt()));
    }

    #[test]
    fn non_finite_points_are_never_assigned() {
        let x = [[f64::NAN, 0.0], [1.0, 0.0], [f64::INFINITY, 0.0]];
        let y = [[1.0, 0.0], [f64::INFINITY, 0.0]];
        // (1,0) pairs at 0; three unassigned: 150.
        assert!(near(both(&x, &y, C, P), 150f64.sqrt()));
    }

    #[test]
    fn many_targets_spread_out_and_crowded() {
        // 1000 targets 20 m apart (singleton components), each estimate 0.1 m
        // off: sqrt(1000 · 0.01).
        let y: Vec<[f64; 2]> = (0..1000)
            .map(|k| [20.0 * (k % 40) as f64, 20.0 * (k / 40) as f64])
            .collect();
        let x: Vec<[f64; 2]> = y.iter().map(|q| [q[0] + 0.1, q[1]]).collect();
        assert!(near(both(&x, &y, C, P), 10f64.sqrt()));
        // 100 targets 3 m apart (one component of 200 nodes): each estimate's
        // own truth is its nearest, so the identity is optimal: sqrt(100 · 0.01).
        let y: Vec<[f64; 2]> = (0..100)
            .map(|k| [3.0 * (k % 10) as f64, 3.0 * (k / 10) as f64])
            .collect();
        let x: Vec<[f64; 2]> = y.iter().rev().map(|q| [q[0], q[1] - 0.1]).collect();
        assert!(near(both(&x, &y, C, P), 1.0));
    }

    #[test]
    fn huge_coordinates_do_not_overflow_the_grid() {
        let x = [[1e300, -1e300], [f64::MAX, f64::MAX]];
        let y = [[1e300, -1e300], [f64::MAX, f64::MAX]];
        assert_eq!(both(&x, &y, C, P), 0.0);
    }

    type PairKeys = Vec<(usize, usize)>;

    /// The pairs of both searches, as sorted (estimate, truth) lists.
    fn pair_sets(x: &[[f64; 2]], y: &[[f64; 2]], c: f64) -> (PairKeys, PairKeys) {
        let key = |v: Vec<Pair>| {
            let mut k: Vec<(usize, usize)> = v.into_iter().map(|(i, j, _)| (i, j)).collect();
            k.sort_unstable();
            k
        };
        let metric = Metric { c, p: P };
        let (mut grid, mut all) = (Vec::new(), Vec::new());
        grid_close_pairs(x, y, metric, &mut Grid::default(), &mut grid);
        all_close_pairs(x, y, metric, &mut all);
        (key(grid), key(all))
    }

    #[test]
    fn a_reused_workspace_gives_the_fresh_result() {
        // Components of every kind, one call after another on one workspace.
        type Points = Vec<[f64; 2]>;
        let sets: Vec<(Points, Points)> = vec![
            (vec![[0.0, 0.0], [3.0, 0.0]], vec![[5.0, 0.0], [2.0, 0.0]]),
            (vec![], vec![[1.0, 1.0]]),
            (
                (0..30).map(|k| [k as f64, 0.5]).collect(),
                (0..20).map(|k| [k as f64 * 1.5, 0.0]).collect(),
            ),
            (vec![[0.0, 0.0]], vec![[3.0, 4.0], [30.0, 0.0]]),
        ];
        let mut w = Workspace::default();
        for _ in 0..2 {
            for (x, y) in &sets {
                for p in [1.0, 2.0, 3.0] {
                    assert_eq!(w.gospa(x, y, C, p), gospa(x, y, C, p));
                }
            }
        }
    }

    #[test]
    fn the_grid_finds_pairs_across_cell_edges_and_at_huge_coordinates() {
        // Pairs straddling cell boundaries (including negative cells), one
        // just at c (excluded), and points in the saturated edge cells.
        let x = [
            [9.99, 0.0],
            [0.01, 0.01],
            [9.5, 29.5],
            [1e300, 1e300],
            [f64::MAX, -f64::MAX],
            [f64::NAN, 1.0],
        ];
        let y = [
            [10.01, 0.0],
            [-0.01, -0.01],
            [12.0, 31.0],
            [9.5, 39.6],
            [1e300, 1e300 + 1e285],
            [f64::MAX, -f64::MAX],
            [f64::INFINITY, 0.0],
        ];
        let (grid, all) = pair_sets(&x, &y, C);
        assert_eq!(grid, all);
        assert!(grid.contains(&(0, 0)) && grid.contains(&(1, 1)) && grid.contains(&(2, 2)));
        assert!(!grid.contains(&(2, 3)));
        assert!(grid.contains(&(4, 5)));
        assert!(!grid.iter().any(|&(i, j)| i == 5 || j == 6));
    }

    fn points(max: usize) -> impl Strategy<Value = Vec<[f64; 2]>> {
        // A 40 m box: components from singletons to the whole set.
        prop::collection::vec(
            (0.0..40.0f64, 0.0..40.0f64).prop_map(|(a, b)| [a, b]),
            0..=max,
        )
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(400))]

        #[test]
        fn equals_brute_force(x in points(6), y in points(6), p in prop::sample::select(vec![1.0, 2.0, 3.0])) {
            let g = gospa(&x, &y, C, p);
            let b = brute_force(&x, &y, C, p);
            prop_assert!(near(g, b), "gospa {g} vs brute force {b}");
            // Without the closest-pair shortcut, the components alone.
            let full = Workspace::default().gospa_with(&x, &y, C, p, false);
            prop_assert!(near(full, b), "components {full} vs brute force {b}");
            // A metric: symmetric.
            prop_assert!(near(both(&y, &x, C, p), b));
        }

        /// The dense grid gives the pairs of the sorted one in the same
        /// order (the order the closest-pair shortcut reads ties in).
        #[test]
        fn dense_and_sorted_grids_give_the_same_pairs_in_order(
            x in prop::collection::vec((-60.0..60.0f64, -60.0..60.0f64).prop_map(|(a, b)| [a, b]), 0..60),
            y in prop::collection::vec((-60.0..60.0f64, -60.0..60.0f64).prop_map(|(a, b)| [a, b]), 1..60),
            c in prop::sample::select(vec![0.5, 2.0, 10.0, 40.0]),
        ) {
            let metric = Metric { c, p: 2.0 };
            let cells = |q: &[f64; 2]| ((q[0] / c).floor() as i64, (q[1] / c).floor() as i64);
            let mut sorted: Vec<((i64, i64), usize)> = y.iter().enumerate().map(|(j, q)| (cells(q), j)).collect();
            let (mut dense, mut by_sort) = (Vec::new(), Vec::new());
            let mut grid = Grid::default();
            grid.cells.clone_from(&sorted);
            let used = grid.dense_close_pairs(&x, &y, metric, &mut dense);
            pairs::sorted_close_pairs(&x, &y, metric, &mut sorted, &mut by_sort);
            if used {
                prop_assert_eq!(dense, by_sort);
            } else {
                prop_assert!(dense.is_empty());
            }
        }

        #[test]
        fn the_grid_finds_every_close_pair(
            x in prop::collection::vec((-60.0..60.0f64, -60.0..60.0f64).prop_map(|(a, b)| [a, b]), 0..40),
            y in prop::collection::vec((-60.0..60.0f64, -60.0..60.0f64).prop_map(|(a, b)| [a, b]), 0..40),
            c in 0.5..25.0f64,
        ) {
            let (grid, all) = pair_sets(&x, &y, c);
            prop_assert_eq!(grid, all);
        }

        #[test]
        fn crowded_equal_cardinalities_equal_brute_force(
            (x, y) in (1usize..=6).prop_flat_map(|k| {
                let pt = (0.0..6.0f64, 0.0..6.0f64).prop_map(|(a, b)| [a, b]);
                (prop::collection::vec(pt.clone(), k), prop::collection::vec(pt, k))
            })
        ) {
            // One square component (the column-reduction start of the assignment).
            let b = brute_force(&x, &y, C, P);
            for fast in [true, false] {
                let g = Workspace::default().gospa_with(&x, &y, C, P, fast);
                prop_assert!(near(g, b), "gospa {g} vs brute force {b} (fast {fast})");
            }
        }

        #[test]
        fn crowds_equal_the_dense_assignment(
            x in prop::collection::vec((0.0..25.0f64, 0.0..25.0f64).prop_map(|(a, b)| [a, b]), 0..80),
            y in prop::collection::vec((0.0..25.0f64, 0.0..25.0f64).prop_map(|(a, b)| [a, b]), 0..80),
            p in prop::sample::select(vec![1.0, 2.0, 3.0]),
        ) {
            // Large components with many augmenting paths, against the dense
            // Hungarian method on the whole matrix.
            let dense = dense_reference(&x, &y, C, p);
            for fast in [true, false] {
                let g = Workspace::default().gospa_with(&x, &y, C, p, fast);
                prop_assert!(near(g, dense), "gospa {g} vs dense {dense} (fast {fast})");
            }
        }

        #[test]
        fn crowded_sets_equal_brute_force(x in points(6), y in points(6)) {
            // The same points squeezed into a 4 m box: one component, many ties broken by cost.
            let s = |v: &[[f64; 2]]| v.iter().map(|q| [q[0] / 10.0, q[1] / 10.0]).collect::<Vec<_>>();
            let (x, y) = (s(&x), s(&y));
            let b = brute_force(&x, &y, C, P);
            for fast in [true, false] {
                prop_assert!(near(Workspace::default().gospa_with(&x, &y, C, P, fast), b));
            }
        }
    }

    /// Every solver path: the default workspace, every component through the
    /// large-component solver, none through it; with and without the shortcut.
    fn every_path(x: &[[f64; 2]], y: &[[f64; 2]], c: f64, p: f64) -> Vec<f64> {
        let mut out = Vec::new();
        for large in [LARGE_COMPONENT, 0, usize::MAX] {
            for fast in [true, false] {
                out.push(Workspace::with_large_component(large).gospa_with(x, y, c, p, fast));
            }
        }
        out
    }

    #[test]
    fn the_large_solver_runs_on_a_crowd_and_counts_its_work() {
        // 60 × 60 points 1.5 m apart, each estimate 1 m off in a direction
        // of its own: one component, many shared closest truths.
        let y: Vec<[f64; 2]> = (0..3600)
            .map(|k| [1.5 * (k % 60) as f64, 1.5 * (k / 60) as f64])
            .collect();
        let x: Vec<[f64; 2]> = y
            .iter()
            .enumerate()
            .map(|(k, q)| {
                let a = k as f64 * 2.399;
                [q[0] + 1.0 * a.cos(), q[1] + 1.0 * a.sin()]
            })
            .collect();
        let mut w = Workspace::default();
        let g = w.gospa(&x, &y, C, P);
        let stats = w.large_stats();
        assert_eq!(stats.calls, 1);
        assert!(stats.augmentations > 0 && stats.settled >= stats.augmentations);
        let small = Workspace::with_large_component(usize::MAX).gospa(&x, &y, C, P);
        assert_eq!(
            g.to_bits(),
            small.to_bits(),
            "large {g} vs component {small}"
        );
        // Every estimate within 1 m of its own truth: at most √3600.
        assert!(g <= 60.0 + 1e-9);
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(300))]

        /// The large-component solver equals the brute force on small sets
        /// and the dense Hungarian method on crowds, and gives the bits of
        /// the component solver (continuous coordinates: no exact ties).
        #[test]
        fn the_large_solver_equals_brute_force(x in points(6), y in points(6), p in prop::sample::select(vec![1.0, 2.0, 3.0])) {
            let b = brute_force(&x, &y, C, p);
            for g in every_path(&x, &y, C, p) {
                prop_assert!(near(g, b), "gospa {g} vs brute force {b}");
            }
        }

        #[test]
        fn the_large_solver_equals_the_dense_assignment_and_its_bits(
            x in prop::collection::vec((0.0..30.0f64, 0.0..30.0f64).prop_map(|(a, b)| [a, b]), 0..120),
            y in prop::collection::vec((0.0..30.0f64, 0.0..30.0f64).prop_map(|(a, b)| [a, b]), 0..120),
            p in prop::sample::select(vec![1.0, 2.0, 3.0]),
        ) {
            let dense = dense_reference(&x, &y, C, p);
            let all = every_path(&x, &y, C, p);
            for g in &all {
                prop_assert!(near(*g, dense), "gospa {g} vs dense {dense}");
            }
            // Without the shortcut (the same summation order on every path):
            // the large solver (index 3) and the component one (index 5).
            prop_assert_eq!(all[3].to_bits(), all[5].to_bits());
        }
    }
}
