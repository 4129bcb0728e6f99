//! The exact minimum-cost assignment of a small dense cost matrix, for
//! global-nearest-neighbour data association ([`super::association`]).
//!
//! Rows (tracks) are assigned to distinct columns (detections and one
//! private "missed" column per track), `rows ≤ cols`, minimising the sum of
//! the chosen costs: the Hungarian method in its shortest-augmenting-path
//! form with row and column potentials (Jonker and Volgenant, "A shortest
//! augmenting path algorithm for dense and sparse linear assignment
//! problems", Computing 38, 1987), the same family as the GOSPA metric's
//! sparse solver (`crate::gospa`). One row is added per search; each search
//! is a Dijkstra over reduced costs, which stay non-negative, so the result
//! is optimal. Forbidden pairs carry [`FORBIDDEN`], a finite cost larger
//! than any feasible assignment's, so an instance with a feasible
//! assignment never picks one (callers keep one always feasible).

/// The cost of a pair that must not be chosen.
pub const FORBIDDEN: f64 = 1e15;

/// The column of each row in a minimum-cost assignment of `rows` rows to
/// distinct columns of the row-major `cost` (`rows × cols`, `rows ≤ cols`,
/// finite costs). Ties go to the lowest column found first.
pub fn min_cost_assignment(cost: &[f64], rows: usize, cols: usize) -> Vec<usize> {
    assert!(
        rows <= cols && cost.len() == rows * cols,
        "assignment shape"
    );
    // 1-based columns; column 0 is the virtual start of each search.
    let mut u = vec![0.0; rows + 1];
    let mut v = vec![0.0; cols + 1];
    let mut row_of = vec![0usize; cols + 1];
    let mut way = vec![0usize; cols + 1];
    for r in 1..=rows {
        row_of[0] = r;
        let mut col = 0usize;
        let mut min_slack = vec![f64::INFINITY; cols + 1];
        let mut used = vec![false; cols + 1];
        loop {
            used[col] = true;
            let row = row_of[col];
            let (mut delta, mut next) = (f64::INFINITY, 0usize);
            for c in 1..=cols {
                if used[c] {
                    continue;
                }
                let reduced = cost[(row - 1) * cols + (c - 1)] - u[row] - v[c];
                if reduced < min_slack[c] {
                    min_slack[c] = reduced;
                    way[c] = col;
                }
                if min_slack[c] < delta {
                    delta = min_slack[c];
                    next = c;
                }
            }
            for c in 0..=cols {
                if used[c] {
                    u[row_of[c]] += delta;
                    v[c] -= delta;
                } else {
                    min_slack[c] -= delta;
                }
            }
            col = next;
            if row_of[col] == 0 {
                break;
            }
        }
        // Augment along the path back to the virtual start.
        while col != 0 {
            let prev = way[col];
            row_of[col] = row_of[prev];
            col = prev;
        }
    }
    let mut col_of = vec![0usize; rows];
    for c in 1..=cols {
        if row_of[c] != 0 {
            col_of[row_of[c] - 1] = c - 1;
        }
    }
    col_of
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    /// Every injective map of rows to columns, the least total cost.
    fn brute_force(cost: &[f64], rows: usize, cols: usize) -> f64 {
        fn go(cost: &[f64], rows: usize, cols: usize, r: usize, used: &mut Vec<bool>) -> f64 {
            if r == rows {
                return 0.0;
            }
            let mut best = f64::INFINITY;
            for c in 0..cols {
                if !used[c] {
                    used[c] = true;
                    best = best.min(cost[r * cols + c] + go(cost, rows, cols, r + 1, used));
                    used[c] = false;
                }
            }
            best
        }
        go(cost, rows, cols, 0, &mut vec![false; cols])
    }

    #[test]
    fn a_known_three_by_three() {
        let cost = [4.0, 1.0, 3.0, 2.0, 0.0, 5.0, 3.0, 2.0, 2.0];
        assert_eq!(min_cost_assignment(&cost, 3, 3), vec![1, 0, 2]);
    }

    proptest! {
        #[test]
        fn optimal_and_injective(
            rows in 1usize..5,
            extra in 0usize..3,
            seed in prop::collection::vec(-20i32..20, 64),
        ) {
            let cols = rows + extra;
            let cost: Vec<f64> = (0..rows * cols).map(|i| f64::from(seed[i % 64]) * 0.5 + (i / 64) as f64).collect();
            let col_of = min_cost_assignment(&cost, rows, cols);
            let mut seen = vec![false; cols];
            for &c in &col_of {
                prop_assert!(!seen[c]);
                seen[c] = true;
            }
            let total: f64 = col_of.iter().enumerate().map(|(r, &c)| cost[r * cols + c]).sum();
            prop_assert!((total - brute_force(&cost, rows, cols)).abs() < 1e-9);
        }
    }
}
