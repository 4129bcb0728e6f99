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
//! 1. the pairs closer than c are found on a grid of cell size c: the truths
//!    sorted by cell, each estimate looks up the 3 × 3 cells around its own by
//!    binary search, O((|X| + |Y|) log |Y|) plus the pairs when the points are
//!    spread out (a counting sort into a dense array of cells and direct
//!    lookups, the same pairs in the same order, when the truths span at
//!    most a few cells each; small sets are simply tested pair by pair);
//! 2. if every estimate's closest truth is a different one, that pairing is
//!    optimal (each estimate takes its best saving, a lower bound on any
//!    assignment) and the search stops — the usual case of well-separated
//!    tracks;
//! 3. otherwise components are formed by union–find, and each component with
//!    a single estimate or a single truth is solved by a minimum over its
//!    pairs; a larger one by an exact minimum-cost assignment on its pairs
//!    only: each row (the smaller side) may also take a private "unassigned"
//!    column at cost c^p, and successive shortest augmenting paths (Dijkstra
//!    on reduced costs with row and column potentials, the Hungarian method
//!    on a sparse graph, started from each row's cheapest column) assign
//!    every row. A path explores only the pairs it reaches, so a dense crowd
//!    (every point within c of a neighbour, one component) costs about
//!    O(E log E) per augmentation instead of the O(r² · s) of a dense matrix.
//!    The dense Hungarian method is kept in the tests as the oracle.
//!
//! Points with a non-finite coordinate are never assigned (they count as a
//! missed or false target). [`Workspace`] keeps the buffers between calls,
//! so a metric evaluated every step allocates nothing once warm.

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

/// The buffers of [`gospa`], reusable across calls.
#[derive(Debug, Clone, Default)]
pub struct Workspace {
    pairs: Vec<Pair>,
    /// Truths with a finite position by grid cell (the grid search).
    sorted: Vec<((i64, i64), usize)>,
    /// Union–find over estimates `0..m` and truths `m..m+n`.
    parent: Vec<usize>,
    /// (component root, pair index), sorted.
    by_root: Vec<(usize, usize)>,
    /// The component root of each pair.
    roots: Vec<usize>,
    /// Counting-sort offsets.
    offsets: Vec<usize>,
    /// Truths taken by some estimate's closest pair (the fast path).
    taken: Vec<bool>,
    component: Component,
}

/// The buffers of one component's assignment.
#[derive(Debug, Clone, Default)]
struct Component {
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
        if m * n <= SMALL {
            all_close_pairs(estimates, truths, metric, &mut self.pairs);
        } else {
            grid_close_pairs(estimates, truths, metric, &mut self.sorted, &mut self.pairs);
        }
        let cp = metric.pow_c();
        if fast {
            if let Some((localisation, assigned)) = self.closest_pairs_if_distinct(n) {
                let unassigned = (m + n - 2 * assigned) as f64;
                return metric.root(localisation + cp / ALPHA * unassigned);
            }
        }

        self.parent.clear();
        self.parent.extend(0..m + n);
        let parent = &mut self.parent;
        for &(i, j, _) in &self.pairs {
            let (a, b) = (find(parent, i), find(parent, m + j));
            if a != b {
                parent[a.max(b)] = a.min(b);
            }
        }
        // (root, pair index) in increasing order, by a counting sort on the
        // root (roots are below m + n; pair indices come in increasing order).
        self.roots.clear();
        for pair in &self.pairs {
            self.roots.push(find(parent, pair.0));
        }
        counting_sort(&self.roots, m + n, &mut self.offsets, &mut self.by_root);

