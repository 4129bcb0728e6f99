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
//! search); a dense crowd's searches settle about 15 columns each. The
//! edges are copied once per call into one flat list per row (column,
//! cost; its private column last), and what a search keeps per column sits
//! with the column's potential and row in one record, marked by the
//! search's stamp instead of reset column by column (the same searches,
//! settled in the same order, as with the shared [`super::search`]).
//!
//! Ideas measured and left out, on the first 100 steps of the dense
//! 1,000-castaway mission of `scenarios/scale/`: carrying the previous
//! step's potentials (the optimal matching changes for about 350 of the
//! 750–1,000 assigned estimates from one step to the next there, and
//! restoring the free columns' common potential freed more rows than the
//! cold row reduction leaves); Jonker and Volgenant's augmenting row
//! reduction (auction bids before the searches: 225 searches a step instead
//! of 364, but 20 columns settled each instead of 15 and 5,500 bids a step,
//! +11 % instructions); a binary heap of the reached columns instead of the
//! list (about 25 entries: +7 %); and each row's edges cheapest first with
//! early exits (the sorting costs more than it saves: +4 %); and solving on
//! each estimate's k nearest truths only, then checking the dual on the
//! other pairs (k = 6: 212–484 of the 1,000 rows fail the check, by up to
//! 92 m²; k = 10: 154–369 rows, by up to 78 m²; at every one of the 100
//! steps — the sparse optimum is far from the full one); and other orders
//! of the free rows' searches (the same optimum: the reverse order settles
//! 545,259 columns over the 100 steps instead of 557,159, −1 % instructions,
//! an accident of this crowd rather than a reason; by increasing potential
//! 530,470, but the sort costs what it saves; by decreasing potential
//! 566,964, +3 %). Rows of other components have no edges here and take
//! their private column.

use super::search::NONE;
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

/// What the assignment and its searches keep per column (the truths, then
/// one private column per estimate), in one place.
#[derive(Debug, Clone, Copy)]
struct Column {
    /// The potential.
    v: f64,
    /// The row assigned to it, or [`NONE`].
    row: usize,
    /// The search's distance and predecessor (the column the shortest path
    /// came from; [`NONE`]: the free row itself), valid when `seen` is the
    /// search's stamp.
    dist: f64,
    way: usize,
    /// Its place in the list of reached columns while unsettled ([`NONE`]
    /// once dropped beyond the bound).
    place: usize,
    /// The stamp of the last search that reached it, and that settled it.
    seen: u64,
    settled: u64,
}

impl Default for Column {
    fn default() -> Column {
        Column {
            v: 0.0,
            row: NONE,
            dist: f64::INFINITY,
            way: NONE,
            place: NONE,
            seen: 0,
            settled: 0,
        }
    }
}

/// The reached, unsettled columns of a search with their distances: a
/// column has at most one entry at a time (its `place`), so a buffer of one
/// entry per column, sized once per call, never grows during a search (no
/// call to grow it in the relaxation loop).
#[derive(Debug, Clone, Default)]
struct Reached {
    entries: Vec<(f64, usize)>,
    len: usize,
}

impl Reached {
    /// Room for `columns` entries, none live.
    fn reset(&mut self, columns: usize) {
        self.entries.clear();
        self.entries.resize(columns, (f64::INFINITY, NONE));
        self.len = 0;
    }

    /// Appends an entry; returns its place.
    #[inline]
    fn push(&mut self, d: f64, s: usize) -> usize {
        let at = self.len;
        self.entries[at] = (d, s);
        self.len += 1;
        at
    }
}

/// The buffers of [`LargeAssignment::solve`].
#[derive(Debug, Clone, Default)]
pub(super) struct LargeAssignment {
    /// Offsets of each estimate's edges in `edges` (`m + 1`).
    start: Vec<usize>,
    /// (column, cost) of each estimate's pairs, then its private column.
    edges: Vec<(usize, f64)>,
    u: Vec<f64>,
    columns: Vec<Column>,
    col_of: Vec<usize>,
    free: Vec<usize>,
    /// Reached, unsettled columns with their distances (scanned for the nearest).
    todo: Reached,
    /// The columns settled before the free one, in order.
    settled: Vec<usize>,
    /// The stamp of the current search (a search's marks are those equal to it).
    stamp: u64,

