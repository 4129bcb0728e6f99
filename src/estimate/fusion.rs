//! Covariance intersection of any number of estimates (paper eq. 7, MODEL.md §5).
//!
//! `P⁻¹ = Σ ω_i P_i⁻¹`, `x̂ = P Σ ω_i P_i⁻¹ x̂_i`, with ω on the simplex
//! minimising `tr(P)`. `f(ω) = tr((Σ ω_i I_i)⁻¹)` is convex in ω, with
//! gradient `∂f/∂ω_i = −tr(P I_i P)`:
//!
//! - *two inputs*: safeguarded Newton (bisection when a step leaves the
//!   bracket) on the root of `f′(t)` along `ω = (1 − t, t)`; when both inputs
//!   are separable per axis (no entry couples `(x, v_x)` with `(y, v_y)`, the
//!   case of every filter here), `f(t)` is a sum of two rational functions
//!   `tr M(t) / det M(t)` of the 2 × 2 blocks `M(t)`, evaluated in closed form,
//!   without any inverse;
//! - otherwise (coupled axes, or three inputs and more): a golden-section
//!   search on the segment (60 steps, each a 4 × 4 Cholesky inverse), or
//!   Frank–Wolfe with that exact line search (at most 40 steps) on the simplex.
//!
//! Both never return weights worse than the best single input, so the
//! result's trace never exceeds the smallest input trace. Identical inputs are
//! merged first (their weights would only add), which makes the common case
//! of agents that saw nothing this step free. Every operation is in a fixed
//! order, so the weights are deterministic.

use nalgebra::{Matrix2, Matrix4, Vector4};

use super::kalman::Estimate;

/// Newton iterations of the two-input search at most (it stops when a step
/// moves `t` by less than a few ulps, usually after 4–6).
const NEWTON_ITERS: usize = 64;
const GOLDEN_ITERS: usize = 60;
const FRANK_WOLFE_ITERS: usize = 40;

/// The per-axis index pairs `(x, v_x)` and `(y, v_y)` of the state.
const AXES: [[usize; 2]; 2] = [[0, 2], [1, 3]];

/// Whether no entry of `m` couples the `(x, v_x)` block with the `(y, v_y)` block.
fn separable(m: &Matrix4<f64>) -> bool {
    AXES[0].iter().all(|&r| {
        AXES[1]
            .iter()
            .all(|&c| m[(r, c)] == 0.0 && m[(c, r)] == 0.0)
    })
}

/// The 2 × 2 block of `m` on axis `a`.
fn block(m: &Matrix4<f64>, a: usize) -> Matrix2<f64> {
    let [i, j] = AXES[a];
    Matrix2::new(m[(i, i)], m[(i, j)], m[(j, i)], m[(j, j)])
}

/// The inverse of an SPD matrix: per axis in closed form when `m` is
/// separable (symmetric, exact zeros kept), by Cholesky otherwise.
fn spd_inverse(m: &Matrix4<f64>) -> Option<Matrix4<f64>> {
    if !separable(m) {
        return Some(m.cholesky()?.inverse());
    }
    let mut out = Matrix4::zeros();
    for (a, [i, j]) in AXES.iter().copied().enumerate() {
        let b = block(m, a);
        let off = 0.5 * (b[(0, 1)] + b[(1, 0)]);
        let det = b[(0, 0)] * b[(1, 1)] - off * off;
        if !(b[(0, 0)] > 0.0 && det > 0.0 && det.is_finite()) {
            return None;
        }
        out[(i, i)] = b[(1, 1)] / det;
        out[(j, j)] = b[(0, 0)] / det;
        out[(i, j)] = -off / det;
        out[(j, i)] = -off / det;
    }
    Some(out)
}

/// An estimate's information matrix and vector `(P⁻¹, P⁻¹ x̂)`.
fn info(e: &Estimate) -> Option<(Matrix4<f64>, Vector4<f64>)> {
    let inv = spd_inverse(&e.cov)?;
    let v = inv * e.mean;
    Some((inv, v))
}

/// `f(t) = tr((I₀ + t (I₁ − I₀))⁻¹)` of two separable information matrices,
/// with `f′` and `f″`, in closed form per axis: `tr M / det M` of the 2 × 2
/// blocks `M(t) = A + t B`.
struct SeparablePencil {
    a: [[f64; 3]; 2],
    b: [[f64; 3]; 2],
}

