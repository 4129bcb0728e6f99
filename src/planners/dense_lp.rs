//! A dense bounded dual simplex for the small linear programs of
//! `bnb-continuous` (paper eq. 10–13 as LPs in the stacked controls, at most
//! `3K ≤ 36` variables and a few dozen rows).
//!
//! The problem is `min cᵀx + Σ_j δ_j |x_j|` subject to `A x ≤ b` and
//! `lo ≤ x ≤ hi`, with finite bounds `lo_j ≤ 0 ≤ hi_j` (the control box) and
//! `δ_j ≥ 0` a tie-breaking L1 weight (0 for a plain LP). Each variable is
//! split as `x = p − q`, `p ∈ [0, hi]`, `q ∈ [0, −lo]`, and every row gets a
//! slack `s = b − A x ≥ 0`. The search starts from the slack basis with every
//! split part at the bound its cost prefers (so the start is dual feasible for
//! any cost: the box makes every reduced cost admissible at one of its bounds)
//! and runs the dual simplex on a dense Jordan (Tucker) tableau: the most
//! violated basic variable leaves at its violated bound, the entering column
//! comes from the dual ratio test. A tie-free cost (`δ > 0`) starts from
//! `x = 0` where the cost does not pull, so the tie-break picks the plan of
//! least L1 control effort.
//!
//! Soundness does not rest on the simplex's arithmetic: [`dual_bound`] turns
//! any row multipliers `y ≥ 0` into a lower bound of the LP by weak duality,
//! `cᵀx ≥ −yᵀb + Σ_j min_{x_j ∈ [lo_j, hi_j]} (c + Aᵀy)_j x_j`, evaluated
//! from the data; and [`certifies_infeasible`] checks a Farkas certificate
//! `yᵀb < min_box yᵀA x` from the data before a region is declared empty.

/// Outcome of [`solve`].
#[derive(Debug, Clone)]
pub enum DenseLp {
    /// An optimal vertex `x` (within the tolerances) and the row multipliers
    /// `y ≥ 0` of its basis.
    Optimal { x: Vec<f64>, y: Vec<f64> },
    /// The dual ratio test found no entering column: the multipliers `y ≥ 0`
    /// of the blocked row, a Farkas certificate to check with
    /// [`certifies_infeasible`].
    Infeasible { y: Vec<f64> },
    /// The pivot cap was reached or the data were not finite.
    Failed,
}

/// Feasibility tolerance of a basic variable (relative to `1 + |bound|`).
const PRIMAL_TOL: f64 = 1e-9;
/// Smallest pivot, relative to the largest entry of the leaving row.
const PIVOT_REL: f64 = 1e-9;
/// Smallest pivot in absolute terms.
const PIVOT_ABS: f64 = 1e-12;

