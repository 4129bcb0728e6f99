//! Covariance intersection of any number of estimates (paper eq. 7, MODEL.md §5).
//!
//! `P⁻¹ = Σ ω_i P_i⁻¹`, `x̂ = P Σ ω_i P_i⁻¹ x̂_i`, with ω on the simplex
//! minimising `tr(P)`. `tr((Σ ω_i I_i)⁻¹)` is convex in ω, so a golden-section
//! search (two inputs) or Frank–Wolfe with an exact line search (more inputs)
//! finds the minimum; both start from the best single input, so the result's
//! trace never exceeds the smallest input trace. Identical inputs are merged
//! first (their weights would only add), which makes the common case of agents
//! that saw nothing this step free.

use nalgebra::{Matrix4, Vector4};

use super::kalman::Estimate;

const GOLDEN_ITERS: usize = 60;
const FRANK_WOLFE_ITERS: usize = 40;

fn info(e: &Estimate) -> Option<(Matrix4<f64>, Vector4<f64>)> {
    let inv = e.cov.cholesky()?.inverse();
    let v = inv * e.mean;
    Some((inv, v))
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

/// The CI weights for `estimates` (same order), on the simplex.
pub fn ci_weights(estimates: &[Estimate]) -> Vec<f64> {
    let n = estimates.len();
    let infos: Vec<_> = match estimates.iter().map(info).collect::<Option<Vec<_>>>() {
        Some(v) => v,
        None => {
            // A singular input: fall back to the input with the smallest trace.
            let best = argmin_trace(estimates);
            return (0..n).map(|i| if i == best { 1.0 } else { 0.0 }).collect();
        }
    };
    let start = argmin_trace(estimates);
    let mut w = vec![0.0; n];
    w[start] = 1.0;
    if n == 1 {
        return w;
    }
    if n == 2 {
        let (t, _) = golden(|t| fused_trace(&infos, &[1.0 - t, t]));
        return vec![1.0 - t, t];
    }
    let mut current = fused_trace(&infos, &w);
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
            fused_trace(&infos, &trial_w)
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
    // representative and its members' indices.
    let mut class_of: Vec<usize> = Vec::with_capacity(distinct.len());
    let mut reps: Vec<Estimate> = Vec::with_capacity(distinct.len());
    let mut sizes: Vec<usize> = Vec::with_capacity(distinct.len());
    for e in &distinct {
        match reps.iter().position(|r| r.cov == e.cov) {
            Some(c) => {
                class_of.push(c);
                sizes[c] += 1;
            }
            None => {
                class_of.push(reps.len());
                reps.push(*e);
                sizes.push(1);
            }
        }
    }
    let w = if reps.len() == 1 {
        vec![1.0]
    } else {
        ci_weights(&reps)
    };
    let mut m = Matrix4::zeros();
    let mut v = Vector4::zeros();
    for (c, r) in reps.iter().enumerate() {
        if w[c] == 0.0 {
            continue;
        }
        if let Some((inf, _)) = info(r) {
            m += inf * w[c];
        }
    }
    for (e, &c) in distinct.iter().zip(&class_of) {
        if w[c] == 0.0 {
            continue;
        }
        if let Some((_, iv)) = info(e) {
            v += iv * (w[c] / sizes[c] as f64);
        }
    }
    match m.cholesky() {
        Some(c) => {
            let p = c.inverse();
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
