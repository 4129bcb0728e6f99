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
//! 1. the pairs closer than c are found with a grid hash of cell size c (each
//!    estimate looks at the 3 × 3 cells around its own), about O(|X| + |Y|)
//!    when the points are spread out;
//! 2. components are formed by union–find;
//! 3. each component with a single estimate or a single truth is solved by a
//!    minimum over its pairs; a larger one by an exact minimum-cost assignment
//!    (shortest augmenting paths with potentials, the Hungarian method in the
//!    Jonker–Volgenant form) on the costs `min(d^p − c^p, 0)` (the saving of
//!    pairing over leaving both unassigned; a pair at zero saving is the same
//!    as no pair), O(r² · s) for r ≤ s nodes on the two sides. A dense crowd
//!    (every point within c of a neighbour) is one large component and pays
//!    this cubic cost.
//!
//! Points with a non-finite coordinate are never assigned (they count as a
//! missed or false target).

use std::collections::HashMap;

/// α of GOSPA: fixed at 2, the value for which the metric splits into a
/// localisation term and `c^p / 2` per missed or false target.
pub const ALPHA: f64 = 2.0;

/// GOSPA with α = 2 between `estimates` and `truths` (either may be empty,
/// cardinalities may differ), cut-off `c` (m) and order `p`.
///
/// # Panics
/// Unless `c` is positive and finite and `p` is finite and at least 1.
pub fn gospa(estimates: &[[f64; 2]], truths: &[[f64; 2]], c: f64, p: f64) -> f64 {
    assert!(
        c > 0.0 && c.is_finite(),
        "GOSPA cut-off c = {c} must be positive and finite"
    );
    assert!(
        p >= 1.0 && p.is_finite(),
        "GOSPA order p = {p} must be finite and >= 1"
    );
    let (m, n) = (estimates.len(), truths.len());
    let cp = c.powf(p);
    let pairs = close_pairs(estimates, truths, c);

    // Union–find over estimates 0..m and truths m..m+n.
    let mut parent: Vec<usize> = (0..m + n).collect();
    for &(i, j, _) in &pairs {
        let (a, b) = (find(&mut parent, i), find(&mut parent, m + j));
        if a != b {
            parent[a.max(b)] = a.min(b);
        }
    }
    // Pairs by component root, in the order found.
    let mut by_root: HashMap<usize, Vec<usize>> = HashMap::new();
    let mut roots: Vec<usize> = Vec::new();
    for (k, &(i, _, _)) in pairs.iter().enumerate() {
        let r = find(&mut parent, i);
        by_root
            .entry(r)
            .or_insert_with(|| {
                roots.push(r);
                Vec::new()
            })
            .push(k);
    }

    let mut localisation = 0.0;
    let mut assigned = 0usize;
    for r in roots {
        let (cost, count) = solve_component(&pairs, &by_root[&r], p, cp);
        localisation += cost;
        assigned += count;
    }
    let unassigned = (m + n - 2 * assigned) as f64;
    (localisation + cp / ALPHA * unassigned).powf(1.0 / p)
}

/// Root of `x`, halving the path on the way.
fn find(parent: &mut [usize], mut x: usize) -> usize {
    while parent[x] != x {
        parent[x] = parent[parent[x]];
        x = parent[x];
    }
    x
}

/// Every (estimate, truth, distance) with distance < c, by estimate index.
fn close_pairs(estimates: &[[f64; 2]], truths: &[[f64; 2]], c: f64) -> Vec<(usize, usize, f64)> {
    let finite = |q: &[f64; 2]| q[0].is_finite() && q[1].is_finite();
    // Saturating casts keep huge coordinates in the edge cells; the distance
    // test below decides.
    let cell = |q: &[f64; 2]| ((q[0] / c).floor() as i64, (q[1] / c).floor() as i64);
    let mut grid: HashMap<(i64, i64), Vec<usize>> = HashMap::new();
    for (j, y) in truths.iter().enumerate().filter(|(_, y)| finite(y)) {
        grid.entry(cell(y)).or_default().push(j);
    }
    let mut pairs = Vec::new();
    for (i, x) in estimates.iter().enumerate().filter(|(_, x)| finite(x)) {
        let (cx, cy) = cell(x);
        for dx in -1i64..=1 {
            for dy in -1i64..=1 {
                let key = (cx.saturating_add(dx), cy.saturating_add(dy));
                // Saturation can map two offsets to one cell: visit it once.
                if (dx != 0 && key.0 == cx) || (dy != 0 && key.1 == cy) {
                    continue;
                }
                if let Some(list) = grid.get(&key) {
                    for &j in list {
                        let y = &truths[j];
                        let d = (x[0] - y[0]).hypot(x[1] - y[1]);
                        if d < c {
                            pairs.push((i, j, d));
                        }
                    }
                }
            }
        }
    }
    pairs
}