impl SeparablePencil {
    fn new(i0: &Matrix4<f64>, i1: &Matrix4<f64>) -> SeparablePencil {
        let sym = |m: &Matrix4<f64>, ax: usize| {
            let [i, j] = AXES[ax];
            [m[(i, i)], 0.5 * (m[(i, j)] + m[(j, i)]), m[(j, j)]]
        };
        let mut a = [[0.0; 3]; 2];
        let mut b = [[0.0; 3]; 2];
        for ax in 0..2 {
            a[ax] = sym(i0, ax);
            let s1 = sym(i1, ax);
            for e in 0..3 {
                b[ax][e] = s1[e] - a[ax][e];
            }
        }
        SeparablePencil { a, b }
    }

    /// `(f, f′, f″)` at `t` (`f = ∞` where `M(t)` is not positive definite).
    fn eval(&self, t: f64) -> (f64, f64, f64) {
        let (mut f, mut f1, mut f2) = (0.0, 0.0, 0.0);
        for ax in 0..2 {
            let (a, b) = (self.a[ax], self.b[ax]);
            let m = [a[0] + t * b[0], a[1] + t * b[1], a[2] + t * b[2]];
            let n = m[0] + m[2];
            let n1 = b[0] + b[2];
            let d = m[0] * m[2] - m[1] * m[1];
            if !(m[0] > 0.0 && d > 0.0) {
                return (f64::INFINITY, f64::NAN, f64::NAN);
            }
            let d1 = m[0] * b[2] + b[0] * m[2] - 2.0 * m[1] * b[1];
            let d2 = 2.0 * (b[0] * b[2] - b[1] * b[1]);
            // f = n/d; u = n′d − n d′ (f′ = u/d²); u′ = −n d″ (n″ = 0, the n′d′ terms cancel).
            let u = n1 * d - n * d1;
            let u1 = -n * d2;
            f += n / d;
            f1 += u / (d * d);
            f2 += (u1 * d - 2.0 * u * d1) / (d * d * d);
        }
        (f, f1, f2)
    }
}

/// Minimises a convex `f` on [0, 1] given `(f, f′, f″)`: the root of `f′` by
/// Newton's method kept inside the sign bracket (bisection otherwise), then
/// the best of it and the endpoints (ties to the endpoints, 0 first). Returns `t`.
fn newton_segment(eval: impl Fn(f64) -> (f64, f64, f64)) -> f64 {
    let (f0, g0, _) = eval(0.0);
    let (f1, g1, _) = eval(1.0);
    let mut best = (0.0, f0);
    if f1 < f0 || f0.is_nan() {
        best = (1.0, f1);
    }
    if g0 < 0.0 && g1 > 0.0 {
        let (mut lo, mut hi) = (0.0f64, 1.0f64);
        // The root of the secant of f′: a first guess inside the bracket.
        let mut t = (g0 / (g0 - g1)).clamp(0.0, 1.0);
        for _ in 0..NEWTON_ITERS {
            let (_, g, h) = eval(t);
            if g == 0.0 || g.is_nan() {
                break;
            }
            if g < 0.0 {
                lo = t;
            } else {
                hi = t;
            }
            let mut next = t - g / h;
            if !(next > lo && next < hi) {
                next = 0.5 * (lo + hi);
            }
            let moved = (next - t).abs();
            t = next;
            if moved <= 4.0 * f64::EPSILON || hi - lo <= 4.0 * f64::EPSILON {
                break;
            }
        }
        let (ft, _, _) = eval(t);
        if ft < best.1 {
            best = (t, ft);
        }
    }
    best.0
}

fn fused_trace(infos: &[(Matrix4<f64>, Vector4<f64>)], w: &[f64]) -> f64 {
    let mut m = Matrix4::zeros();
    for (i, (inf, _)) in infos.iter().enumerate() {
        m += inf * w[i];
    }
    match m.cholesky() {
        Some(c) => c.inverse().trace(),
        None => f64::INFINITY,
    }
}