/// Solves `min cᵀx + Σ δ_j|x_j|` over `A x ≤ b`, `lo ≤ x ≤ hi` (see the module
/// docs). `a` holds the `m = b.len()` rows of `n` coefficients each, row-major.
pub fn solve(a: &[f64], b: &[f64], lo: &[f64], hi: &[f64], c: &[f64], l1: &[f64]) -> DenseLp {
    let n = c.len();
    let m = b.len();
    let finite = |v: &[f64]| v.iter().all(|x| x.is_finite());
    if a.len() != m * n
        || lo.len() != n
        || hi.len() != n
        || l1.len() != n
        || !(finite(a) && finite(b) && finite(lo) && finite(hi) && finite(c) && finite(l1))
        || n == 0
        || (0..n).any(|j| lo[j] > 0.0 || hi[j] < 0.0 || l1[j] < 0.0)
    {
        return DenseLp::Failed;
    }
    let cols = 2 * n;
    // Variables: 2j = p_j, 2j + 1 = q_j, 2n + i = slack of row i.
    let var_hi = |v: usize| -> f64 {
        if v >= cols {
            f64::INFINITY
        } else if v.is_multiple_of(2) {
            hi[v / 2]
        } else {
            -lo[v / 2]
        }
    };
    // x_B[r] = t0[r] + Σ_c t[r·cols + c] · x_N[c];  f = f0 + Σ_c d[c] · x_N[c].
    let mut t = vec![0.0; m * cols];
    let mut t0 = b.to_vec();
    for i in 0..m {
        for j in 0..n {
            t[i * cols + 2 * j] = -a[i * n + j];
            t[i * cols + 2 * j + 1] = a[i * n + j];
        }
    }
    let mut d: Vec<f64> = (0..n).flat_map(|j| [c[j] + l1[j], -c[j] + l1[j]]).collect();
    let mut row_var: Vec<usize> = (cols..cols + m).collect();
    let mut col_var: Vec<usize> = (0..cols).collect();
    // A nonbasic structural part sits at its upper bound when its cost pulls there.
    let mut at_hi: Vec<bool> = d.iter().map(|&dc| dc < 0.0).collect();
    let mut beta = vec![0.0; m];
    // The nonbasic parts at their upper bound and those bounds, refilled per pivot.
    let mut vals: Vec<(usize, f64)> = Vec::with_capacity(cols);
    let cap = 20 * (m + cols) + 50;
    for _ in 0..cap {
        // Basic values from the nonbasic ones (every lower bound is 0).
        vals.clear();
        vals.extend(
            (0..cols)
                .filter(|&cc| at_hi[cc])
                .map(|cc| (cc, var_hi(col_var[cc]))),
        );
        for r in 0..m {
            let row = &t[r * cols..(r + 1) * cols];
            beta[r] = t0[r] + vals.iter().map(|&(cc, v)| row[cc] * v).sum::<f64>();
        }
        // The most violated basic variable leaves.
        let mut leave: Option<(usize, f64, f64)> = None;
        for r in 0..m {
            let h = var_hi(row_var[r]);
            let (viol, dir) = if beta[r] < -PRIMAL_TOL {
                (-beta[r], 1.0)
            } else if beta[r] > h + PRIMAL_TOL * (1.0 + h.abs()) {
                (beta[r] - h, -1.0)
            } else {
                continue;
            };
            if leave.is_none_or(|(_, v, _)| viol > v) {
                leave = Some((r, viol, dir));
            }
        }
        let Some((r, _, dir)) = leave else {
            return optimal(n, m, cols, &beta, &row_var, &col_var, &at_hi, &d, &var_hi);
        };
        let row = &t[r * cols..(r + 1) * cols];
        let big = row.iter().fold(0.0f64, |acc, x| acc.max(x.abs()));
        let ptol = PIVOT_ABS.max(PIVOT_REL * big);
        let mut enter: Option<(usize, f64, f64)> = None;
        for (cc, &tv) in row.iter().enumerate() {
            let s = dir * tv;
            let eligible = if at_hi[cc] { s < -ptol } else { s > ptol };
            if !eligible || (at_hi[cc] && !var_hi(col_var[cc]).is_finite()) {
                continue;
            }
            let ratio = d[cc].abs() / tv.abs();
            let better = match enter {
                None => true,
                Some((_, best, piv)) => {
                    ratio < best * (1.0 - 1e-12) - 1e-300
                        || (ratio <= best * (1.0 + 1e-12) + 1e-300 && tv.abs() > piv)
                }
            };
            if better {
                enter = Some((cc, ratio, tv.abs()));
            }
        }
        let Some((s, _, _)) = enter else {
            // Row r: x_B = t0 + Σ t·x_N cannot reach its bound within the box.
            let mut y = vec![0.0; m];
            if row_var[r] >= cols {
                y[row_var[r] - cols] = dir;
            }
            for (cc, &tv) in row.iter().enumerate() {
                if col_var[cc] >= cols {
                    y[col_var[cc] - cols] = -dir * tv;
                }
            }
            y.iter_mut().for_each(|v| *v = v.max(0.0));
            return DenseLp::Infeasible { y };
        };
        // Jordan exchange of basic r and nonbasic s.
        let p = t[r * cols + s];
        t0[r] = -t0[r] / p;
        for (cc, v) in t[r * cols..(r + 1) * cols].iter_mut().enumerate() {
            *v = if cc == s { 1.0 / p } else { -*v / p };
        }
        let (head, tail) = t.split_at_mut(r * cols);
        let (prow, rest) = tail.split_at_mut(cols);
        for (i, row_i) in head
            .chunks_mut(cols)
            .chain(rest.chunks_mut(cols))
            .enumerate()
        {
            let ii = if i < r { i } else { i + 1 };
            let f = row_i[s];
            if f == 0.0 {
                continue;
            }
            t0[ii] += f * t0[r];
            for (cc, (v, pv)) in row_i.iter_mut().zip(prow.iter()).enumerate() {
                *v = if cc == s { f * pv } else { *v + f * pv };
            }
        }
        let ds = d[s];
        for (cc, (v, pv)) in d.iter_mut().zip(prow.iter()).enumerate() {
            *v = if cc == s { ds * pv } else { *v + ds * pv };
        }
        std::mem::swap(&mut row_var[r], &mut col_var[s]);
        // The leaving variable becomes nonbasic at the bound it violated.
        at_hi[s] = dir < 0.0;
    }
    DenseLp::Failed
}

