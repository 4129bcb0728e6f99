//! The exact assignment of one small component of GOSPA's pair graph, solved
//! from scratch: the component's pairs in local indices, then successive
//! shortest augmenting paths on its sparse graph (see [`SparseAssignment`]).
//! Components with a single estimate or a single truth are solved by a
//! minimum over their pairs. A crowd's large components go to
//! [`super::large`] instead.

use super::search::{Search, NONE};
use super::Pair;

/// The buffers of one component's assignment.
#[derive(Debug, Clone, Default)]
pub(super) struct Component {
    rows: Vec<usize>,
    cols: Vec<usize>,
    /// The component's pairs as (row, column, d^p) in local indices,
    /// sorted by row then column.
    edges: Vec<Pair>,
    /// The same in pair order, their rows, and (row, index) sorted.
    unsorted: Vec<Pair>,
    edge_rows: Vec<usize>,
    order: Vec<(usize, usize)>,
    offsets: Vec<usize>,
    /// Truths present in the component (collecting a crowd's columns).
    marks: Vec<bool>,
    /// Local index of each estimate and truth of the component (by global
    /// index; entries outside the component are stale and never read).
    local_row: Vec<usize>,
    local_col: Vec<usize>,
    lap: SparseAssignment,
}

/// `(keys[k], k)` for every k, in increasing order (keys below `bound`), by
/// a counting sort: equal to sorting the pairs, in O(len + bound).
pub(super) fn counting_sort(
    keys: &[usize],
    bound: usize,
    offsets: &mut Vec<usize>,
    out: &mut Vec<(usize, usize)>,
) {
    offsets.clear();
    offsets.resize(bound + 1, 0);
    for &key in keys {
        offsets[key + 1] += 1;
    }
    for b in 0..bound {
        offsets[b + 1] += offsets[b];
    }
    out.clear();
    out.resize(keys.len(), (0, 0));
    for (k, &key) in keys.iter().enumerate() {
        out[offsets[key]] = (key, k);
        offsets[key] += 1;
    }
}

impl Component {
    /// The optimal assignment within one component, given by its
    /// `(root, pair index)` entries: (Σ d^p over the pairs assigned, number
    /// of pairs assigned).
    pub(super) fn solve(
        &mut self,
        pairs: &[Pair],
        group: &[(usize, usize)],
        cp: f64,
    ) -> (f64, usize) {
        if let [(_, k)] = group {
            return (pairs[*k].2, 1);
        }
        // Local indices of the component's estimates and truths.
        // The distinct estimates and truths, each in increasing order (the
        // pairs come grouped by estimate in increasing order, so the rows
        // are sorted already; a crowd's columns are collected by marks).
        self.rows.clear();
        self.rows.extend(group.iter().map(|&(_, k)| pairs[k].0));
        if !self.rows.is_sorted() {
            self.rows.sort_unstable();
        }
        self.rows.dedup();
        self.cols.clear();
        self.cols.extend(group.iter().map(|&(_, k)| pairs[k].1));
        let limit = self.cols.iter().max().map_or(0, |&j| j + 1);
        if self.cols.len() >= 16 && limit <= 8 * self.cols.len() {
            self.marks.clear();
            self.marks.resize(limit, false);
            for &j in &self.cols {
                self.marks[j] = true;
            }
            self.cols.clear();
            self.cols.extend((0..limit).filter(|&j| self.marks[j]));
        } else {
            self.cols.sort_unstable();
            self.cols.dedup();
        }
        if self.rows.len() == 1 || self.cols.len() == 1 {
            // A star: the single node takes its closest neighbour.
            let best = group
                .iter()
                .map(|&(_, k)| pairs[k].2)
                .fold(f64::INFINITY, f64::min);
            return (best, 1);
        }
        // Rows on the smaller side (the order the assigned costs are summed in).
        let transpose = self.rows.len() > self.cols.len();
        let (nr, nc) = if transpose {
            (self.cols.len(), self.rows.len())
        } else {
            (self.rows.len(), self.cols.len())
        };
        let grow = |v: &mut Vec<usize>, ids: &[usize]| {
            let need = ids.last().map_or(0, |&x| x + 1);
            if v.len() < need {
                v.resize(need, 0);
            }
            for (k, &x) in ids.iter().enumerate() {
                v[x] = k;
            }
        };
        grow(&mut self.local_row, &self.rows);
        grow(&mut self.local_col, &self.cols);
        self.unsorted.clear();
        for &(_, k) in group {
            let (i, j, cost) = pairs[k];
            let a = self.local_row[i];
            let b = self.local_col[j];
            let (r, s) = if transpose { (b, a) } else { (a, b) };
            self.unsorted.push((r, s, cost));
        }
        // Sorted by (row, column), every pair distinct: a counting sort on
        // the row, then each row's few edges by column.
        self.edge_rows.clear();
        self.edge_rows.extend(self.unsorted.iter().map(|e| e.0));
        counting_sort(&self.edge_rows, nr, &mut self.offsets, &mut self.order);
        self.edges.clear();
        self.edges
            .extend(self.order.iter().map(|&(_, k)| self.unsorted[k]));
        for row in self.edges.chunk_by_mut(|a, b| a.0 == b.0) {
            row.sort_unstable_by_key(|e| e.1);
        }
        self.lap.solve(&self.edges, nr, nc, cp)
    }
}

