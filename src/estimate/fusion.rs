//! Covariance intersection of any number of estimates (paper eq. 7, MODEL.md §5).
//!
//! `P⁻¹ = Σ ω_i P_i⁻¹`, `x̂ = P Σ ω_i P_i⁻¹ x̂_i`, with ω on the simplex
//! minimising `tr(P)`. `f(ω) = tr((Σ ω_i I_i)⁻¹)` is convex in ω (the matrix
//! inverse is operator convex), with gradient `∂f/∂ω_i = −tr(P I_i P)` and
//! Hessian `∂²f/∂ω_i∂ω_j = 2 tr(P I_i P I_j P)`:
//!
//! - *two inputs*: safeguarded Newton (bisection when a step leaves the
//!   bracket) on the root of `f′(t)` along `ω = (1 − t, t)`. When both inputs
//!   are separable per axis (no entry couples `(x, v_x)` with `(y, v_y)`, the
//!   case of every filter here), `f(t)` is a sum of two rational functions
//!   `tr M(t) / det M(t)` of the 2 × 2 blocks `M(t)`, evaluated in closed form,
//!   without any inverse; otherwise each step costs one 4 × 4 Cholesky solve;
//! - *three inputs and more*: an active-set Newton method on the simplex. On
//!   the current free set F (the weights allowed to be positive) the Newton
//!   step solves the equality-constrained quadratic model
//!   `H_FF d + g_F = λ 1, Σ d = 0` (a small KKT system); the step is cut at
//!   the first weight reaching zero (which then leaves F) and halved until the
//!   trace decreases or, once the trace no longer resolves the decrease (near
//!   the minimum a step changes it by less than its rounding), until the
//!   directional derivative has halved. The stopping rule is on the
//!   optimality conditions, not on the trace: with `λ = gᵀω = −tr P`, the
//!   weights are optimal when `tr(P I_i P) = tr P` on every positive weight
//!   and `tr(P I_j P) ≤ tr P` on every zero one; a face is solved when its
//!   gradients lie within [`KKT_TOL`]` · tr P` (1e-12) of one another (or a
//!   Newton step no longer brings them closer: the rounding floor of the
//!   gradient, reached only by badly conditioned inputs), and then the zero
//!   weight whose `g_j` falls furthest below `λ` (by more than the
//!   tolerance) joins F; with none left, the search stops. Slopes are taken
//!   from the gradient less its mean over the face (`Σ d = 0`), since `gᵀd`
//!   is otherwise the cancellation of terms `|λ|` times larger than itself.
//!   It starts at the vertex of the smallest input trace and converges
//!   quadratically; each step needs one fused covariance (per axis in closed
//!   form when separable). The tests check the result against exact rational
//!   arithmetic: the KKT conditions evaluated exactly, and for two inputs
//!   the exact sign of the derivative on both sides of the weight.
//!
//! Both never return weights worse than the best single input, so the
//! result's trace never exceeds the smallest input trace. Identical inputs are
//! merged first (their weights would only add), which makes the common case
//! of agents that saw nothing this step free. Every operation is in a fixed
//! order, so the weights are deterministic. Up to [`INLINE`] inputs nothing
//! is allocated.

use nalgebra::{Matrix2, Matrix4, Vector4};

use super::kalman::Estimate;

/// Newton iterations of the two-input search at most (it stops when a step
/// moves `t` by less than a few ulps, usually after 4–6).
const NEWTON_ITERS: usize = 64;
/// Active-set Newton iterations (three inputs and more) at most; each one
/// either takes a step or changes the free set.
const ACTIVE_SET_ITERS: usize = 100;
/// Step halvings of one active-set iteration at most.
const HALVINGS: usize = 60;
/// The stated tolerance on the optimality conditions of the weights (MODEL.md
/// §5: the weights are the minimiser of `tr P` on the simplex). With
/// `λ = gᵀω = −tr P`, the KKT conditions are `tr(P I_i P) = tr P` for every
/// positive weight and `tr(P I_j P) ≤ tr P` for every zero weight; the
/// search stops when the positive weights' `g_i` lie within
/// `KKT_TOL · tr P` of one another and no zero weight's `g_j` falls more
/// than that below `λ` (or, for a badly conditioned fusion, where rounding
/// stops a Newton step from bringing them closer).
pub const KKT_TOL: f64 = 1e-12;
/// A trace within this relative distance of another is a tie to rounding
/// (for a well conditioned fusion; the computed trace's rounding grows with
/// the condition number of the fused information).
const ROUNDING: f64 = 8.0 * f64::EPSILON;
/// Inputs (and, squared plus one, KKT entries) held on the stack.
pub const INLINE: usize = 8;