/// The optimal assignment within one component, given by the indices of its
/// pairs: (Σ d^p over the pairs assigned, number of pairs assigned).
fn solve_component(
    pairs: &[(usize, usize, f64)],
    members: &[usize],
    p: f64,
    cp: f64,
) -> (f64, usize) {
    if members.len() == 1 {
        return (pairs[members[0]].2.powf(p), 1);
    }
    // Local indices of the component's estimates and truths.
    let mut rows: Vec<usize> = members.iter().map(|&k| pairs[k].0).collect();
    let mut cols: Vec<usize> = members.iter().map(|&k| pairs[k].1).collect();
    rows.sort_unstable();
    rows.dedup();
    cols.sort_unstable();
    cols.dedup();
    if rows.len() == 1 || cols.len() == 1 {
        // A star: the single node takes its closest neighbour.
        let d = members
            .iter()
            .map(|&k| pairs[k].2)
            .fold(f64::INFINITY, f64::min);
        return (d.powf(p), 1);
    }
    // Rows on the smaller side.
    let transpose = rows.len() > cols.len();
    let (nr, nc) = if transpose {
        (cols.len(), rows.len())
    } else {
        (rows.len(), cols.len())
    };
    let mut saving = vec![0.0; nr * nc];
    let mut dist = vec![f64::NAN; nr * nc];
    for &k in members {
        let (i, j, d) = pairs[k];
        let a = rows.binary_search(&i).unwrap_or_default();
        let b = cols.binary_search(&j).unwrap_or_default();
        let (r, s) = if transpose { (b, a) } else { (a, b) };
        saving[r * nc + s] = (d.powf(p) - cp).min(0.0);
        dist[r * nc + s] = d;
    }
    let col_of = min_cost_assignment(&saving, nr, nc);
    let mut cost = 0.0;
    let mut count = 0;
    for (r, &s) in col_of.iter().enumerate() {
        let d = dist[r * nc + s];
        // A row on a non-pair (NaN) or a zero-saving pair is left unassigned:
        // the same cost either way.
        if d.is_finite() && saving[r * nc + s] < 0.0 {
            cost += d.powf(p);
            count += 1;
        }
    }
    (cost, count)
}

