//! The pairs of GOSPA closer than the cut-off c: every combination for small
//! sets, else a grid of cell size c (a truth closer than c to an estimate
//! lies in one of the 3 × 3 cells around the estimate's). Both give the
//! pairs grouped by estimate in increasing order.

use super::{Metric, Pair};

/// The buffers of the grid search, reused across calls.
#[derive(Debug, Clone, Default)]
pub(super) struct Grid {
    /// Truths with a finite position, by cell (unsorted until needed).
    pub(super) cells: Vec<((i64, i64), usize)>,
    /// Offsets of each cell's truths in `by_cell` (dense grid).
    start: Vec<usize>,
    fill: Vec<usize>,
    /// The truths' positions and indices in cell order (dense grid).
    by_cell: Vec<([f64; 2], usize)>,
}

pub(super) fn finite(q: &[f64; 2]) -> bool {
    q[0].is_finite() && q[1].is_finite()
}

/// Every pair closer than c, by testing every combination.
pub(super) fn all_close_pairs(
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
pub(super) fn grid_close_pairs(
    estimates: &[[f64; 2]],
    truths: &[[f64; 2]],
    metric: Metric,
    grid: &mut Grid,
    out: &mut Vec<Pair>,
) {
    let c = metric.c;
    // Saturating casts put huge coordinates in the edge cells; the distance
    // test decides.
    let cell = |q: &[f64; 2]| ((q[0] / c).floor() as i64, (q[1] / c).floor() as i64);
    let sorted = &mut grid.cells;
    sorted.clear();
    sorted.extend(
        truths
            .iter()
            .enumerate()
            .filter(|(_, y)| finite(y))
            .map(|(j, y)| (cell(y), j)),
    );
    if !grid.dense_close_pairs(estimates, truths, metric, out) {
        sorted_close_pairs(estimates, truths, metric, &mut grid.cells, out);
    }
}

/// [`grid_close_pairs`] by the truths' cells sorted (`sorted` holds them,
/// unsorted) and binary searches: for any spread of coordinates.
pub(super) fn sorted_close_pairs(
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

/// The bounding cells `(lo, hi)` of `cells`, when a dense array of them has
/// at most a few cells per truth and fits comfortably in an index.
fn dense_bounds(cells: &[((i64, i64), usize)]) -> Option<((i64, i64), (i64, i64))> {
    let &((x0, y0), _) = cells.first()?;
    let (mut lo, mut hi) = ((x0, y0), (x0, y0));
    for &((kx, ky), _) in cells {
        lo = (lo.0.min(kx), lo.1.min(ky));
        hi = (hi.0.max(kx), hi.1.max(ky));
    }
    let limit = 1i64 << 40;
    if [lo.0, lo.1, hi.0, hi.1].iter().any(|k| k.abs() >= limit) {
        return None;
    }
    let (columns, rows) = ((hi.0 - lo.0 + 1) as u64, (hi.1 - lo.1 + 1) as u64);
    (columns.saturating_mul(rows) <= 4 * cells.len() as u64 + 64).then_some((lo, hi))
}

impl Grid {
    /// [`grid_close_pairs`] on a dense array of the cells spanned by the
    /// truths (`self.cells`, unsorted), when it has at most a few cells per
    /// truth: a counting sort instead of a comparison sort, and each
    /// estimate's 3 × 3 cells read without binary searches, in the same
    /// order (by cell column, then row, then truth). The truths' positions
    /// are copied in cell order, so the cells around an estimate are three
    /// contiguous runs. Returns `false`, doing nothing, when the cells are
    /// too many or too far out for it.
    pub(super) fn dense_close_pairs(
        &mut self,
        estimates: &[[f64; 2]],
        truths: &[[f64; 2]],
        metric: Metric,
        out: &mut Vec<Pair>,
    ) -> bool {
        let Some((lo, hi)) = dense_bounds(&self.cells) else {
            return false;
        };
        let rows = (hi.1 - lo.1 + 1) as usize;
        let index = |kx: i64, ky: i64| (kx - lo.0) as usize * rows + (ky - lo.1) as usize;
        // Truths by cell (column-major, so a column's rows are contiguous),
        // each cell's in increasing order.
        let cells = (hi.0 - lo.0 + 1) as usize * rows;
        self.start.clear();
        self.start.resize(cells + 1, 0);
        for &((kx, ky), _) in &self.cells {
            self.start[index(kx, ky) + 1] += 1;
        }
        for k in 0..cells {
            self.start[k + 1] += self.start[k];
        }
        self.fill.clear();
        self.fill.extend_from_slice(&self.start);
        self.by_cell.clear();
        self.by_cell.resize(self.cells.len(), ([0.0; 2], 0));
        for &((kx, ky), j) in &self.cells {
            let at = &mut self.fill[index(kx, ky)];
            self.by_cell[*at] = (truths[j], j);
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
                let run = self.start[index(kx, y_lo)]..self.start[index(kx, y_hi) + 1];
                for (y, j) in &self.by_cell[run] {
                    if let Some(cost) = metric.pair_cost(x, y) {
                        out.push((i, *j, cost));
                    }
                }
            }
        }
        true
    }
}