/// A list of `Copy` values on the stack up to `K` items, on the heap beyond.
#[derive(Clone)]
struct Buf<T: Copy, const K: usize> {
    len: usize,
    inline: [T; K],
    heap: Vec<T>,
}

impl<T: Copy, const K: usize> Buf<T, K> {
    /// `len` copies of `fill`.
    fn filled(fill: T, len: usize) -> Self {
        let mut b = Buf {
            len: 0,
            inline: [fill; K],
            heap: Vec::new(),
        };
        if len > K {
            b.heap = vec![fill; len];
        }
        b.len = len;
        b
    }

    fn empty(fill: T) -> Self {
        Self::filled(fill, 0)
    }

    fn push(&mut self, x: T) {
        if self.heap.is_empty() && self.len < K {
            self.inline[self.len] = x;
        } else {
            if self.heap.is_empty() {
                self.heap.extend_from_slice(&self.inline[..self.len]);
            }
            self.heap.push(x);
        }
        self.len += 1;
    }
}

impl<T: Copy, const K: usize> std::ops::Deref for Buf<T, K> {
    type Target = [T];
    fn deref(&self) -> &[T] {
        if self.heap.is_empty() {
            &self.inline[..self.len]
        } else {
            &self.heap
        }
    }
}

impl<T: Copy, const K: usize> std::ops::DerefMut for Buf<T, K> {
    fn deref_mut(&mut self) -> &mut [T] {
        if self.heap.is_empty() {
            &mut self.inline[..self.len]
        } else {
            &mut self.heap
        }
    }
}

/// An information matrix and vector `(P⁻¹, P⁻¹ x̂)`.
type Info = (Matrix4<f64>, Vector4<f64>);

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
fn info(e: &Estimate) -> Option<Info> {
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

/// `(f, f′, f″)` of `f(t) = tr(((1 − t) I₀ + t I₁)⁻¹)` for any two
/// information matrices: one Cholesky inverse `P`, then `f′ = −tr(P B P)`
/// and `f″ = 2 tr(P B P B P)` with `B = I₁ − I₀`.
fn coupled_segment(i0: &Matrix4<f64>, i1: &Matrix4<f64>, t: f64) -> (f64, f64, f64) {
    let m = i0 * (1.0 - t) + i1 * t;
    let Some(c) = m.cholesky() else {
        return (f64::INFINITY, f64::NAN, f64::NAN);
    };
    let p = c.inverse();
    let pb = p * (i1 - i0);
    let pbp = pb * p;
    (p.trace(), -pbp.trace(), 2.0 * (pb * pbp).trace())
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

/// `Σ w_i I_i` over the positive weights, in input order.
fn fused_information(infos: &[Info], w: &[f64]) -> Matrix4<f64> {
    let mut m = Matrix4::zeros();
    for ((inf, _), &wi) in infos.iter().zip(w) {
        if wi != 0.0 {
            m += inf * wi;
        }
    }
    m
}

/// `tr((Σ w_i I_i)⁻¹)`, ∞ where the sum is not positive definite.
fn fused_trace(infos: &[Info], w: &[f64]) -> f64 {
    spd_inverse(&fused_information(infos, w)).map_or(f64::INFINITY, |p| p.trace())
}

/// Solves `[H −1; 1ᵀ 0] [d; λ] = [−g; 0]` (the Newton step of `g`, `H` on
/// the simplex's tangent space, `H` row-major `k × k`) by Gaussian
/// elimination with partial pivoting; `H` gets a relative ridge of 1e-12 so
/// that a flat direction (linearly dependent inputs) stays solvable. Returns
/// `d` and `λ`, or `None` if the system is singular.
fn kkt_step(h: &[f64], g: &[f64]) -> Option<(Buf<f64, INLINE>, f64)> {
    let k = g.len();
    let n = k + 1;
    let w = n + 1;
    let ridge = 1e-12 * (0..k).map(|i| h[i * k + i].abs()).fold(0.0, f64::max);
    let mut a: Buf<f64, { (INLINE + 1) * (INLINE + 2) }> = Buf::filled(0.0, n * w);
    for i in 0..k {
        for j in 0..k {
            a[i * w + j] = h[i * k + j];
        }
        a[i * w + i] += ridge;
        a[i * w + k] = -1.0;
        a[i * w + n] = -g[i];
        a[k * w + i] = 1.0;
    }
    for col in 0..n {
        let pivot = (col..n)
            .max_by(|&x, &y| a[x * w + col].abs().total_cmp(&a[y * w + col].abs()))
            .unwrap_or(col);
        let pivot_size = a[pivot * w + col].abs();
        if pivot_size.is_nan() || pivot_size == 0.0 {
            return None;
        }
        if pivot != col {
            for j in 0..w {
                a.swap(pivot * w + j, col * w + j);
            }
        }
        for r in col + 1..n {
            let factor = a[r * w + col] / a[col * w + col];
            if factor != 0.0 {
                for j in col..w {
                    a[r * w + j] -= factor * a[col * w + j];
                }
            }
        }
    }
    let mut x: Buf<f64, INLINE> = Buf::filled(0.0, n);
    for r in (0..n).rev() {
        let mut s = a[r * w + n];
        for j in r + 1..n {
            s -= a[r * w + j] * x[j];
        }
        x[r] = s / a[r * w + r];
    }
    let lambda = x[k];
    let mut d: Buf<f64, INLINE> = Buf::filled(0.0, k);
    d.copy_from_slice(&x[..k]);
    d.iter().all(|v| v.is_finite()).then_some((d, lambda))
}

/// The fused covariance `P` at `w`, the gradient `g_i = −tr(P I_i P)` and,
/// when `hessian` is given, `H_ij = 2 tr(P I_i P I_j P)` over the indices
/// `free` (row-major), filled in. `None` where the fused information is not
/// positive definite.
fn derivatives(
    infos: &[Info],
    w: &[f64],
    g: &mut [f64],
    hessian: Option<(&[usize], &mut [f64])>,
) -> Option<Matrix4<f64>> {
    let p = spd_inverse(&fused_information(infos, w))?;
    for ((inf, _), gi) in infos.iter().zip(g.iter_mut()) {
        *gi = -(p * inf * p).trace();
    }
    if let Some((free, h)) = hessian {
        let k = free.len();
        for (a, &i) in free.iter().enumerate() {
            // tr(P I_i P I_j P) = Σ (P I_i P)_{rs} (I_j P)_{sr}.
            let pip = p * infos[i].0 * p;
            for (b, &j) in free.iter().enumerate().skip(a) {
                let ijp = infos[j].0 * p;
                let t = pip.component_mul(&ijp.transpose()).sum();
                h[a * k + b] = 2.0 * t;
                h[b * k + a] = 2.0 * t;
            }
        }
    }
    Some(p)
}

/// The spread `max g_i − min g_i` of the gradient over the weights `index`.
fn spread(g: &[f64], index: &[usize]) -> f64 {
    let (lo, hi) = index
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), &i| {
            (lo.min(g[i]), hi.max(g[i]))
        });
    hi - lo
}