/// Minimises a convex function on [0, 1] by golden section; returns (t, f(t)),
/// never worse than the endpoints.
fn golden(f: impl Fn(f64) -> f64) -> (f64, f64) {
    let g = (5f64.sqrt() - 1.0) / 2.0;
    let (mut a, mut b) = (0.0, 1.0);
    let mut c = b - g * (b - a);
    let mut d = a + g * (b - a);
    let (mut fc, mut fd) = (f(c), f(d));
    for _ in 0..GOLDEN_ITERS {
        if fc < fd {
            b = d;
            d = c;
            fd = fc;
            c = b - g * (b - a);
            fc = f(c);
        } else {
            a = c;
            c = d;
            fc = fd;
            d = a + g * (b - a);
            fd = f(d);
        }
    }
    let mut best = if fc < fd { (c, fc) } else { (d, fd) };
    for t in [0.0, 1.0] {
        let ft = f(t);
        if ft <= best.1 {
            best = (t, ft);
        }
    }
    best
}

/// Frank–Wolfe with a golden-section line search on the simplex, from vertex `start`.
fn frank_wolfe(infos: &[(Matrix4<f64>, Vector4<f64>)], start: usize) -> Vec<f64> {
    let n = infos.len();
    let mut w = vec![0.0; n];
    w[start] = 1.0;
    let mut current = fused_trace(infos, &w);
    let mut trial = vec![0.0; n];
    for _ in 0..FRANK_WOLFE_ITERS {
        // Gradient ∂tr(P)/∂ω_i = −tr(P I_i P).
        let mut m = Matrix4::zeros();
        for (i, (inf, _)) in infos.iter().enumerate() {
            m += inf * w[i];
        }
        let p = match m.cholesky() {
            Some(c) => c.inverse(),
            None => break,
        };
        let grads: Vec<f64> = infos
            .iter()
            .map(|(inf, _)| -(p * inf * p).trace())
            .collect();
        let vertex = (0..n)
            .min_by(|&a, &b| grads[a].total_cmp(&grads[b]))
            .unwrap_or(0);
        let gap: f64 = (0..n)
            .map(|i| grads[i] * (w[i] - if i == vertex { 1.0 } else { 0.0 }))
            .sum();
        if gap <= 1e-12 * current.max(1e-300) {
            break;
        }
        let (t, ft) = golden(|t| {
            let mut trial_w = w.clone();
            for (i, x) in trial_w.iter_mut().enumerate() {
                *x = (1.0 - t) * *x + if i == vertex { t } else { 0.0 };
            }
            fused_trace(infos, &trial_w)
        });
        if ft >= current {
            break;
        }
        for (i, x) in trial.iter_mut().enumerate() {
            *x = (1.0 - t) * w[i] + if i == vertex { t } else { 0.0 };
        }
        std::mem::swap(&mut w, &mut trial);
        current = ft;
    }
    w
}

/// The CI weights for `estimates` (same order), on the simplex.
pub fn ci_weights(estimates: &[Estimate]) -> Vec<f64> {
    let n = estimates.len();
    match estimates.iter().map(info).collect::<Option<Vec<_>>>() {
        Some(infos) => weights_of(estimates, &infos),
        None => {
            // A singular input: fall back to the input with the smallest trace.
            let best = argmin_trace(estimates);
            (0..n).map(|i| if i == best { 1.0 } else { 0.0 }).collect()
        }
    }
}

/// [`ci_weights`] given the information matrices of the inputs.
fn weights_of(estimates: &[Estimate], infos: &[(Matrix4<f64>, Vector4<f64>)]) -> Vec<f64> {
    let n = estimates.len();
    let start = argmin_trace(estimates);
    if n == 1 {
        return vec![1.0];
    }
    let split = infos.iter().all(|(inf, _)| separable(inf));
    if n == 2 && split {
        let pencil = SeparablePencil::new(&infos[0].0, &infos[1].0);
        let t = newton_segment(|t| pencil.eval(t));
        return vec![1.0 - t, t];
    }
    if n == 2 {
        let (t, _) = golden(|t| fused_trace(infos, &[1.0 - t, t]));
        return vec![1.0 - t, t];
    }
    frank_wolfe(infos, start)
}

fn argmin_trace(estimates: &[Estimate]) -> usize {
    (0..estimates.len())
        .min_by(|&a, &b| {
            estimates[a]
                .cov
                .trace()
                .total_cmp(&estimates[b].cov.trace())
        })
        .unwrap_or(0)
}