/// The buffers of [`SparseAssignment::solve`].
#[derive(Debug, Clone, Default)]
struct SparseAssignment {
    /// Offsets of each row's edges in the sorted edge list (`rows + 1`).
    start: Vec<usize>,
    u: Vec<f64>,
    /// Column potentials: the `cols` real columns, then one private
    /// "unassigned" column per row.
    v: Vec<f64>,
    row_of: Vec<usize>,
    col_of: Vec<usize>,
    search: Search,
}

impl SparseAssignment {
    /// The minimum of `Σ d^p` over the assigned pairs `+ c^p` per row left
    /// unassigned, over every partial assignment that uses only `edges`
    /// (`(row, column, d^p)`, sorted by row then column, each `d^p < c^p`):
    /// the GOSPA optimum of a component, since a pair at or beyond c saves
    /// nothing. Each row may take its own private unassigned column at cost
    /// `c^p`, which makes it a rectangular assignment of every row; it is
    /// solved exactly by successive shortest augmenting paths (Dijkstra on the
    /// reduced costs `cost − u_r − v_s ≥ 0`, the Hungarian method on a sparse
    /// graph), started from each row's cheapest column (a row reduction).
    /// Work: O(E log E) per augmentation on the edges reached, instead of a
    /// dense r × s matrix. Returns (Σ d^p over the assigned pairs, their
    /// number), summed in row order.
    fn solve(&mut self, edges: &[Pair], rows: usize, cols: usize, cp: f64) -> (f64, usize) {
        let all = cols + rows;
        self.start.clear();
        self.start.resize(rows + 1, 0);
        for &(r, _, _) in edges {
            self.start[r + 1] += 1;
        }
        for r in 0..rows {
            self.start[r + 1] += self.start[r];
        }
        self.u.clear();
        self.u.resize(rows, 0.0);
        self.v.clear();
        self.v.resize(all, 0.0);
        self.row_of.clear();
        self.row_of.resize(all, NONE);
        self.col_of.clear();
        self.col_of.resize(rows, NONE);
        self.search.reset(all);
        // Row reduction: u_r = min_s c_rs (v = 0), each row on its cheapest
        // column when that column is still free (a tight edge).
        for r in 0..rows {
            let (mut best, mut arg) = (cp, cols + r);
            for &(_, s, cost) in &edges[self.start[r]..self.start[r + 1]] {
                if cost < best {
                    (best, arg) = (cost, s);
                }
            }
            self.u[r] = best;
            if self.row_of[arg] == NONE {
                self.row_of[arg] = r;
                self.col_of[r] = arg;
            }
        }
        for r in 0..rows {
            if self.col_of[r] == NONE {
                self.augment(edges, r, cols, cp);
            }
        }
        let (mut total, mut count) = (0.0, 0usize);
        for r in 0..rows {
            let s = self.col_of[r];
            if s < cols {
                let row = &edges[self.start[r]..self.start[r + 1]];
                let k = row.partition_point(|e| e.1 < s);
                total += row[k].2;
                count += 1;
            }
        }
        (total, count)
    }

    /// The `k`-th edge of row `r` (`k` from `start[r]` to `start[r + 1]`
    /// inclusive): the row's own edges, then its private unassigned column.
    fn edge(&self, edges: &[Pair], r: usize, k: usize, cols: usize, cp: f64) -> (usize, f64) {
        if k < self.start[r + 1] {
            (edges[k].1, edges[k].2)
        } else {
            (cols + r, cp)
        }
    }

    /// One shortest augmenting path from the free row `r0`, then the
    /// potential update that keeps every reduced cost non-negative and the
    /// matched edges tight.
    fn augment(&mut self, edges: &[Pair], r0: usize, cols: usize, cp: f64) {
        self.search.begin();
        for k in self.start[r0]..=self.start[r0 + 1] {
            let (s, cost) = self.edge(edges, r0, k, cols, cp);
            let d = cost - self.u[r0] - self.v[s];
            self.search.reach(s, d, NONE);
        }
        let (sink, delta) = loop {
            // A row's private column is always reachable from it: the heap
            // cannot run dry before a free column is settled.
            let Some((d, s)) = self.search.settle_next() else {
                unreachable!("a free column is always reachable");
            };
            let i = self.row_of[s];
            if i == NONE {
                break (s, d);
            }
            self.search.settled.push(s);
            for e in self.start[i]..=self.start[i + 1] {
                let (k, cost) = self.edge(edges, i, e, cols, cp);
                if !self.search.is_settled(k) {
                    let nd = d + cost - self.u[i] - self.v[k];
                    self.search.reach(k, nd, s);
                }
            }
        };
        self.u[r0] += delta;
        for &s in &self.search.settled {
            let shift = delta - self.search.dist[s];
            self.v[s] -= shift;
            self.u[self.row_of[s]] += shift;
        }
        let mut s = sink;
        loop {
            let from = self.search.way[s];
            let r = if from == NONE { r0 } else { self.row_of[from] };
            self.row_of[s] = r;
            self.col_of[r] = s;
            if from == NONE {
                break;
            }
            s = from;
        }
        self.search.finish();
    }
}
