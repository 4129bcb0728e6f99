//! The information reduction factor `q₂` of probabilistic data association
//! (Kershaw and Evans, "Optimal waveform selection for tracking systems",
//! IEEE Trans. Information Theory 40(5), 1994; "Waveform selective
//! probabilistic data association", IEEE Trans. AES 33(4), 1997): the MPC's
//! expected covariance update of a planned observation under clutter
//! (`planning.objective = "irf"`, docs/MODEL-NOTES.md, "The objective under
//! clutter").
//!
//! ## What `q₂` is
//! A PDA filter (Bar-Shalom and Tse 1975) gates a 2-D position measurement
//! with the chi-square gate `νᵀS⁻¹ν ≤ g²`, `g² = −2 ln(1 − P_G)`, of volume
//! `V = π g² √det S` (`S = C P⁻ Cᵀ + R`, the innovation covariance of the
//! planned observation). The gate holds the target's detection with
//! probability `P_D·P_G` and a Poisson number, of mean `μ = λV`, of false
//! alarms uniform in it (`λ` = `detection.clutter_density`). Its update is
//!
//! ```text
//! P = P⁻ − (1 − β₀) K S Kᵀ + K (Σᵢ βᵢ νᵢνᵢᵀ − ν̄ν̄ᵀ) Kᵀ,   ν̄ = Σᵢ βᵢ νᵢ,
//! βᵢ = eᵢ / (b + Σⱼ eⱼ),  β₀ = b / (b + Σⱼ eⱼ),  eᵢ = exp(−½ νᵢᵀS⁻¹νᵢ),
//! b = λ·2π√det S·(1 − P_D P_G)/P_D = (μ/G)(1 − P_D P_G)/P_D,  G = g²/2.
//! ```
//!
//! Kershaw and Evans show that its expectation over the measurements is
//! `E[P] = P⁻ − q₂·K S Kᵀ`: a scalar fraction `q₂(P_D, P_G, λV)` of the
//! known-origin reduction `K S Kᵀ` (= `K C P⁻`, [`KalmanModel::gain_term`]),
//! which depends on nothing else. With no clutter, `q₂ = P_D·P_G` exactly;
//! it increases in `P_D` and decreases in `λV` (checked on every node of the
//! table, `tests`).
//!
//! ## How it is computed
//! In whitened coordinates `u = S^{−1/2}ν` the measurements are rotationally
//! symmetric, so `E[Σβᵢuᵢuᵢᵀ − ūūᵀ]` is a multiple of `I` and its cross terms
//! `βᵢβₖuᵢ·uₖ` vanish (flip the sign of `uₖ`); with `sᵢ = |uᵢ|²/2`,
//! `q₂ = E[Σᵢ βᵢ (1 − sᵢ(1 − βᵢ))]`. Clutter has `sᵢ` uniform on `[0, G]` and
//! the target's `s` is exponential truncated to `[0, G]`. The Slivnyak–Mecke
//! formula for the Poisson clutter, `1/D = ∫₀^∞ e^{−tD} dt`,
//! `1/D² = ∫₀^∞ t e^{−tD} dt` and the Laplace transform of the clutter's
//! `Σ eⱼ` reduce the expectation to one integral over `t` (with `a = e^{−G} = 1 − P_G`):
//!
//! ```text
//! q₂ = ∫₀^∞ e^{−bt − μΦ(t)} [T_c(t) + (1 − P_D P_G (1 − ψ(t)))·T_a(t)] dt,
//! Φ(t) = (1/G) ∫₀^G (1 − exp(−t e^{−s})) ds,        ψ(t) = e^{−ta}(1 − e^{−t P_G})/(t P_G),
//! T_c(t) = P_D [G a² e^{−ta} − J(t)],  J(t) = −∫₀^G s e^{−2s} exp(−t e^{−s}) ds,
//! T_a(t) = μ a e^{−ta}.
//! ```
//!
//! [`q2_quadrature`] evaluates it by the trapezoid rule in `ln t` (step
//! [`LOG_T_STEP`], spectrally accurate for this smooth integrand) with `Φ`
//! and `J` by composite 8-point Gauss–Legendre in `s`. At `μ = 0` it returns
//! `P_D·P_G` (the integral's value, exactly). A seeded Monte Carlo of the
//! PDA update itself, with full 4×4 matrices (`tests`), is the independent check.
//!
//! ## The table
//! The planner needs `q₂` at every pseudo-update, so [`Q2Table`] tabulates it
//! once per gate probability (process-wide cache, [`table`]; about 0.1 s) on
//! `P_D ∈ {0, 0.025, …, 1}` × `y = ln(1 + μ/MU_SCALE)` on [`MU_NODES`] equal
//! steps up to `μ = MU_MAX`, and interpolates bilinearly in `(P_D, y)`.
//! Bilinear interpolation of node values that increase in `P_D` and decrease
//! in `μ` does too, which the bnb bound needs. Beyond `MU_MAX` it holds
//! `q₂(P_D, MU_MAX)`: `q₂` tends to a positive constant there (0.04617 at
//! `P_D = 1`, `P_G = 0.99`, `μ = 10⁴` and 0.04606 at `μ = 10⁵`). Error of the table against the
//! quadrature, at every cell centre
//! for `P_G` ∈ {0.9, 0.99, 0.999} and at `μ` = 2·10⁴, 10⁵: at most
//! [`TABLE_ERROR`] = 2·10⁻³ absolute (measured 1.75·10⁻³, at `P_D` = 0.9875,
//! `P_G` = 0.999, `μ` = 1.49; `tests`). The seeded Monte Carlo of
//! the PDA update (10⁵ draws per case) agrees with the quadrature within
//! 4 standard errors (about 10⁻³).