/// Covariance intersection of `estimates` with trace-minimising weights.
///
/// Identical inputs are merged first. Inputs with equal covariances but
/// different means (drones at the same altitude that saw the same target) are
/// interchangeable in `tr(P)`, which depends only on the sum of their weights:
/// the trace is flat along their segment, and a search would split the weight
/// by rounding noise. They are therefore one class in the weight search, and
/// the class's weight is shared equally by its members (the tie rule), so their
/// measurements count alike. An empty slice is not allowed.
pub fn covariance_intersection(estimates: &[Estimate]) -> Estimate {
    let mut distinct: Vec<Estimate> = Vec::with_capacity(estimates.len());
    for e in estimates {
        if !distinct.iter().any(|d| d == e) {
            distinct.push(*e);
        }
    }
    if distinct.len() == 1 {
        return distinct[0];
    }
    // Classes of equal covariance, in order of first appearance: the class
    // representative (the index of its first member) and the class sizes.
    let mut class_of: Vec<usize> = Vec::with_capacity(distinct.len());
    let mut reps: Vec<usize> = Vec::with_capacity(distinct.len());
    let mut sizes: Vec<usize> = Vec::with_capacity(distinct.len());
    for (i, e) in distinct.iter().enumerate() {
        match reps.iter().position(|&r| distinct[r].cov == e.cov) {
            Some(c) => {
                class_of.push(c);
                sizes[c] += 1;
            }
            None => {
                class_of.push(reps.len());
                reps.push(i);
                sizes.push(1);
            }
        }
    }
    let infos: Option<Vec<_>> = distinct.iter().map(info).collect();
    let Some(infos) = infos else {
        // A singular input: the input with the smallest trace.
        return distinct[argmin_trace(&distinct)];
    };
    let w = if reps.len() == 1 {
        vec![1.0]
    } else {
        let rep_estimates: Vec<Estimate> = reps.iter().map(|&r| distinct[r]).collect();
        let rep_infos: Vec<_> = reps.iter().map(|&r| infos[r]).collect();
        weights_of(&rep_estimates, &rep_infos)
    };
    let mut m = Matrix4::zeros();
    let mut v = Vector4::zeros();
    for (c, &r) in reps.iter().enumerate() {
        if w[c] != 0.0 {
            m += infos[r].0 * w[c];
        }
    }
    for ((_, iv), &c) in infos.iter().zip(&class_of) {
        if w[c] != 0.0 {
            v += iv * (w[c] / sizes[c] as f64);
        }
    }
    match spd_inverse(&m) {
        Some(p) => {
            let mean = p * v;
            Estimate {
                mean,
                cov: (p + p.transpose()) * 0.5,
            }
        }
        None => distinct[argmin_trace(&distinct)],
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The former search, kept as the reference: 60 golden-section steps (two
    /// inputs) or 40 Frank–Wolfe steps with a golden-section line search.
    mod golden_reference {
        use super::super::{argmin_trace, info};
        use crate::estimate::kalman::Estimate;
        use nalgebra::Matrix4;

        fn fused_trace(infos: &[Matrix4<f64>], w: &[f64]) -> f64 {
            let mut m = Matrix4::zeros();
            for (inf, wi) in infos.iter().zip(w) {
                m += inf * *wi;
            }
            m.cholesky().map_or(f64::INFINITY, |c| c.inverse().trace())
        }

        fn golden(f: impl Fn(f64) -> f64) -> (f64, f64) {
            let g = (5f64.sqrt() - 1.0) / 2.0;
            let (mut a, mut b) = (0.0, 1.0);
            let mut c = b - g * (b - a);
            let mut d = a + g * (b - a);
            let (mut fc, mut fd) = (f(c), f(d));
            for _ in 0..60 {
                if fc < fd {
                    b = d;
                    d = c;
                    fd = fc;
                    c = b - g * (b - a);
                    fc = f(c);
                } else {
                    a = c;
                    c = d;
                    fc = fd;
                    d = a + g * (b - a);
                    fd = f(d);
                }
            }
            let mut best = if fc < fd { (c, fc) } else { (d, fd) };
            for t in [0.0, 1.0] {
                let ft = f(t);
                if ft <= best.1 {
                    best = (t, ft);
                }
            }
            best
        }

        /// The reference's weights and their fused trace.
        pub fn weights(estimates: &[Estimate]) -> (Vec<f64>, f64) {
            let infos: Vec<Matrix4<f64>> = estimates.iter().map(|e| info(e).unwrap().0).collect();
            let n = estimates.len();
            let mut w = vec![0.0; n];
            w[argmin_trace(estimates)] = 1.0;
            if n == 2 {
                let (t, ft) = golden(|t| fused_trace(&infos, &[1.0 - t, t]));
                return (vec![1.0 - t, t], ft);
            }
            let mut current = fused_trace(&infos, &w);
            for _ in 0..40 {
                let mut m = Matrix4::zeros();
                for (inf, wi) in infos.iter().zip(&w) {
                    m += inf * *wi;
                }
                let p = m.cholesky().unwrap().inverse();
                let grads: Vec<f64> = infos.iter().map(|inf| -(p * inf * p).trace()).collect();
                let vertex = (0..n)
                    .min_by(|&a, &b| grads[a].total_cmp(&grads[b]))
                    .unwrap();
                let (t, ft) = golden(|t| {
                    let trial: Vec<f64> = (0..n)
                        .map(|i| (1.0 - t) * w[i] + if i == vertex { t } else { 0.0 })
                        .collect();
                    fused_trace(&infos, &trial)
                });
                if ft >= current {
                    break;
                }
                w = (0..n)
                    .map(|i| (1.0 - t) * w[i] + if i == vertex { t } else { 0.0 })
                    .collect();
                current = ft;
            }
            (w, current)
        }
    }

    use proptest::prelude::*;

    /// A random SPD matrix `L·Lᵀ + εI`; separable per axis when `coupled` is false.
    fn spd(coupled: bool) -> impl Strategy<Value = Matrix4<f64>> {
        (
            prop::collection::vec(-2.0f64..2.0, 6),
            prop::collection::vec(0.05f64..3.0, 4),
        )
            .prop_map(move |(off, diag)| {
                let mut l = Matrix4::from_diagonal(&Vector4::from_row_slice(&diag));
                let mut it = off.into_iter();
                for i in 0..4 {
                    for j in 0..i {
                        let x = it.next().unwrap_or(0.0);
                        // (x, v_x) = (0, 2) and (y, v_y) = (1, 3).
                        if coupled || (i, j) == (2, 0) || (i, j) == (3, 1) {
                            l[(i, j)] = x;
                        }
                    }
                }
                l * l.transpose() + Matrix4::identity() * 1e-6
            })
    }

    fn estimates(n: std::ops::Range<usize>) -> impl Strategy<Value = Vec<Estimate>> {
        any::<bool>().prop_flat_map(move |coupled| {
            prop::collection::vec(
                (spd(coupled), prop::collection::vec(-10.0f64..10.0, 4)).prop_map(|(cov, m)| {
                    Estimate {
                        mean: Vector4::from_row_slice(&m),
                        cov,
                    }
                }),
                n.clone(),
            )
        })
    }

    fn fused_trace_of(estimates: &[Estimate], w: &[f64]) -> f64 {
        let mut m = Matrix4::zeros();
        for (e, wi) in estimates.iter().zip(w) {
            m += e.cov.cholesky().unwrap().inverse() * *wi;
        }
        m.cholesky().unwrap().inverse().trace()
    }

    /// The condition number of the fused information matrix.
    fn condition(es: &[Estimate], w: &[f64]) -> f64 {
        let mut m = Matrix4::zeros();
        for (e, wi) in es.iter().zip(w) {
            m += e.cov.cholesky().unwrap().inverse() * *wi;
        }
        let ev = m.symmetric_eigenvalues();
        ev.max() / ev.min()
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(300))]

        /// Two inputs: the same optimum as the golden-section reference to 1e-12 in trace.
        #[test]
        fn two_inputs_reach_the_reference_optimum(es in estimates(2..3)) {
            let w = ci_weights(&es);
            prop_assert!(w.iter().all(|&x| (0.0..=1.0).contains(&x)) && (w[0] + w[1] - 1.0).abs() < 1e-15, "{w:?}");
            let ours = fused_trace_of(&es, &w);
            let (_, reference) = golden_reference::weights(&es);
            let cond = condition(&es, &w);
            prop_assert!(
                (ours - reference).abs() <= reference * (1e-12 + 64.0 * f64::EPSILON * cond),
                "{ours} vs {reference} (cond {cond:e}) {w:?}"
            );
        }
    }

    #[test]
    fn the_weights_are_deterministic_and_the_inverse_is_exact_where_separable() {
        let a = Estimate {
            mean: Vector4::new(1.0, 2.0, 0.5, 0.0),
            cov: Matrix4::new(
                2.0, 0.0, 0.7, 0.0, 0.0, 1.0, 0.0, 0.2, 0.7, 0.0, 1.5, 0.0, 0.0, 0.2, 0.0, 0.9,
            ),
        };
        let mut b = a;
        b.cov = a.cov * 0.5 + Matrix4::from_diagonal(&Vector4::new(0.1, 2.0, 0.3, 0.4));
        let c = Estimate {
            mean: Vector4::zeros(),
            cov: Matrix4::identity(),
        };
        for inputs in [vec![a, b], vec![a, b, c]] {
            let first = covariance_intersection(&inputs);
            for _ in 0..3 {
                assert_eq!(covariance_intersection(&inputs), first);
            }
        }
        let inv = spd_inverse(&a.cov).unwrap();
        assert!((inv * a.cov - Matrix4::identity()).abs().max() < 1e-14);
        assert!(separable(&inv) && inv == inv.transpose());
    }

    #[test]
    fn ci_of_two_known_covariances() {
        // P1 = diag(1, 4, 1, 4), P2 = diag(4, 1, 4, 1): by symmetry ω = 1/2 and
        // P = (½·diag(1, ¼, 1, ¼) + ½·diag(¼, 1, ¼, 1))⁻¹ = diag(1.6, 1.6, 1.6, 1.6).
        let a = Estimate {
            mean: Vector4::new(0.0, 0.0, 0.0, 0.0),
            cov: Matrix4::from_diagonal(&Vector4::new(1.0, 4.0, 1.0, 4.0)),
        };
        let b = Estimate {
            mean: Vector4::new(1.0, 1.0, 0.0, 0.0),
            cov: Matrix4::from_diagonal(&Vector4::new(4.0, 1.0, 4.0, 1.0)),
        };
        let w = ci_weights(&[a, b]);
        assert!((w[0] - 0.5).abs() < 1e-6, "{w:?}");
        let f = covariance_intersection(&[a, b]);
        // ω is found to about √ε (the trace is flat at its minimum), P to ~1e-8.
        assert!((f.cov[(0, 0)] - 1.6).abs() < 1e-6);
        assert!((f.cov.trace() - 6.4).abs() < 1e-9);
        // Mean: P·(½·diag(1,¼)·0 + ½·diag(¼,1)·(1,1)) = 1.6·(0.125, 0.5) = (0.2, 0.8).
        assert!((f.mean[0] - 0.2).abs() < 1e-6);
        assert!((f.mean[1] - 0.8).abs() < 1e-6);
    }

    #[test]
    fn equal_covariances_share_their_weight_equally() {
        // Two drones at one altitude saw the target (equal covariances, other
        // means) and a third holds the prior: the two measurements count alike,
        // so the fused mean is symmetric in them.
        let prior = Estimate {
            mean: Vector4::new(0.0, 0.0, 0.0, 0.0),
            cov: Matrix4::from_diagonal(&Vector4::new(4.0, 4.0, 2.0, 2.0)),
        };
        let cov = Matrix4::from_diagonal(&Vector4::new(1.0, 1.0, 2.0, 2.0));
        let a = Estimate {
            mean: Vector4::new(1.0, 0.0, 0.0, 0.0),
            cov,
        };
        let b = Estimate {
            mean: Vector4::new(-1.0, 2.0, 0.0, 0.0),
            cov,
        };
        for inputs in [[a, b, prior], [b, a, prior], [prior, a, b]] {
            let f = covariance_intersection(&inputs);
            // The equal pair's mean (0, 1) pulled toward the prior's (0, 0) on y only.
            assert!(f.mean[0].abs() < 1e-12, "{inputs:?}");
            assert!(f.mean[1] > 0.0 && f.mean[1] <= 1.0 + 1e-12);
        }
        // Alone, the pair fuses to the common covariance and the average mean.
        let f = covariance_intersection(&[a, b]);
        assert!((f.cov - cov).abs().max() < 1e-12);
        assert!((f.mean - Vector4::new(0.0, 1.0, 0.0, 0.0)).abs().max() < 1e-12);
    }

    #[test]
    fn dominated_input_gets_no_weight() {
        let a = Estimate {
            mean: Vector4::zeros(),
            cov: Matrix4::identity(),
        };
        let b = Estimate {
            mean: Vector4::zeros(),
            cov: Matrix4::identity() * 3.0,
        };
        let c = Estimate {
            mean: Vector4::zeros(),
            cov: Matrix4::identity() * 5.0,
        };
        let f = covariance_intersection(&[b, a, c]);
        assert!((f.cov.trace() - 4.0).abs() < 1e-9);
    }
}