    pub(super) stats: LargeStats,
}

impl LargeAssignment {
    /// Solves the rows of the estimates marked in `active` (`active[i]` for
    /// estimate `i < m`); `pairs` grouped by estimate in increasing order.
    /// Afterwards [`LargeAssignment::truth_of`] and
    /// [`LargeAssignment::estimate_of`] give the assignment.
    pub(super) fn solve(&mut self, pairs: &[Pair], m: usize, n: usize, cp: f64, active: &[bool]) {
        self.edges_of(pairs, m, n, cp, active);
        self.stats.calls += 1;
        let all = n + m;
        self.u.clear();
        self.u.resize(m, 0.0);
        self.columns.clear();
        self.columns.resize(all, Column::default());
        self.todo.reset(all);
        self.stamp = 0;
        self.col_of.clear();
        self.col_of.resize(m, NONE);
        self.free.clear();
        for i in (0..m).filter(|&i| active[i]) {
            self.reduce_row(i);
        }
        let free = std::mem::take(&mut self.free);
        for &i in &free {
            self.augment(i);
        }
        self.stats.augmentations += free.len() as u64;
        self.free = free;
    }

    /// The edges of the active rows: each one's pairs in order, then its
    /// private column (cost `cp`); inactive rows have none.
    fn edges_of(&mut self, pairs: &[Pair], m: usize, n: usize, cp: f64, active: &[bool]) {
        self.start.clear();
        self.edges.clear();
        self.start.push(0);
        let mut at = 0;
        for (i, &on) in active.iter().enumerate().take(m) {
            let from = at;
            while pairs.get(at).is_some_and(|p| p.0 == i) {
                at += 1;
            }
            if on {
                let own = &pairs[from..at];
                self.edges.extend(own.iter().map(|&(_, j, cost)| (j, cost)));
                self.edges.push((n + i, cp));
            }
            self.start.push(self.edges.len());
        }
    }

    /// The truth assigned to estimate `i`, if any.
    pub(super) fn truth_of(&self, i: usize, n: usize) -> Option<usize> {
        Some(self.col_of[i]).filter(|&s| s < n)
    }

    /// The estimate assigned to truth `j`, if any.
    pub(super) fn estimate_of(&self, j: usize) -> Option<usize> {
        Some(self.columns[j].row).filter(|&r| r != NONE)
    }

    /// The cost of row `i`'s edge to column `s` (NaN without one).
    pub(super) fn pair_cost(&self, i: usize, s: usize) -> f64 {
        self.row_edges(i)
            .iter()
            .find(|e| e.0 == s)
            .map_or(f64::NAN, |e| e.1)
    }

    fn row_edges(&self, i: usize) -> &[(usize, f64)] {
        &self.edges[self.start[i]..self.start[i + 1]]
    }

    /// Row reduction of row `i`: its potential its cheapest edge (every
    /// column potential is still zero, so every reduced cost starts
    /// non-negative and the edge taken is tight), its column the first of
    /// equals, taken if free, else `i` waits.
    fn reduce_row(&mut self, i: usize) {
        let (mut best, mut arg) = (f64::INFINITY, NONE);
        for &(s, cost) in self.row_edges(i) {
            if cost < best {
                (best, arg) = (cost, s);
            }
        }
        self.u[i] = best;
        if self.columns[arg].row == NONE {
            self.columns[arg].row = i;
            self.col_of[i] = arg;
        } else {
            self.free.push(i);
        }
    }

    /// Column `s` reached at reduced distance `d` from column `from`.
    #[inline]
    fn reach(
        columns: &mut [Column],
        todo: &mut Reached,
        stamp: u64,
        s: usize,
        d: f64,
        from: usize,
    ) {
        let col = &mut columns[s];
        if col.seen != stamp {
            col.seen = stamp;
            col.dist = d;
            col.way = from;
            col.place = todo.push(d, s);
        } else if d < col.dist {
            col.dist = d;
            col.way = from;
            if col.place == NONE {
                col.place = todo.push(d, s);
            } else {
                todo.entries[col.place].0 = d;
            }
        }
    }