/// The active-set Newton method of the module doc on the simplex, from
/// vertex `start`. Never worse than that vertex.
fn active_set_newton(infos: &[Info], start: usize) -> Buf<f64, INLINE> {
    let n = infos.len();
    let mut w: Buf<f64, INLINE> = Buf::filled(0.0, n);
    w[start] = 1.0;
    let mut free: Buf<bool, INLINE> = Buf::filled(false, n);
    free[start] = true;
    let mut g: Buf<f64, INLINE> = Buf::filled(0.0, n);
    let mut trial: Buf<f64, INLINE> = Buf::filled(0.0, n);
    let Some(p) = derivatives(infos, &w, &mut g, None) else {
        return w;
    };
    let vertex_trace = p.trace();
    // The face residual before the last step taken once a step on this face
    // was taken on the gradient alone (the trace no longer resolving it),
    // with the weights and the free set before it: from then on a step must
    // bring the gradients closer, since a trace that decreases by its
    // rounding alone could otherwise lead the search back and forth.
    let mut undo: Option<(f64, Buf<f64, INLINE>, Buf<bool, INLINE>)> = None;
    let mut on_gradient = false;
    for _ in 0..ACTIVE_SET_ITERS {
        let mut index: Buf<usize, INLINE> = Buf::empty(0);
        for i in (0..n).filter(|&i| free[i]) {
            index.push(i);
        }
        let k = index.len();
        let mut h: Buf<f64, { INLINE * INLINE }> = Buf::filled(0.0, k * k);
        let Some(p) = derivatives(
            infos,
            &w,
            &mut g,
            (k >= 2).then_some((&index[..], &mut h[..])),
        ) else {
            break;
        };
        let mut f = p.trace();
        let residual = spread(&g, &index);
        if let Some((before, last, last_free)) = undo.take() {
            if residual >= before {
                // Rounding floor: the step did not bring the gradients closer.
                w = last;
                free = last_free;
                if let Some(p) = derivatives(infos, &w, &mut g, None) {
                    f = p.trace();
                }
                if !join(&mut free, &g, f) {
                    break;
                }
                on_gradient = false;
                continue;
            }
        }
        if k >= 2 && residual > KKT_TOL * f {
            let mut gf: Buf<f64, INLINE> = Buf::filled(0.0, k);
            for (a, &i) in index.iter().enumerate() {
                gf[a] = g[i];
            }
            if let Some((mut d, _)) = kkt_step(&h, &gf) {
                // Σ d = 0 to rounding, and slopes from the gradient less its
                // mean over the face: `gᵀd` is otherwise the cancellation of
                // terms |λ| times larger than itself near the minimum.
                let mean_d = d.iter().sum::<f64>() / k as f64;
                d.iter_mut().for_each(|x| *x -= mean_d);
                let shift = gf.iter().sum::<f64>() / k as f64;
                let slope: f64 = (0..k).map(|a| (gf[a] - shift) * d[a]).sum();
                let line = Line {
                    index: &index,
                    d: &d,
                    f,
                    resolution: trace_resolution(infos, &w, &p),
                    slope,
                };
                if let Some(step) = line_search(infos, &line, &w, &mut trial) {
                    on_gradient |= step.on_gradient;
                    if on_gradient {
                        undo = Some((residual, w.clone(), free.clone()));
                    }
                    if let Some(b) = step.left {
                        free[b] = false;
                        on_gradient = false;
                    }
                    std::mem::swap(&mut w, &mut trial);
                    continue;
                }
            }
            // No step improves: the face is solved to rounding.
        }
        if !join(&mut free, &g, f) {
            break;
        }
        on_gradient = false;
    }
    let end = fused_trace(infos, &w);
    if end.is_nan() || end > vertex_trace {
        // Rounding made the end no better than the start: the vertex.
        w.fill(0.0);
        w[start] = 1.0;
    }
    w
}

