//! The exact assignment of GOSPA's large components (a dense crowd).
//!
//! Rows are the estimates of the components handed in, columns the truths
//! (`0..n`) and one private "unassigned" column per estimate (`n + i`, cost
//! `c^p`): a rectangular assignment of every row, whose optimum is the
//! components' GOSPA optimum (as in [`super::component`], but on the pairs
//! as they come, grouped by estimate, without local indices or sorting).
//! It is solved by successive shortest augmenting paths started from a row
//! reduction (each row's potential its cheapest edge, the row on that column
//! when it is still free), as Jonker and Volgenant's method ("A shortest
//! augmenting path algorithm for dense and sparse linear assignment
//! problems", Computing 38, 1987) on the sparse graph. Each search stops at
//! the first free column it settles, so a relaxation that lands beyond the
//! nearest free column reached so far can never matter and is skipped (the
//! columns settled, their order and the result are those of the full
//! search); a dense crowd's searches settle about 15 columns each.
//!
//! Two ideas were measured and left out, on the dense 1,000-castaway
//! mission of `scenarios/scale/`: carrying the previous step's potentials
//! (the optimal matching changes for about a third of the estimates from one
//! step to the next there, and restoring the free columns' common potential
//! freed more rows than the cold row reduction leaves), and Jonker and
//! Volgenant's augmenting row reduction (auction bids before the searches:
//! fewer searches, as many instructions). Rows of other components have no
//! edges here and take their private column.

use super::search::{Search, NONE};
use super::Pair;

/// Deterministic work counts of the calls since the workspace was made.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct LargeStats {
    /// Calls that solved a large component.
    pub calls: u64,
    /// Rows assigned by an augmenting path.
    pub augmentations: u64,
    /// Columns settled by those searches.
    pub settled: u64,
}

/// The buffers of [`LargeAssignment::solve`].
#[derive(Debug, Clone, Default)]
pub(super) struct LargeAssignment {
    /// Offsets of each estimate's pairs (`m + 1`).
    start: Vec<usize>,
    u: Vec<f64>,
    /// Column potentials: the truths, then one private column per estimate.
    v: Vec<f64>,
    row_of: Vec<usize>,
    col_of: Vec<usize>,
    free: Vec<usize>,
    search: Search,

    pub(super) stats: LargeStats,
}

/// The pairs of one call and their sizes.
struct Graph<'a> {
    pairs: &'a [Pair],
    start: &'a [usize],
    n: usize,
    cp: f64,
}

impl Graph<'_> {
    /// Calls `f(column, cost)` for every edge of row `i`: its pairs, then
    /// its private column.
    #[inline]
    fn edges(&self, i: usize, mut f: impl FnMut(usize, f64)) {
        for &(_, j, cost) in &self.pairs[self.start[i]..self.start[i + 1]] {
            f(j, cost);
        }
        f(self.n + i, self.cp);
    }

    /// The cost of the existing edge `(i, s)`.
    fn cost(&self, i: usize, s: usize) -> f64 {
        if s >= self.n {
            return self.cp;
        }
        self.pairs[self.start[i]..self.start[i + 1]]
            .iter()
            .find(|p| p.1 == s)
            .map_or(self.cp, |p| p.2)
    }
}

impl LargeAssignment {
    /// Solves the rows of the estimates marked in `active` (`active[i]` for
    /// estimate `i < m`); `pairs` grouped by estimate in increasing order.
    /// Afterwards [`LargeAssignment::truth_of`] and
    /// [`LargeAssignment::estimate_of`] give the assignment.
    pub(super) fn solve(&mut self, pairs: &[Pair], m: usize, n: usize, cp: f64, active: &[bool]) {
        let mut start = std::mem::take(&mut self.start);
        offsets_by(pairs.iter().map(|p| p.0), m, &mut start);
        let g = Graph {
            pairs,
            start: &start,
            n,
            cp,
        };
        self.stats.calls += 1;
        let all = n + m;
        self.u.clear();
        self.u.resize(m, 0.0);
        self.v.clear();
        self.v.resize(all, 0.0);
        self.row_of.clear();
        self.row_of.resize(all, NONE);
        self.col_of.clear();
        self.col_of.resize(m, NONE);
        self.search.reset(all);
        self.free.clear();
        for i in (0..m).filter(|&i| active[i]) {
            self.reduce_row(&g, i);
        }
        for i in (0..m).filter(|&i| active[i]) {
            self.price(&g, i);
        }
        let free = std::mem::take(&mut self.free);
        for &i in &free {
            self.augment(&g, i);
        }
        self.stats.augmentations += free.len() as u64;
        self.free = free;
        self.stats.settled += self.search.pops;
        self.start = start;
    }