/// Minimum-cost assignment of each of `rows` rows to a distinct one of `cols`
/// columns (`rows ≤ cols`), row-major finite `cost`: shortest augmenting paths
/// with row and column potentials, one row added at a time. Returns the column
/// of each row.
fn min_cost_assignment(cost: &[f64], rows: usize, cols: usize) -> Vec<usize> {
    debug_assert!(rows <= cols && cost.len() == rows * cols);
    // 1-based internally: column 0 and row 0 are the virtual start of each search.
    let mut u = vec![0.0; rows + 1];
    let mut v = vec![0.0; cols + 1];
    let mut row_of = vec![0usize; cols + 1];
    let mut way = vec![0usize; cols + 1];
    let mut min_slack = vec![f64::INFINITY; cols + 1];
    let mut used = vec![false; cols + 1];
    for i in 1..=rows {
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
    let mut col_of = vec![0usize; rows];
    for j in 1..=cols {
        if row_of[j] != 0 {
            col_of[row_of[j] - 1] = j - 1;
        }
    }
    col_of
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    const C: f64 = 10.0;
    const P: f64 = 2.0;

    fn close(a: f64, b: f64) -> bool {
        (a - b).abs() <= 1e-9 * (1.0 + b.abs())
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
        assert_eq!(gospa(&[], &[], C, P), 0.0);
    }

    #[test]
    fn identical_sets_are_at_distance_zero() {
        let a = [[1.0, 2.0], [3.0, -4.0], [3.5, -4.0]];
        assert_eq!(gospa(&a, &a, C, P), 0.0);
    }

    #[test]
    fn a_missed_or_false_target_costs_half_c_to_the_p() {
        let one = (C.powf(P) / 2.0).powf(1.0 / P);
        assert!(close(one, 50f64.sqrt()));
        assert!(close(gospa(&[], &[[1.0, 1.0]], C, P), one));
        assert!(close(gospa(&[[1.0, 1.0]], &[], C, P), one));
        // Three missed: sqrt(3 · 50).
        let t = [[0.0, 0.0], [100.0, 0.0], [0.0, 100.0]];
        assert!(close(gospa(&[], &t, C, P), 150f64.sqrt()));
    }

    #[test]
    fn one_pair_is_its_distance() {
        assert!(close(gospa(&[[0.0, 0.0]], &[[3.0, 4.0]], C, P), 5.0));
        assert!(close(gospa(&[[0.0, 0.0]], &[[3.0, 4.0]], C, 1.0), 5.0));
        // p = 1, c = 4: capped at c, the same as a miss and a false target.
        assert!(close(gospa(&[[0.0, 0.0]], &[[3.0, 4.0]], 4.0, 1.0), 4.0));
    }

    #[test]
    fn the_optimal_assignment_beats_index_order_and_greedy() {
        // On a line: x = 0, 3 and y = 5, 2. Index order (0–5, 3–2) and the
        // closest pair first (3–2, then 0–5) both cost 25 + 1 = 26; the
        // optimum pairs 0–2 and 3–5 for 4 + 4 = 8.
        let x = [[0.0, 0.0], [3.0, 0.0]];
        let y = [[5.0, 0.0], [2.0, 0.0]];
        assert!(close(gospa(&x, &y, C, P), 8f64.sqrt()));
        // A swapped pair: each estimate sits 0.5 m from the other's truth.
        let x = [[0.0, 0.0], [5.0, 0.0]];
        let y = [[5.5, 0.0], [0.5, 0.0]];
        assert!(close(gospa(&x, &y, C, P), 0.5f64.sqrt()));
    }

    #[test]
    fn far_pairs_cost_a_miss_and_a_false_target() {
        // 100 m apart: 50 + 50.
        assert!(close(gospa(&[[0.0, 0.0]], &[[100.0, 0.0]], C, P), 10.0));
        // Exactly c apart: d_c^p = c^p, the same.
        assert!(close(gospa(&[[0.0, 0.0]], &[[10.0, 0.0]], C, P), 10.0));
        // Two far groups add up: 5² + (50 + 50).
        let x = [[0.0, 0.0], [500.0, 500.0]];
        let y = [[3.0, 4.0], [-500.0, 500.0]];
        assert!(close(gospa(&x, &y, C, P), 125f64.sqrt()));
    }

    #[test]
    fn unequal_cardinalities() {
        // (0,0)–(0,1) at 1 m is the best pair (not (3,4)–(0,1) at 4.24 m);
        // the other two estimates are false: 1 + 2 · 50.
        let x = [[0.0, 0.0], [50.0, 50.0], [3.0, 4.0]];
        let y = [[0.0, 1.0]];
        assert!(close(gospa(&x, &y, C, P), 101f64.sqrt()));
        assert!(close(gospa(&y, &x, C, P), 101f64.sqrt()));
        // Two estimates compete for one truth in a larger component:
        // x0–y0 (1), x1–y1 (1), x2 false (50), y2 missed (50).
        let x = [[0.0, 0.0], [6.0, 0.0], [7.0, 0.0]];
        let y = [[1.0, 0.0], [5.0, 0.0], [40.0, 0.0]];
        assert!(close(gospa(&x, &y, C, P), 102f64.sqrt()));
    }

    #[test]
    fn non_finite_points_are_never_assigned() {
        let x = [[f64::NAN, 0.0], [1.0, 0.0], [f64::INFINITY, 0.0]];
        let y = [[1.0, 0.0], [f64::INFINITY, 0.0]];
        // (1,0) pairs at 0; three unassigned: 150.
        assert!(close(gospa(&x, &y, C, P), 150f64.sqrt()));
    }

    #[test]
    fn many_targets_spread_out_and_crowded() {
        // 1000 targets 20 m apart (singleton components), each estimate 0.1 m
        // off: sqrt(1000 · 0.01).
        let y: Vec<[f64; 2]> = (0..1000)
            .map(|k| [20.0 * (k % 40) as f64, 20.0 * (k / 40) as f64])
            .collect();
        let x: Vec<[f64; 2]> = y.iter().map(|q| [q[0] + 0.1, q[1]]).collect();
        assert!(close(gospa(&x, &y, C, P), 10f64.sqrt()));
        // 100 targets 3 m apart (one component of 200 nodes): each estimate's
        // own truth is its nearest, so the identity is optimal: sqrt(100 · 0.01).
        let y: Vec<[f64; 2]> = (0..100)
            .map(|k| [3.0 * (k % 10) as f64, 3.0 * (k / 10) as f64])
            .collect();
        let x: Vec<[f64; 2]> = y.iter().rev().map(|q| [q[0], q[1] - 0.1]).collect();
        assert!(close(gospa(&x, &y, C, P), 1.0));
    }

    #[test]
    fn huge_coordinates_do_not_overflow_the_grid() {
        let x = [[1e300, -1e300], [f64::MAX, f64::MAX]];
        let y = [[1e300, -1e300], [f64::MAX, f64::MAX]];
        assert_eq!(gospa(&x, &y, C, P), 0.0);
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
            prop_assert!(close(g, b), "gospa {g} vs brute force {b}");
            // A metric: symmetric.
            prop_assert!(close(gospa(&y, &x, C, p), b));
        }

        #[test]
        fn crowded_sets_equal_brute_force(x in points(6), y in points(6)) {
            // The same points squeezed into a 4 m box: one component, many ties broken by cost.
            let s = |v: &[[f64; 2]]| v.iter().map(|q| [q[0] / 10.0, q[1] / 10.0]).collect::<Vec<_>>();
            let (x, y) = (s(&x), s(&y));
            prop_assert!(close(gospa(&x, &y, C, P), brute_force(&x, &y, C, P)));
        }
    }
}