/// The KKT test of the zero weights at a point optimal on its face
/// (`λ = gᵀw = −tr P` there): the zero weight whose `g_j` falls furthest
/// below `λ`, by more than [`KKT_TOL`]` · tr P`, joins the free set. Returns
/// whether one joined.
fn join(free: &mut [bool], g: &[f64], trace: f64) -> bool {
    let lambda = -trace;
    let candidate = (0..free.len())
        .filter(|&i| !free[i])
        .min_by(|&a, &b| g[a].total_cmp(&g[b]));
    match candidate {
        Some(j) if g[j] - lambda < -KKT_TOL * trace => {
            free[j] = true;
            true
        }
        _ => false,
    }
}

/// A step taken by [`line_search`].
struct Step {
    /// The weight that reached zero (the full cut step was taken).
    left: Option<usize>,
    /// Taken on the directional derivative, the trace not resolving the decrease.
    on_gradient: bool,
}

/// A search direction of [`active_set_newton`]: `d` over the weights
/// `index` (`Σ d = 0`), from a point at trace `f` (computed to within
/// `resolution`) where `gᵀd = slope < 0`.
struct Line<'a> {
    index: &'a [usize],
    d: &'a [f64],
    f: f64,
    resolution: f64,
    slope: f64,
}

/// How far the computed `tr P` at `w` may be from the exact one (`p` the
/// computed `P`): `ROUNDING · tr(|P| S |P|)` with `S = Σ w_i |I_i|` entrywise.
/// Forming `M = Σ w_i I_i` and inverting it perturb `M` by a few `ε S`, which
/// moves `tr P = tr M⁻¹` by `tr(P δM P)`; at least `ROUNDING · tr P`, and
/// growing with the condition number of `M`.
fn trace_resolution(infos: &[Info], w: &[f64], p: &Matrix4<f64>) -> f64 {
    let mut s = Matrix4::zeros();
    for ((inf, _), &wi) in infos.iter().zip(w) {
        if wi != 0.0 {
            s += inf.abs() * wi;
        }
    }
    let pa = p.abs();
    ROUNDING * (pa * s * pa).trace()
}