        let mut localisation = 0.0;
        let mut assigned = 0usize;
        for group in self.by_root.chunk_by(|a, b| a.0 == b.0) {
            let (cost, count) = self.component.solve(&self.pairs, group, cp);
            localisation += cost;
            assigned += count;
        }
        let unassigned = (m + n - 2 * assigned) as f64;
        metric.root(localisation + cp / ALPHA * unassigned)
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

/// `(keys[k], k)` for every k, in increasing order (keys below `bound`), by
/// a counting sort: equal to sorting the pairs, in O(len + bound).
fn counting_sort(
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

/// Root of `x`, halving the path on the way.
fn find(parent: &mut [usize], mut x: usize) -> usize {
    while parent[x] != x {
        parent[x] = parent[parent[x]];
        x = parent[x];
    }
    x
}

fn finite(q: &[f64; 2]) -> bool {
    q[0].is_finite() && q[1].is_finite()
}

/// Every pair closer than c, by testing every combination.
fn all_close_pairs(
    estimates: &[[f64; 2]],
    truths: &[[f64; 2]],
    metric: Metric,
    out: &mut Vec<Pair>,
) {
    for (i, x) in estimates.iter().enumerate() {
        for (j, y) in truths.iter().enumerate() {
            if let Some(cost) = metric.pair_cost(x, y) {
                out.push((i, j, cost));
            }
        }
    }
}

/// Every pair closer than c, on a grid of cell size c: a truth closer than c
/// to an estimate lies in one of the 3 × 3 cells around the estimate's.
fn grid_close_pairs(
    estimates: &[[f64; 2]],
    truths: &[[f64; 2]],
    metric: Metric,
    sorted: &mut Vec<((i64, i64), usize)>,
    out: &mut Vec<Pair>,
) {
    let c = metric.c;
    // Saturating casts put huge coordinates in the edge cells; the distance
    // test decides.
    let cell = |q: &[f64; 2]| ((q[0] / c).floor() as i64, (q[1] / c).floor() as i64);
    sorted.clear();
    sorted.extend(
        truths
            .iter()
            .enumerate()
            .filter(|(_, y)| finite(y))
            .map(|(j, y)| (cell(y), j)),
    );
    if !dense_close_pairs(estimates, truths, metric, sorted, out) {
        sorted_close_pairs(estimates, truths, metric, sorted, out);
    }
}

/// [`grid_close_pairs`] by the truths' cells sorted (`sorted` holds them,
/// unsorted) and binary searches: for any spread of coordinates.
fn sorted_close_pairs(
    estimates: &[[f64; 2]],
    truths: &[[f64; 2]],
    metric: Metric,
    sorted: &mut [((i64, i64), usize)],
    out: &mut Vec<Pair>,
) {
    let c = metric.c;
    let cell = |q: &[f64; 2]| ((q[0] / c).floor() as i64, (q[1] / c).floor() as i64);
    sorted.sort_unstable();
    for (i, x) in estimates.iter().enumerate().filter(|(_, x)| finite(x)) {
        let (cx, cy) = cell(x);
        let (y_lo, y_hi) = (cy.saturating_sub(1), cy.saturating_add(1));
        for dx in -1i64..=1 {
            let kx = cx.saturating_add(dx);
            // Saturation can map two offsets to one column of cells: visit it once.
            if dx != 0 && kx == cx {
                continue;
            }
            // Cells (kx, y_lo..=y_hi) are contiguous in the sorted order.
            let lo = sorted.partition_point(|&(k, _)| k < (kx, y_lo));
            let hi = sorted.partition_point(|&(k, _)| k <= (kx, y_hi));
            for &(_, j) in &sorted[lo..hi] {
                if let Some(cost) = metric.pair_cost(x, &truths[j]) {
                    out.push((i, j, cost));
                }
            }
        }
    }
}

/// [`grid_close_pairs`] on a dense array of the cells spanned by the
/// truths (`cells_of_truths`, unsorted), when it has at most a few
/// cells per truth: a counting sort instead of a comparison sort, and each
/// estimate's 3 × 3 cells read without binary searches, in the same order
/// (by cell column, then row, then truth). Returns `false`, doing nothing,
/// when the cells are too many or too far out for it.
fn dense_close_pairs(
    estimates: &[[f64; 2]],
    truths: &[[f64; 2]],
    metric: Metric,
    cells_of_truths: &[((i64, i64), usize)],
    out: &mut Vec<Pair>,
) -> bool {
    let Some(&((x0, y0), _)) = cells_of_truths.first() else {
        return false;
    };
    let (mut lo, mut hi) = ((x0, y0), (x0, y0));
    for &((kx, ky), _) in cells_of_truths.iter() {
        lo = (lo.0.min(kx), lo.1.min(ky));
        hi = (hi.0.max(kx), hi.1.max(ky));
    }
    let limit = 1i64 << 40;
    if [lo.0, lo.1, hi.0, hi.1].iter().any(|k| k.abs() >= limit) {
        return false;
    }
    let (columns, rows) = ((hi.0 - lo.0 + 1) as u64, (hi.1 - lo.1 + 1) as u64);
    if columns.saturating_mul(rows) > 4 * cells_of_truths.len() as u64 + 64 {
        return false;
    }
    let rows = rows as usize;
    let index = |kx: i64, ky: i64| (kx - lo.0) as usize * rows + (ky - lo.1) as usize;
    // Truths by cell (column-major, so a column's rows are contiguous), each
    // cell's in increasing order.
    let cells = columns as usize * rows;
    let mut start = vec![0usize; cells + 1];
    for &((kx, ky), _) in cells_of_truths.iter() {
        start[index(kx, ky) + 1] += 1;
    }
    for k in 0..cells {
        start[k + 1] += start[k];
    }
    let mut fill = start.clone();
    let mut by_cell = vec![0usize; cells_of_truths.len()];
    for &((kx, ky), j) in cells_of_truths.iter() {
        let at = &mut fill[index(kx, ky)];
        by_cell[*at] = j;
        *at += 1;
    }
    let c = metric.c;
    for (i, x) in estimates.iter().enumerate().filter(|(_, x)| finite(x)) {
        let (cx, cy) = ((x[0] / c).floor() as i64, (x[1] / c).floor() as i64);
        let (y_lo, y_hi) = (
            cy.saturating_sub(1).max(lo.1),
            cy.saturating_add(1).min(hi.1),
        );
        if y_lo > y_hi {
            continue;
        }
        let (x_lo, x_hi) = (
            cx.saturating_sub(1).max(lo.0),
            cx.saturating_add(1).min(hi.0),
        );
        for kx in x_lo..=x_hi {
            for &j in &by_cell[start[index(kx, y_lo)]..start[index(kx, y_hi) + 1]] {
                if let Some(cost) = metric.pair_cost(x, &truths[j]) {
                    out.push((i, j, cost));
                }
            }
        }
    }
    true
}

impl Component {
    /// The optimal assignment within one component, given by its
    /// `(root, pair index)` entries: (Σ d^p over the pairs assigned, number
    /// of pairs assigned).
    fn solve(&mut self, pairs: &[Pair], group: &[(usize, usize)], cp: f64) -> (f64, usize) {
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

/// Marks a column or row without a partner in [`SparseAssignment`].
const NONE: usize = usize::MAX;

/// A column's distance in the heap of [`SparseAssignment::augment`]: ordered
/// by distance, then by column (a deterministic total order).
#[derive(Debug, Clone, Copy, PartialEq)]
struct Reach(f64, usize);

impl Eq for Reach {}

impl PartialOrd for Reach {
    fn partial_cmp(&self, other: &Self) -> Option<std::cmp::Ordering> {
        Some(self.cmp(other))
    }
}

impl Ord for Reach {
    /// Reversed, so that the max-heap `BinaryHeap` pops the nearest column first.
    fn cmp(&self, other: &Self) -> std::cmp::Ordering {
        other.0.total_cmp(&self.0).then(other.1.cmp(&self.1))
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
    dist: Vec<f64>,
    /// The column the shortest path came from (`NONE`: the free row itself).
    way: Vec<usize>,
    /// 0 untouched, 1 reached, 2 settled (reset through `touched`).
    state: Vec<u8>,
    touched: Vec<usize>,
    settled: Vec<usize>,
    heap: std::collections::BinaryHeap<Reach>,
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
        self.dist.clear();
        self.dist.resize(all, f64::INFINITY);
        self.way.clear();
        self.way.resize(all, NONE);
        self.state.clear();
        self.state.resize(all, 0);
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

    fn reach(&mut self, s: usize, d: f64, from: usize) {
        if self.state[s] == 0 {
            self.state[s] = 1;
            self.touched.push(s);
        }
        if d < self.dist[s] {
            self.dist[s] = d;
            self.way[s] = from;
            self.heap.push(Reach(d, s));
        }
    }

    /// One shortest augmenting path from the free row `r0`, then the
    /// potential update that keeps every reduced cost non-negative and the
    /// matched edges tight.
    fn augment(&mut self, edges: &[Pair], r0: usize, cols: usize, cp: f64) {
        self.heap.clear();
        self.touched.clear();
        self.settled.clear();
        for k in self.start[r0]..=self.start[r0 + 1] {
            let (s, cost) = self.edge(edges, r0, k, cols, cp);
            let d = cost - self.u[r0] - self.v[s];
            self.reach(s, d, NONE);
        }
        let (sink, delta) = loop {
            // A row's private column is always reachable from it: the heap
            // cannot run dry before a free column is settled.
            let Some(Reach(d, s)) = self.heap.pop() else {
                unreachable!("a free column is always reachable");
            };
            if self.state[s] == 2 || d > self.dist[s] {
                continue;
            }
            self.state[s] = 2;
            let i = self.row_of[s];
            if i == NONE {
                break (s, d);
            }
            self.settled.push(s);
            for e in self.start[i]..=self.start[i + 1] {
                let (k, cost) = self.edge(edges, i, e, cols, cp);
                if self.state[k] != 2 {
                    let nd = d + cost - self.u[i] - self.v[k];
                    self.reach(k, nd, s);
                }
            }
        };
        self.u[r0] += delta;
        for &s in &self.settled {
            let shift = delta - self.dist[s];
            self.v[s] -= shift;
            self.u[self.row_of[s]] += shift;
        }
        let mut s = sink;
        loop {
            let from = self.way[s];
            let r = if from == NONE { r0 } else { self.row_of[from] };
            self.row_of[s] = r;
            self.col_of[r] = s;
            if from == NONE {
                break;
            }
            s = from;
        }
        for &s in &self.touched {
            self.state[s] = 0;
            self.dist[s] = f64::INFINITY;
            self.way[s] = NONE;
        }
    }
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
        grid_close_pairs(x, y, metric, &mut Vec::new(), &mut grid);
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
            let used = dense_close_pairs(&x, &y, metric, &sorted, &mut dense);
            sorted_close_pairs(&x, &y, metric, &mut sorted, &mut by_sort);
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
}