    /// The truth assigned to estimate `i`, if any.
    pub(super) fn truth_of(&self, i: usize, n: usize) -> Option<usize> {
        Some(self.col_of[i]).filter(|&s| s < n)
    }

    /// The estimate assigned to truth `j`, if any.
    pub(super) fn estimate_of(&self, j: usize) -> Option<usize> {
        Some(self.row_of[j]).filter(|&r| r != NONE)
    }

    /// Row reduction of row `i` (zero column potentials): its cheapest
    /// column (the first of equals), taken if free, else `i` waits.
    fn reduce_row(&mut self, g: &Graph<'_>, i: usize) {
        let (mut best, mut arg) = (f64::INFINITY, NONE);
        let v = &self.v;
        g.edges(i, |s, cost| {
            let h = cost - v[s];
            if h < best {
                (best, arg) = (h, s);
            }
        });
        self.u[i] = best;
        if self.row_of[arg] == NONE {
            self.row_of[arg] = i;
            self.col_of[i] = arg;
        } else {
            self.free.push(i);
        }
    }

    /// Row `i`'s potential: tight on its column if assigned, else its least
    /// reduced cost (so every reduced cost starts non-negative).
    fn price(&mut self, g: &Graph<'_>, i: usize) {
        let s = self.col_of[i];
        self.u[i] = if s != NONE {
            g.cost(i, s) - self.v[s]
        } else {
            cheapest(g, &self.v, i)
        };
    }

    /// One shortest augmenting path from the free row `r0`, then the
    /// potential update that keeps every reduced cost non-negative and the
    /// assigned edges tight (as [`super::component`]).
    fn augment(&mut self, g: &Graph<'_>, r0: usize) {
        let (u, v, search, row_of) = (&mut self.u, &mut self.v, &mut self.search, &mut self.row_of);
        search.begin();
        let u0 = u[r0];
        // The least distance of a free column reached so far: a column
        // beyond it cannot be settled before the path ends.
        let mut bound = f64::INFINITY;
        g.edges(r0, |s, cost| {
            let d = cost - u0 - v[s];
            if d <= bound {
                if row_of[s] == NONE {
                    bound = d;
                }
                search.reach(s, d, NONE);
            }
        });
        let (sink, delta) = loop {
            // A row's private column is reachable from it: a free column is
            // always found.
            let Some((d, s)) = search.settle_next() else {
                unreachable!("a free column is always reachable");
            };
            let i = row_of[s];
            if i == NONE {
                break (s, d);
            }
            search.settled.push(s);
            let ui = u[i];
            g.edges(i, |k, cost| {
                let nd = d + cost - ui - v[k];
                if nd <= bound && !search.is_settled(k) {
                    if row_of[k] == NONE {
                        bound = nd;
                    }
                    search.reach(k, nd, s);
                }
            });
        };
        u[r0] += delta;
        for &s in &search.settled {
            let shift = delta - search.dist[s];
            v[s] -= shift;
            u[row_of[s]] += shift;
        }
        let mut s = sink;
        loop {
            let from = search.way[s];
            let r = if from == NONE { r0 } else { row_of[from] };
            row_of[s] = r;
            self.col_of[r] = s;
            if from == NONE {
                break;
            }
            s = from;
        }
        search.finish();
    }
}

/// The least reduced cost `c − v` of row `i`.
fn cheapest(g: &Graph<'_>, v: &[f64], i: usize) -> f64 {
    let mut best = f64::INFINITY;
    g.edges(i, |s, cost| best = best.min(cost - v[s]));
    best
}

/// `start[k]..start[k + 1]` for each key `k < bound` of `keys` (counts,
/// then prefix sums).
fn offsets_by(keys: impl Iterator<Item = usize>, bound: usize, start: &mut Vec<usize>) {
    start.clear();
    start.resize(bound + 1, 0);
    for k in keys {
        start[k + 1] += 1;
    }
    for b in 0..bound {
        start[b + 1] += start[b];
    }
}