use std::sync::{Arc, Mutex, OnceLock};

#[cfg(doc)]
use crate::estimate::kalman::KalmanModel;

/// Nodes of the `P_D` axis of [`Q2Table`] (`0, 0.025, …, 1`).
pub const PD_NODES: usize = 41;
/// Nodes of the `y = ln(1 + μ/MU_SCALE)` axis of [`Q2Table`].
pub const MU_NODES: usize = 121;
/// The scale of the `μ` axis of [`Q2Table`]: nodes dense below it, logarithmic above.
pub const MU_SCALE: f64 = 0.01;
/// The largest tabulated `μ = λV`.
pub const MU_MAX: f64 = 1e4;
/// The stated bound of the table's interpolation error (absolute).
pub const TABLE_ERROR: f64 = 2e-3;
/// Step of the trapezoid rule of [`q2_quadrature`] in `ln t`.
pub const LOG_T_STEP: f64 = 0.05;

/// `g²` of the chi-square gate of 2 degrees of freedom with probability `pg`.
#[inline]
pub fn gate_g2(pg: f64) -> f64 {
    -2.0 * (1.0 - pg).ln()
}

/// Mean false alarms in the gate, `μ = λ·π g² √det S`, for the innovation
/// covariance's determinant `det_s`.
#[inline]
pub fn clutter_in_gate(density: f64, g2: f64, det_s: f64) -> f64 {
    density * std::f64::consts::PI * g2 * det_s.max(0.0).sqrt()
}

/// `det S` of a position measurement with noise `r2·I` of a prediction `p`
/// (`S = C P Cᵀ + r²I`, the float operations of [`KalmanModel::gain_term`]).
#[inline]
pub fn innovation_det(p: &nalgebra::Matrix4<f64>, r2: f64) -> f64 {
    (p[(0, 0)] + r2) * (p[(1, 1)] + r2) - p[(0, 1)] * p[(1, 0)]
}

/// Gauss–Legendre nodes and weights on [−1, 1], 8 points.
const GL8: [(f64, f64); 4] = [
    (0.183_434_642_495_649_8, 0.362_683_783_378_362),
    (0.525_532_409_916_329, 0.313_706_645_877_887_3),
    (0.796_666_477_413_626_7, 0.222_381_034_453_374_5),
    (0.960_289_856_497_536_3, 0.101_228_536_290_376_3),
];

/// `∫₀^G f(s) ds` by composite 8-point Gauss–Legendre on panels of at most 0.25.
fn gauss_legendre(g: f64, f: impl Fn(f64) -> f64) -> f64 {
    let panels = (g / 0.25).ceil().max(1.0) as usize;
    let h = g / panels as f64;
    let mut total = 0.0;
    for p in 0..panels {
        let mid = (p as f64 + 0.5) * h;
        for &(x, w) in &GL8 {
            total += w * (f(mid - 0.5 * h * x) + f(mid + 0.5 * h * x));
        }
    }
    total * 0.5 * h
}

/// The functions of `t` of the integral (module docs) on the trapezoid
/// nodes, for one gate: they do not depend on `P_D` or `μ`.
struct Nodes {
    pg: f64,
    g: f64,
    /// Per node: `(t, Φ(t), ψ(t), G a² e^{−ta} − J(t), a e^{−ta})`.
    rows: Vec<[f64; 5]>,
}