/// The step of [`active_set_newton`] along `line` from `w`: the longest
/// feasible step, cut where a weight reaches zero, halved until the trace
/// decreases or, where the trace cannot tell, until the directional
/// derivative at the trial point is at most half of `|slope|` (for the convex
/// trace the minimum along `d` is then near). The trace cannot tell where the
/// trial trace is within [`ROUNDING`] of `f`, or where the step's predicted
/// change `α · |slope|` is within the trace's rounding ([`trace_resolution`]):
/// the computed trace then differs from `f` by its own rounding, which grows
/// with the condition number of the fused information (about 40 ε relative at
/// a condition number of 132 in a saved proptest case), and by convexity the
/// trace rose by at most `α · |slope| / 2` if at all.
/// Writes the new weights to `trial`; `None` if no halving qualifies.
fn line_search(infos: &[Info], line: &Line, w: &[f64], trial: &mut [f64]) -> Option<Step> {
    let Line {
        index,
        d,
        f,
        resolution,
        slope,
    } = *line;
    if slope.is_nan() || slope >= 0.0 {
        return None;
    }
    let (mut alpha_max, mut blocking) = (1.0f64, None);
    for (a, &i) in index.iter().enumerate() {
        if d[a] < 0.0 && w[i] < -d[a] * alpha_max {
            alpha_max = w[i] / -d[a];
            blocking = Some(i);
        }
    }
    let mut g: Buf<f64, INLINE> = Buf::filled(0.0, w.len());
    let mut alpha = alpha_max;
    for halving in 0..HALVINGS {
        trial.copy_from_slice(w);
        for (a, &i) in index.iter().enumerate() {
            trial[i] = (w[i] + alpha * d[a]).max(0.0);
        }
        let left = if halving == 0 { blocking } else { None };
        if let Some(b) = left {
            trial[b] = 0.0;
        }
        let sum: f64 = trial.iter().sum();
        for x in trial.iter_mut() {
            *x /= sum;
        }
        let ft = fused_trace(infos, trial);
        if ft < f {
            return Some(Step {
                left,
                on_gradient: false,
            });
        }
        let unresolved = ft <= f * (1.0 + ROUNDING) || alpha * slope.abs() <= resolution;
        if unresolved && derivatives(infos, trial, &mut g, None).is_some() {
            let shift = index.iter().map(|&i| g[i]).sum::<f64>() / index.len() as f64;
            let at_trial: f64 = index
                .iter()
                .zip(d)
                .map(|(&i, &da)| (g[i] - shift) * da)
                .sum();
            if at_trial.abs() <= 0.5 * slope.abs() {
                return Some(Step {
                    left,
                    on_gradient: true,
                });
            }
        }
        alpha *= 0.5;
    }
    None
}

/// The CI weights for `estimates` (same order), on the simplex.
pub fn ci_weights(estimates: &[Estimate]) -> Vec<f64> {
    let n = estimates.len();
    let mut infos: Buf<Info, INLINE> = Buf::empty((Matrix4::zeros(), Vector4::zeros()));
    for e in estimates {
        match info(e) {
            Some(i) => infos.push(i),
            None => {
                // A singular input: fall back to the input with the smallest trace.
                let best = argmin_trace(estimates.iter());
                return (0..n).map(|i| if i == best { 1.0 } else { 0.0 }).collect();
            }
        }
    }
    weights_of(argmin_trace(estimates.iter()), &infos).to_vec()
}

/// [`ci_weights`] given the information matrices of the inputs and the
/// index of the input with the smallest trace.
fn weights_of(start: usize, infos: &[Info]) -> Buf<f64, INLINE> {
    let n = infos.len();
    let mut w: Buf<f64, INLINE> = Buf::filled(0.0, n);
    if n == 1 {
        w[0] = 1.0;
        return w;
    }
    if n == 2 {
        let t = if separable(&infos[0].0) && separable(&infos[1].0) {
            let pencil = SeparablePencil::new(&infos[0].0, &infos[1].0);
            newton_segment(|t| pencil.eval(t))
        } else {
            newton_segment(|t| coupled_segment(&infos[0].0, &infos[1].0, t))
        };
        w[0] = 1.0 - t;
        w[1] = t;
        return w;
    }
    active_set_newton(infos, start)
}