    /// Drops the entries beyond `bound` from the list (marked off it, so
    /// that a later, nearer reach puts the column back).
    fn drop_beyond(columns: &mut [Column], todo: &mut Reached, bound: f64) {
        let mut kept = 0;
        for read in 0..todo.len {
            let (d, s) = todo.entries[read];
            if d > bound {
                columns[s].place = NONE;
            } else {
                todo.entries[kept] = (d, s);
                columns[s].place = kept;
                kept += 1;
            }
        }
        todo.len = kept;
    }

    /// The nearest reached column not settled yet (the smallest index of
    /// equals), taken off the list: (distance, column).
    fn nearest(columns: &mut [Column], todo: &mut Reached) -> Option<(f64, usize)> {
        let live = &todo.entries[..todo.len];
        let mut best = *live.first()?;
        let mut at = 0;
        for (k, &(d, s)) in live.iter().enumerate().skip(1) {
            if d < best.0 || (d == best.0 && s < best.1) {
                best = (d, s);
                at = k;
            }
        }
        todo.len -= 1;
        if at < todo.len {
            let moved = todo.entries[todo.len];
            todo.entries[at] = moved;
            columns[moved.1].place = at;
        }
        Some(best)
    }

    /// One shortest augmenting path from the free row `r0`, then the
    /// potential update that keeps every reduced cost non-negative and the
    /// assigned edges tight (as [`super::component`]).
    fn augment(&mut self, r0: usize) {
        self.stamp += 1;
        let stamp = self.stamp;
        let (u, columns, todo, settled) = (
            &mut self.u[..],
            &mut self.columns[..],
            &mut self.todo,
            &mut self.settled,
        );
        let edges = &self.edges[..];
        let start = &self.start[..];
        todo.len = 0;
        settled.clear();
        let u0 = u[r0];
        // The least distance of a free column reached so far: a column
        // beyond it cannot be settled before the path ends.
        let mut bound = f64::INFINITY;
        for &(s, cost) in &edges[start[r0]..start[r0 + 1]] {
            let col = &columns[s];
            let d = cost - u0 - col.v;
            if d <= bound {
                if col.row == NONE {
                    bound = d;
                }
                Self::reach(columns, todo, stamp, s, d, NONE);
            }
        }
        // When a nearer free column tightens the bound, the entries beyond
        // it leave the list (they can never be settled before the path
        // ends): the same columns settled in the same order, with shorter
        // scans for the nearest (0.98× GOSPA's instructions on the dense
        // 1,000-castaway mission).
        let mut pruned = bound;
        let (sink, delta) = loop {
            if bound < pruned && todo.len > 4 {
                Self::drop_beyond(columns, todo, bound);
                pruned = bound;
            }
            // A row's private column is reachable from it: a free column is
            // always found.
            let Some((d, s)) = Self::nearest(columns, todo) else {
                unreachable!("a free column is always reachable");
            };
            self.stats.settled += 1;
            columns[s].settled = stamp;
            let i = columns[s].row;
            if i == NONE {
                break (s, d);
            }
            settled.push(s);
            let ui = u[i];
            for &(k, cost) in &edges[start[i]..start[i + 1]] {
                let col = &columns[k];
                let nd = d + cost - ui - col.v;
                if nd <= bound && col.settled != stamp {
                    if col.row == NONE {
                        bound = nd;
                    }
                    Self::reach(columns, todo, stamp, k, nd, s);
                }
            }
        };
        u[r0] += delta;
        for &s in settled.iter() {
            let col = &mut columns[s];
            let shift = delta - col.dist;
            col.v -= shift;
            u[col.row] += shift;
        }
        let mut s = sink;
        loop {
            let from = columns[s].way;
            let r = if from == NONE { r0 } else { columns[from].row };
            columns[s].row = r;
            self.col_of[r] = s;
            if from == NONE {
                break;
            }
            s = from;
        }
    }
}