/// The optimal vertex and multipliers of the final tableau.
#[allow(clippy::too_many_arguments)]
fn optimal(
    n: usize,
    m: usize,
    cols: usize,
    beta: &[f64],
    row_var: &[usize],
    col_var: &[usize],
    at_hi: &[bool],
    d: &[f64],
    var_hi: &dyn Fn(usize) -> f64,
) -> DenseLp {
    let mut parts = vec![0.0; cols];
    let mut y = vec![0.0; m];
    for (r, &v) in row_var.iter().enumerate() {
        if v < cols {
            parts[v] = beta[r].clamp(0.0, var_hi(v));
        }
    }
    for (cc, &v) in col_var.iter().enumerate() {
        if v < cols {
            parts[v] = if at_hi[cc] { var_hi(v) } else { 0.0 };
        } else {
            y[v - cols] = d[cc].max(0.0);
        }
    }
    let x = (0..n).map(|j| parts[2 * j] - parts[2 * j + 1]).collect();
    DenseLp::Optimal { x, y }
}

/// `min_{lo ≤ x ≤ hi} gᵀx` for `g = c + Aᵀy` and the constant `−yᵀb`: a lower
/// bound of `min cᵀx` over `A x ≤ b`, `lo ≤ x ≤ hi` for every `y ≥ 0` (weak
/// duality; negative entries of `y` are read as 0).
pub fn dual_bound(a: &[f64], b: &[f64], lo: &[f64], hi: &[f64], c: &[f64], y: &[f64]) -> f64 {
    let n = c.len();
    let mut g = c.to_vec();
    let mut value = 0.0;
    for (i, (&yi, &bi)) in y.iter().zip(b).enumerate() {
        let yi = yi.max(0.0);
        if yi == 0.0 {
            continue;
        }
        value -= yi * bi;
        for (gj, aij) in g.iter_mut().zip(&a[i * n..(i + 1) * n]) {
            *gj += yi * aij;
        }
    }
    for ((gj, l), h) in g.iter().zip(lo).zip(hi) {
        value += if *gj >= 0.0 { gj * l } else { gj * h };
    }
    value
}

/// Whether `y ≥ 0` proves `A x ≤ b`, `lo ≤ x ≤ hi` empty: every `x` of the box
/// has `yᵀA x > yᵀb`, with a margin of `1e-9·(1 + Σ|y_i b_i|)`.
pub fn certifies_infeasible(a: &[f64], b: &[f64], lo: &[f64], hi: &[f64], y: &[f64]) -> bool {
    let n = lo.len();
    let zero = vec![0.0; n];
    // min_box yᵀA x − yᵀb, i.e. dual_bound with c = 0.
    let gap = dual_bound(a, b, lo, hi, &zero, y);
    let scale: f64 = y
        .iter()
        .zip(b)
        .map(|(&yi, &bi)| (yi.max(0.0) * bi).abs())
        .sum();
    y.iter().any(|&v| v > 0.0) && gap > 1e-9 * (1.0 + scale)
}

#[cfg(test)]
mod tests {
    use super::*;
    use clarabel::algebra::CscMatrix;
    use clarabel::solver::{
        DefaultSettings, DefaultSolver, IPSolver, NonnegativeConeT, SolverStatus,
    };
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    /// clarabel's answer to the same LP (bounds as rows): the oracle.
    fn clarabel_lp(a: &[f64], b: &[f64], lo: &[f64], hi: &[f64], c: &[f64]) -> Option<f64> {
        let n = c.len();
        let m = b.len();
        let mut rows: Vec<(Vec<f64>, f64)> = (0..m)
            .map(|i| (a[i * n..(i + 1) * n].to_vec(), b[i]))
            .collect();
        for j in 0..n {
            let mut e = vec![0.0; n];
            e[j] = 1.0;
            rows.push((e.clone(), hi[j]));
            e[j] = -1.0;
            rows.push((e, -lo[j]));
        }
        let mm = rows.len();
        let mut colptr = vec![0];
        let mut rowval = Vec::new();
        let mut nzval = Vec::new();
        for j in 0..n {
            for (i, (g, _)) in rows.iter().enumerate() {
                if g[j] != 0.0 {
                    rowval.push(i);
                    nzval.push(g[j]);
                }
            }
            colptr.push(rowval.len());
        }
        let am = CscMatrix::new(mm, n, colptr, rowval, nzval);
        let h: Vec<f64> = rows.iter().map(|r| r.1).collect();
        let p = CscMatrix::zeros((n, n));
        let settings = DefaultSettings {
            verbose: false,
            ..DefaultSettings::default()
        };
        let mut sv = DefaultSolver::new(&p, c, &am, &h, &[NonnegativeConeT(mm)], settings).unwrap();
        sv.solve();
        match sv.solution.status {
            SolverStatus::Solved => Some(sv.solution.obj_val),
            SolverStatus::PrimalInfeasible => None,
            s => panic!("clarabel: {s:?}"),
        }
    }

    /// `min cᵀx` over `a x ≤ b`, `lo ≤ x ≤ hi`.
    struct TestLp {
        a: Vec<f64>,
        b: Vec<f64>,
        lo: Vec<f64>,
        hi: Vec<f64>,
        c: Vec<f64>,
    }