impl Nodes {
    fn new(pg: f64, step: f64) -> Nodes {
        let g = gate_g2(pg) / 2.0;
        let a = 1.0 - pg;
        // The integrand is O(t) below e^{−30} and O(e^{−ta}) above 60/a.
        let (lo, hi) = (-30.0, g + 60f64.ln());
        let n = ((hi - lo) / step).ceil() as usize;
        let rows = (0..=n)
            .map(|i| {
                let t = (lo + i as f64 * step).exp();
                let phi = gauss_legendre(g, |s| -(-t * (-s).exp()).exp_m1()) / g;
                let j = -gauss_legendre(g, |s| s * (-2.0 * s).exp() * (-t * (-s).exp()).exp());
                let eta = (-t * a).exp();
                let psi = eta * -(-t * pg).exp_m1() / (t * pg);
                [t, phi, psi, g * a * a * eta - j, a * eta]
            })
            .collect();
        Nodes { pg, g, rows }
    }

    /// `q₂(pd, μ)` by the trapezoid rule on `ln t` (the weight `t` of `dt = t d ln t`).
    fn q2(&self, pd: f64, mu: f64, step: f64) -> f64 {
        if pd <= 0.0 {
            return 0.0;
        }
        let pdpg = pd * self.pg;
        if mu <= 0.0 {
            return pdpg;
        }
        let b = mu / self.g * (1.0 - pdpg) / pd;
        let mut sum = 0.0;
        for &[t, phi, psi, tc, ta] in &self.rows {
            let inner = pd * tc + (1.0 - pdpg * (1.0 - psi)) * mu * ta;
            sum += t * (-b * t - mu * phi).exp() * inner;
        }
        sum * step
    }
}

/// `q₂(P_D, P_G, μ)` by quadrature (module docs), with trapezoid step `step` in `ln t`.
pub fn q2_quadrature_with(pd: f64, pg: f64, mu: f64, step: f64) -> f64 {
    Nodes::new(pg, step).q2(pd, mu, step)
}

/// `q₂(P_D, P_G, μ)` by quadrature (module docs), step [`LOG_T_STEP`].
pub fn q2_quadrature(pd: f64, pg: f64, mu: f64) -> f64 {
    q2_quadrature_with(pd, pg, mu, LOG_T_STEP)
}

/// `μ` at node `i` of the `y = ln(1 + μ)` axis.
#[inline]
fn mu_node(i: usize) -> f64 {
    MU_SCALE * (i as f64 * y_step()).exp_m1()
}

#[inline]
fn y_step() -> f64 {
    (MU_MAX / MU_SCALE).ln_1p() / (MU_NODES - 1) as f64
}

/// `q₂` tabulated for one gate probability ([`q2_quadrature`] on the nodes,
/// bilinear in `(P_D, ln(1 + μ))`; module docs).
#[derive(Debug, Clone, PartialEq)]
pub struct Q2Table {
    /// The gate probability P_G.
    pub gate_probability: f64,
    /// `g²` of the gate.
    pub g2: f64,
    /// `values[i·MU_NODES + m]`: `q₂(i/20, μ_m)`.
    values: Vec<f64>,
}

impl Q2Table {
    /// Computes the table (about 1.7 k quadratures on shared nodes).
    pub fn new(pg: f64) -> Q2Table {
        let nodes = Nodes::new(pg, LOG_T_STEP);
        let mut values = Vec::with_capacity(PD_NODES * MU_NODES);
        for i in 0..PD_NODES {
            let pd = i as f64 / (PD_NODES - 1) as f64;
            for m in 0..MU_NODES {
                values.push(nodes.q2(pd, mu_node(m), LOG_T_STEP));
            }
        }
        Q2Table {
            gate_probability: pg,
            g2: gate_g2(pg),
            values,
        }
    }

    /// The node value at `P_D` index `i` and `μ` index `m`.
    pub fn node(&self, i: usize, m: usize) -> f64 {
        self.values[i * MU_NODES + m]
    }

    /// `q₂(pd, μ)`, interpolated (`pd` clamped to [0, 1], `μ` to ≥ 0).
    #[inline]
    pub fn q2(&self, pd: f64, mu: f64) -> f64 {
        let x = pd.clamp(0.0, 1.0) * (PD_NODES - 1) as f64;
        let i = (x as usize).min(PD_NODES - 2);
        let fx = x - i as f64;
        let mu = mu.max(0.0);
        let (m, fy) = if mu >= MU_MAX {
            (MU_NODES - 2, 1.0)
        } else {
            let y = (mu / MU_SCALE).ln_1p() / y_step();
            let m = (y as usize).min(MU_NODES - 2);
            (m, y - m as f64)
        };
        let v = |i: usize, m: usize| self.values[i * MU_NODES + m];
        let lo = v(i, m) + fy * (v(i, m + 1) - v(i, m));
        let hi = v(i + 1, m) + fy * (v(i + 1, m + 1) - v(i + 1, m));
        lo + fx * (hi - lo)
    }