/// The index of the estimate with the smallest covariance trace (the first of equals).
fn argmin_trace<'a>(estimates: impl Iterator<Item = &'a Estimate>) -> usize {
    let mut best = (0, f64::INFINITY);
    for (i, e) in estimates.enumerate() {
        let t = e.cov.trace();
        if i == 0 || t.total_cmp(&best.1).is_lt() {
            best = (i, t);
        }
    }
    best.0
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
    if let [a, b] = estimates {
        return if a == b { *a } else { two_distinct(a, b) };
    }
    let mut distinct: Buf<usize, INLINE> = Buf::empty(0);
    for (i, e) in estimates.iter().enumerate() {
        if !distinct.iter().any(|&d| estimates[d] == *e) {
            distinct.push(i);
        }
    }
    if distinct.len() == 1 {
        return estimates[distinct[0]];
    }
    let at = |k: usize| &estimates[distinct[k]];
    // Classes of equal covariance, in order of first appearance: the class
    // representative (the index of its first member) and the class sizes.
    let mut class_of: Buf<usize, INLINE> = Buf::empty(0);
    let mut reps: Buf<usize, INLINE> = Buf::empty(0);
    let mut sizes: Buf<usize, INLINE> = Buf::empty(0);
    for k in 0..distinct.len() {
        match reps.iter().position(|&r| at(r).cov == at(k).cov) {
            Some(c) => {
                class_of.push(c);
                sizes[c] += 1;
            }
            None => {
                class_of.push(reps.len());
                reps.push(k);
                sizes.push(1);
            }
        }
    }
    let best_distinct = || at(argmin_trace(distinct.iter().map(|&d| &estimates[d])));
    let mut infos: Buf<Info, INLINE> = Buf::empty((Matrix4::zeros(), Vector4::zeros()));
    for k in 0..distinct.len() {
        match info(at(k)) {
            Some(i) => infos.push(i),
            // A singular input: the input with the smallest trace.
            None => return *best_distinct(),
        }
    }
    let w = if reps.len() == 1 {
        Buf::filled(1.0, 1)
    } else {
        let mut rep_infos: Buf<Info, INLINE> = Buf::empty(infos[0]);
        for &r in reps.iter() {
            rep_infos.push(infos[r]);
        }
        let start = argmin_trace(reps.iter().map(|&r| at(r)));
        weights_of(start, &rep_infos)
    };
    let mut m = Matrix4::zeros();
    let mut v = Vector4::zeros();
    for (c, &r) in reps.iter().enumerate() {
        if w[c] != 0.0 {
            m += infos[r].0 * w[c];
        }
    }
    for ((_, iv), &c) in infos.iter().zip(class_of.iter()) {
        if w[c] != 0.0 {
            v += iv * (w[c] / sizes[c] as f64);
        }
    }
    fused_estimate(&m, &v).unwrap_or_else(|| *best_distinct())
}

/// `(P, P v)` with `P = m⁻¹` symmetrised, or `None` if `m` is not SPD.
fn fused_estimate(m: &Matrix4<f64>, v: &Vector4<f64>) -> Option<Estimate> {
    let p = spd_inverse(m)?;
    let mean = p * v;
    Some(Estimate {
        mean,
        cov: (p + p.transpose()) * 0.5,
    })
}