    fn random_lp(rng: &mut ChaCha8Rng) -> TestLp {
        let n = rng.random_range(1..=12);
        let m = rng.random_range(0..=30);
        let a: Vec<f64> = (0..m * n)
            .map(|_| {
                if rng.random_bool(0.3) {
                    0.0
                } else {
                    rng.random_range(-2.0..2.0)
                }
            })
            .collect();
        let b: Vec<f64> = (0..m).map(|_| rng.random_range(-3.0..6.0)).collect();
        let lo: Vec<f64> = (0..n).map(|_| -rng.random_range(0.0..3.0)).collect();
        let hi: Vec<f64> = (0..n).map(|_| rng.random_range(0.0..3.0)).collect();
        let c: Vec<f64> = (0..n)
            .map(|_| {
                if rng.random_bool(0.25) {
                    0.0
                } else {
                    rng.random_range(-1.0..1.0)
                }
            })
            .collect();
        TestLp { a, b, lo, hi, c }
    }

    #[test]
    fn agrees_with_clarabel_on_random_lps_and_its_certificates_hold() {
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        let (mut solved, mut empty) = (0, 0);
        for case in 0..400 {
            let TestLp { a, b, lo, hi, c } = random_lp(&mut rng);
            let (n, m) = (c.len(), b.len());
            let zero = vec![0.0; n];
            let oracle = clarabel_lp(&a, &b, &lo, &hi, &c);
            match solve(&a, &b, &lo, &hi, &c, &zero) {
                DenseLp::Optimal { x, y } => {
                    let opt = oracle.unwrap_or_else(|| panic!("case {case}: clarabel infeasible"));
                    let val: f64 = c.iter().zip(&x).map(|(ci, xi)| ci * xi).sum();
                    assert!((val - opt).abs() <= 1e-6 * (1.0 + opt.abs()), "case {case}");
                    for i in 0..m {
                        let lhs: f64 = (0..n).map(|j| a[i * n + j] * x[j]).sum();
                        assert!(
                            lhs <= b[i] + 1e-8 * (1.0 + b[i].abs()),
                            "case {case} row {i}"
                        );
                    }
                    for j in 0..n {
                        assert!(x[j] >= lo[j] && x[j] <= hi[j]);
                    }
                    let lb = dual_bound(&a, &b, &lo, &hi, &c, &y);
                    assert!(lb <= val + 1e-12 * (1.0 + val.abs()), "case {case}");
                    assert!(
                        lb >= opt - 1e-7 * (1.0 + opt.abs()),
                        "case {case}: weak bound"
                    );
                    solved += 1;
                }
                DenseLp::Infeasible { y } => {
                    assert!(oracle.is_none(), "case {case}: clarabel found {oracle:?}");
                    assert!(certifies_infeasible(&a, &b, &lo, &hi, &y), "case {case}");
                    empty += 1;
                }
                DenseLp::Failed => panic!("case {case}: failed"),
            }
        }
        assert!(solved > 100 && empty > 20, "{solved} solved, {empty} empty");
    }

    #[test]
    fn the_l1_tie_break_picks_the_least_effort_optimum() {
        // min x0 over x1 ≥ 0.5, x0 ≥ −1 (box [−2, 2]²): every x1 ∈ [0.5, 2]
        // is optimal with x0 = −1, and the L1 weight picks x1 = 0.5.
        let a = [0.0, -1.0, -1.0, 0.0];
        let b = [-0.5, 1.0];
        let lo = [-2.0, -2.0];
        let hi = [2.0, 2.0];
        let DenseLp::Optimal { x, .. } = solve(&a, &b, &lo, &hi, &[1.0, 0.0], &[1e-9, 1e-9]) else {
            panic!("not solved");
        };
        assert!(
            (x[0] + 1.0).abs() < 1e-12 && (x[1] - 0.5).abs() < 1e-12,
            "{x:?}"
        );
    }

    #[test]
    fn a_weak_or_wrong_certificate_is_not_accepted() {
        // x ≤ 1 within [−2, 2] is feasible: no multiplier proves it empty.
        let (a, b, lo, hi) = ([1.0], [1.0], [-2.0], [2.0]);
        for y in [0.0, 0.5, 3.0] {
            assert!(!certifies_infeasible(&a, &b, &lo, &hi, &[y]));
        }
        // x ≤ −3 within [−2, 2] is empty: y = 1 proves it.
        assert!(certifies_infeasible(&a, &[-3.0], &lo, &hi, &[1.0]));
        // Any y ≥ 0 bounds min x over x ≤ 1 from below (the optimum is −2).
        for y in [0.0, 0.5, 3.0] {
            assert!(dual_bound(&a, &b, &lo, &hi, &[1.0], &[y]) <= -2.0);
        }
    }
}