    /// `q₂` of a planned observation: detection probability `pd`, clutter
    /// density `density` and the innovation covariance `S = C P⁻ Cᵀ + r²I` of
    /// the prediction `p` ([`innovation_det`]).
    #[inline]
    pub fn reduction(&self, pd: f64, density: f64, p: &nalgebra::Matrix4<f64>, r2: f64) -> f64 {
        self.q2(pd, clutter_in_gate(density, self.g2, innovation_det(p, r2)))
    }
}

/// The process-wide table of gate probability `pg`, computed on first use
/// (a pure function of `pg`, so the cache changes no result).
pub fn table(pg: f64) -> Arc<Q2Table> {
    static CACHE: OnceLock<Mutex<Vec<Arc<Q2Table>>>> = OnceLock::new();
    let cache = CACHE.get_or_init(|| Mutex::new(Vec::new()));
    let mut tables = cache.lock().unwrap_or_else(|e| e.into_inner());
    if let Some(t) = tables
        .iter()
        .find(|t| t.gate_probability.to_bits() == pg.to_bits())
    {
        return Arc::clone(t);
    }
    let t = Arc::new(Q2Table::new(pg));
    tables.push(Arc::clone(&t));
    t
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Matrix2, Matrix4, Vector2};
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;
    use rand_distr::{Distribution, Poisson, StandardNormal};

    #[test]
    fn no_clutter_is_detection_times_gate() {
        for pg in [0.5, 0.9, 0.99, 0.999_999] {
            for pd in [0.25, 0.6, 1.0] {
                // The integral at μ → 0 (not the shortcut at μ = 0).
                let q = q2_quadrature(pd, pg, 1e-12);
                assert!((q - pd * pg).abs() < 1e-8, "{pd} {pg}: {q}");
            }
        }
    }

    #[test]
    fn quadrature_converges() {
        for (pd, pg, mu) in [(0.9, 0.99, 0.3), (0.5, 0.9, 5.0), (1.0, 0.999, 100.0)] {
            let a = q2_quadrature_with(pd, pg, mu, LOG_T_STEP);
            let b = q2_quadrature_with(pd, pg, mu, LOG_T_STEP / 2.0);
            assert!((a - b).abs() < 1e-10, "{a} {b}");
        }
    }

    #[test]
    fn table_nodes_are_monotone() {
        for pg in [0.5, 0.9, 0.99, 0.999_999] {
            let t = Q2Table::new(pg);
            for i in 0..PD_NODES {
                for m in 0..MU_NODES {
                    let v = t.node(i, m);
                    assert!((0.0..=1.0).contains(&v), "{pg} {i} {m}: {v}");
                    if m > 0 {
                        assert!(v <= t.node(i, m - 1), "{pg} {i} {m}: μ");
                    }
                    if i > 0 {
                        assert!(v >= t.node(i - 1, m), "{pg} {i} {m}: P_D");
                    }
                }
            }
        }
    }

    #[test]
    fn table_error_is_within_the_stated_bound() {
        let mut worst: f64 = 0.0;
        let mut worst_at = (0.0, 0.0, 0.0);
        for pg in [0.9, 0.99, 0.999] {
            let t = Q2Table::new(pg);
            let nodes = Nodes::new(pg, LOG_T_STEP);
            for i in 0..PD_NODES - 1 {
                let pd = (i as f64 + 0.5) / (PD_NODES - 1) as f64;
                for m in 0..MU_NODES - 1 {
                    let mu = MU_SCALE * ((m as f64 + 0.5) * y_step()).exp_m1();
                    let err = (t.q2(pd, mu) - nodes.q2(pd, mu, LOG_T_STEP)).abs();
                    if err > worst {
                        worst = err;
                        worst_at = (pd, pg, mu);
                    }
                }
            }
            // The extrapolation beyond MU_MAX.
            for mu in [2e4, 1e5] {
                for pd in [0.25, 1.0] {
                    let err = (t.q2(pd, mu) - nodes.q2(pd, mu, LOG_T_STEP)).abs();
                    worst = worst.max(err);
                }
            }
        }
        eprintln!("largest table error {worst:e} at (P_D, P_G, μ) = {worst_at:?}");
        assert!(worst <= TABLE_ERROR, "{worst}");
    }

    /// One PDA update's covariance with full matrices: prior `p`, noise
    /// `r2·I`, clutter density `lambda`, gate `pg`, detection `pd`; the
    /// measurement draws in the innovation space (the target's `N(0, S)`,
    /// clutter uniform in the gate ellipse).
    fn pda_update(
        p: &Matrix4<f64>,
        r2: f64,
        pd: f64,
        pg: f64,
        lambda: f64,
        rng: &mut ChaCha8Rng,
    ) -> Matrix4<f64> {
        let s = p.fixed_view::<2, 2>(0, 0).into_owned() + Matrix2::identity() * r2;
        let sinv = s.try_inverse().unwrap();
        let k = p.fixed_view::<4, 2>(0, 0).into_owned() * sinv;
        let chol = s.cholesky().unwrap().l();
        let g2 = gate_g2(pg);
        let volume = std::f64::consts::PI * g2 * s.determinant().sqrt();
        let mut nus: Vec<Vector2<f64>> = Vec::new();
        if rng.random::<f64>() < pd {
            let w = Vector2::new(
                rng.sample::<f64, _>(StandardNormal),
                rng.sample::<f64, _>(StandardNormal),
            );
            if w.norm_squared() <= g2 {
                nus.push(chol * w);
            }
        }
        let count = if lambda * volume > 0.0 {
            Poisson::new(lambda * volume).unwrap().sample(rng) as usize
        } else {
            0
        };
        for _ in 0..count {
            // Uniform in the disc of radius g, mapped into the ellipse.
            let (r, th) = (
                (rng.random::<f64>() * g2).sqrt(),
                rng.random::<f64>() * std::f64::consts::TAU,
            );
            nus.push(chol * Vector2::new(r * th.cos(), r * th.sin()));
        }
        let b = lambda * std::f64::consts::TAU * s.determinant().sqrt() * (1.0 - pd * pg) / pd;
        let e: Vec<f64> = nus
            .iter()
            .map(|n| (-0.5 * (n.transpose() * sinv * n)[(0, 0)]).exp())
            .collect();
        let denom = b + e.iter().sum::<f64>();
        if nus.is_empty() || denom == 0.0 {
            return *p;
        }
        let beta: Vec<f64> = e.iter().map(|x| x / denom).collect();
        let beta0 = b / denom;
        let mut nubar = Vector2::zeros();
        let mut spread = Matrix2::zeros();
        for (n, w) in nus.iter().zip(&beta) {
            nubar += n * *w;
            spread += n * n.transpose() * *w;
        }
        spread -= nubar * nubar.transpose();
        let ksk = k * s * k.transpose();
        p - ksk * (1.0 - beta0) + k * spread * k.transpose()
    }

    #[test]
    fn monte_carlo_of_the_pda_update_agrees() {
        #[rustfmt::skip]
        let p = Matrix4::new(
            9.0, 2.0, 3.0, 0.5,
            2.0, 4.0, 0.2, 1.0,
            3.0, 0.2, 2.0, 0.1,
            0.5, 1.0, 0.1, 1.5,
        );
        let r2 = 1.5;
        let mut rng = ChaCha8Rng::seed_from_u64(24);
        let n = 100_000;
        for (pd, pg, lambda) in [
            (0.9, 0.99, 0.05),
            (0.6, 0.99, 0.5),
            (1.0, 0.9, 0.01),
            (0.8, 0.999, 0.0),
        ] {
            let s = p.fixed_view::<2, 2>(0, 0).into_owned() + Matrix2::identity() * r2;
            let ksk = p.fixed_view::<4, 2>(0, 0).into_owned()
                * s.try_inverse().unwrap()
                * p.fixed_view::<2, 4>(0, 0).into_owned();
            // q₂ along tr(K S Kᵀ): mean and standard error of the samples.
            let (mut sum, mut sum2) = (0.0, 0.0);
            for _ in 0..n {
                let post = pda_update(&p, r2, pd, pg, lambda, &mut rng);
                let q = (p - post).trace() / ksk.trace();
                sum += q;
                sum2 += q * q;
            }
            let mean = sum / n as f64;
            let se = ((sum2 / n as f64 - mean * mean) / n as f64).sqrt();
            let mu = clutter_in_gate(lambda, gate_g2(pg), innovation_det(&p, r2));
            let q = q2_quadrature(pd, pg, mu);
            let t = table(pg).q2(pd, mu);
            eprintln!("pd {pd} pg {pg} μ {mu:.3}: MC {mean:.5} ± {se:.5}, quadrature {q:.5}, table {t:.5}");
            assert!((mean - q).abs() <= 4.0 * se + 1e-9, "{mean} {se} {q}");
            assert!((t - q).abs() <= TABLE_ERROR);
        }
    }
}