/// [`covariance_intersection`] of two different inputs: the same operations
/// in the same order as the general path (so the same bits), without its
/// lists.
fn two_distinct(a: &Estimate, b: &Estimate) -> Estimate {
    let best = || {
        if b.cov.trace().total_cmp(&a.cov.trace()).is_lt() {
            *b
        } else {
            *a
        }
    };
    let (Some(ia), Some(ib)) = (info(a), info(b)) else {
        return best();
    };
    let mut m = Matrix4::zeros();
    let mut v = Vector4::zeros();
    if a.cov == b.cov {
        // One class of two: weight 1, shared equally by the means.
        m += ia.0 * 1.0;
        v += ia.1 * (1.0 / 2.0);
        v += ib.1 * (1.0 / 2.0);
    } else {
        let w = weights_of(0, &[ia, ib]);
        for (inf, &wi) in [ia, ib].iter().zip(w.iter()) {
            if wi != 0.0 {
                m += inf.0 * wi;
            }
        }
        for (inf, &wi) in [ia, ib].iter().zip(w.iter()) {
            if wi != 0.0 {
                v += inf.1 * (wi / 1.0);
            }
        }
    }
    fused_estimate(&m, &v).unwrap_or_else(best)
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
            w[argmin_trace(estimates.iter())] = 1.0;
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

    /// Exact rational arithmetic: the reference of the weights' optimality.
    mod exact {
        use nalgebra::Matrix4;
        use num_rational::BigRational as Q;
        use num_traits::{One, Signed, ToPrimitive, Zero};

        type M = [[Q; 4]; 4];

        fn q(x: f64) -> Q {
            Q::from_float(x).expect("finite")
        }

        fn of(m: &Matrix4<f64>) -> M {
            std::array::from_fn(|r| std::array::from_fn(|c| q(m[(r, c)])))
        }

        fn mul(a: &M, b: &M) -> M {
            std::array::from_fn(|r| {
                std::array::from_fn(|c| (0..4).fold(Q::zero(), |s, k| s + &a[r][k] * &b[k][c]))
            })
        }

        fn trace(a: &M) -> Q {
            (0..4).fold(Q::zero(), |s, i| s + &a[i][i])
        }

        /// The exact inverse by Gauss–Jordan elimination.
        fn inverse(a: &M) -> M {
            let mut m = a.clone();
            let mut inv: M = std::array::from_fn(|r| {
                std::array::from_fn(|c| if r == c { Q::one() } else { Q::zero() })
            });
            for col in 0..4 {
                let piv = (col..4)
                    .find(|&r| !m[r][col].is_zero())
                    .expect("invertible");
                m.swap(piv, col);
                inv.swap(piv, col);
                let d = m[col][col].clone();
                for c in 0..4 {
                    m[col][c] = &m[col][c] / &d;
                    inv[col][c] = &inv[col][c] / &d;
                }
                for r in (0..4).filter(|&r| r != col) {
                    let f = m[r][col].clone();
                    if f.is_zero() {
                        continue;
                    }
                    for c in 0..4 {
                        let (mc, ic) = (m[col][c].clone(), inv[col][c].clone());
                        m[r][c] -= &f * mc;
                        inv[r][c] -= &f * ic;
                    }
                }
            }
            inv
        }

        /// The exact information matrices `P_i⁻¹` of the inputs.
        pub struct Inputs(Vec<M>);

        impl Inputs {
            pub fn new(covs: &[Matrix4<f64>]) -> Inputs {
                Inputs(covs.iter().map(|c| inverse(&of(c))).collect())
            }

            /// Inputs given by their information matrices, taken exactly.
            pub fn from_information(infos: &[Matrix4<f64>]) -> Inputs {
                Inputs(infos.iter().map(of).collect())
            }

            /// `tr(P I_i P) / tr P` for every input at the weights `w` (taken
            /// exactly as the `f64` values they are): all equal to 1 on the
            /// positive weights and at most 1 on the zero weights exactly at
            /// the minimiser; their `w`-weighted sum is `1 / Σ w`.
            pub fn ratios(&self, w: &[Q]) -> Vec<Q> {
                let mut m: M = std::array::from_fn(|_| std::array::from_fn(|_| Q::zero()));
                for (inf, wi) in self.0.iter().zip(w) {
                    for r in 0..4 {
                        for c in 0..4 {
                            m[r][c] += &inf[r][c] * wi;
                        }
                    }
                }
                let p = inverse(&m);
                let tr = trace(&p);
                self.0
                    .iter()
                    .map(|inf| trace(&mul(&mul(&p, inf), &p)) / &tr)
                    .collect()
            }

            /// The exact KKT residual of `w`: how far `tr(P I_i P) / tr P`
            /// leaves 1 on the positive weights, or exceeds it on the zero ones.
            pub fn kkt_residual(&self, w: &[f64]) -> f64 {
                let wq: Vec<Q> = w.iter().map(|&x| q(x)).collect();
                let one = Q::one();
                self.ratios(&wq)
                    .iter()
                    .zip(w)
                    .map(|(r, &wi)| {
                        let d = r - &one;
                        let v = if wi > 0.0 { d.abs() } else { d.max(Q::zero()) };
                        v.to_f64().unwrap_or(f64::INFINITY)
                    })
                    .fold(0.0, f64::max)
            }

            /// Two inputs: whether the exact minimiser `t*` of `tr P` along
            /// `ω = (1 − t, t)` lies in `[lo, hi]`, decided on the exact sign
            /// of `f′(t) ∝ tr(P I₀ P) − tr(P I₁ P)` (increasing: `f` is convex):
            /// `f′(lo) ≤ 0` unless `lo = 0`, and `f′(hi) ≥ 0` unless `hi = 1`.
            pub fn two_input_minimiser_within(&self, lo: f64, hi: f64) -> bool {
                let slope = |t: f64| {
                    let t = q(t);
                    let r = self.ratios(&[Q::one() - &t, t]);
                    &r[0] - &r[1]
                };
                (lo <= 0.0 || !slope(lo).is_positive()) && (hi >= 1.0 || !slope(hi).is_negative())
            }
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

    /// `max_i tr(|P| |I_i| |P|) / tr P` at `w`: how much larger than the
    /// gradient's ratios the terms summed to compute them are (1 without
    /// cancellation).
    fn gradient_rounding(infos: &[Matrix4<f64>], w: &[f64]) -> f64 {
        let mut m = Matrix4::zeros();
        for (inf, wi) in infos.iter().zip(w) {
            m += inf * *wi;
        }
        let p = m.cholesky().unwrap().inverse();
        let pa = p.abs();
        infos
            .iter()
            .map(|inf| (pa * inf.abs() * pa).trace() / p.trace())
            .fold(1.0, f64::max)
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

    /// The gradient `g_i = −tr(P I_i P)` at `w` and the KKT residual of the
    /// simplex, relative to `|λ|` with `λ = min_i g_i`: how far the free
    /// weights' gradients spread above `λ` (0 at the optimum) and how far any
    /// gradient falls below it (never, by the choice of `λ`).
    fn kkt_residual(es: &[Estimate], w: &[f64]) -> f64 {
        let infos: Vec<Matrix4<f64>> = es
            .iter()
            .map(|e| e.cov.cholesky().unwrap().inverse())
            .collect();
        let mut m = Matrix4::zeros();
        for (inf, wi) in infos.iter().zip(w) {
            m += inf * *wi;
        }
        let p = m.cholesky().unwrap().inverse();
        let g: Vec<f64> = infos.iter().map(|inf| -(p * inf * p).trace()).collect();
        let lambda = g.iter().copied().fold(f64::INFINITY, f64::min);
        let spread = g
            .iter()
            .zip(w)
            .filter(|(_, &wi)| wi > 1e-9)
            .map(|(gi, _)| gi - lambda)
            .fold(0.0, f64::max);
        spread / lambda.abs()
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(300))]

        /// Three inputs and more: never worse than the Frank–Wolfe reference
        /// (to 1e-12 in trace), and at a KKT point of the simplex.
        #[test]
        fn many_inputs_reach_at_least_the_reference_optimum(es in estimates(3..7)) {
            let w = ci_weights(&es);
            let sum: f64 = w.iter().sum();
            prop_assert!(w.iter().all(|&x| (0.0..=1.0).contains(&x)) && (sum - 1.0).abs() < 1e-12, "{w:?}");
            let ours = fused_trace_of(&es, &w);
            let (_, reference) = golden_reference::weights(&es);
            let cond = condition(&es, &w);
            prop_assert!(
                ours <= reference * (1.0 + 1e-12 + 64.0 * f64::EPSILON * cond),
                "{ours} vs {reference} (cond {cond:e}) {w:?}"
            );
            // Optimal: the positive weights share the smallest gradient (to
            // the conditioning of the fused information matrix).
            let residual = kkt_residual(&es, &w);
            prop_assert!(residual <= 1e-6 + 1e3 * f64::EPSILON * cond, "KKT residual {residual:e} (cond {cond:e}) {w:?}");
        }

        /// The two-input path without lists gives the general path's bits.
        #[test]
        fn two_inputs_take_the_general_paths_bits(es in estimates(2..3)) {
            let (a, b) = (es[0], es[1]);
            prop_assert_eq!(covariance_intersection(&[a, b]), covariance_intersection(&[a, b, a]));
            let mut c = b;
            c.cov = a.cov;
            prop_assert_eq!(covariance_intersection(&[a, c]), covariance_intersection(&[a, c, c]));
        }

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

    proptest! {
        // Exact arithmetic costs about a millisecond a case.
        #![proptest_config(ProptestConfig::with_cases(64))]

        /// Any number of inputs: the weights meet the optimality conditions
        /// of the simplex, evaluated exactly (rational arithmetic on the
        /// information matrices the search is given), to [`KKT_TOL`] plus
        /// the rounding floor of the gradient in `f64`: computing
        /// `tr(P I_i P)` costs up to `ε · tr(|P| |I_i| |P|)` (entrywise
        /// absolute values), times `κ` of the fused information matrix for
        /// the error of `P` itself. (The rounding of the inputs' inverses,
        /// up to `ε·κ(P_i)`, changes the problem, not its minimiser's accuracy.)
        #[test]
        fn the_weights_meet_the_exact_optimality_conditions(es in estimates(2..6)) {
            let w = ci_weights(&es);
            let covs: Vec<Matrix4<f64>> = es.iter().map(|e| info(e).unwrap().0).collect();
            let residual = exact::Inputs::from_information(&covs).kkt_residual(&w);
            let cond = condition(&es, &w);
            let floor = gradient_rounding(&covs, &w);
            prop_assert!(
                residual <= KKT_TOL + 64.0 * f64::EPSILON * cond * floor,
                "exact KKT residual {residual:e} (cond {cond:e}) {w:?} {covs:?}"
            );
        }

        /// Two inputs: the weight is within `1e-12` (plus rounding, a few
        /// ulps times the condition number) of the exact minimiser of the
        /// exact problem (the exact inverses of the input covariances),
        /// certified by the exact sign of the derivative at both ends.
        #[test]
        fn two_input_weights_are_the_exact_minimiser(es in estimates(2..3)) {
            let w = ci_weights(&es);
            let covs: Vec<Matrix4<f64>> = es.iter().map(|e| e.cov).collect();
            let cond = condition(&es, &w);
            let tol = 1e-12 + 64.0 * f64::EPSILON * cond;
            let (lo, hi) = ((w[1] - tol).max(0.0), (w[1] + tol).min(1.0));
            prop_assert!(
                exact::Inputs::new(&covs).two_input_minimiser_within(lo, hi),
                "t = {} is not within {tol:e} of the exact minimiser (cond {cond:e})", w[1]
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
        assert!((w[0] - 0.5).abs() < 1e-12, "{w:?}");
        let f = covariance_intersection(&[a, b]);
        // ω from the root of f′, not from the flat trace: P to rounding.
        assert!((f.cov[(0, 0)] - 1.6).abs() < 1e-12);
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
