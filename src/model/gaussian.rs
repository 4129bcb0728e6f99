//! Gaussian probability masses of intervals and axis-aligned rectangles: the
//! footprint term of the MPC's *expected visibility* (`planning.visibility =
//! "expected"`, docs/MODEL-NOTES.md).
//!
//! A target whose position at step `k` is `N(m, P_xy)` (the open-loop
//! prediction, see [`crate::problem`]) lies in the footprint rectangle
//! `|x − c_x| ≤ l_x, |y − c_y| ≤ l_y` with probability `mass`; the expected
//! detection is `γ = p(z)·mass`. With `d = m − c`, `mass` is the mass of
//! `N(0, P_xy)` in `[d − l, d + l]`.
//!
//! - The position block is diagonal with every filter of this project (P0,
//!   Q and R are per axis, and covariance intersection keeps the zeros), so
//!   the mass is a product of two interval masses, [`interval_mass`].
//! - The general case (a correlated block) is the inclusion–exclusion of the
//!   bivariate normal CDF at the four corners ([`rect_mass`], [`bvn_cdf`]).
//!
//! [`interval_mass`] uses upper tails `Q(x) = ½ erfc(x/√2)`, which keep their
//! relative accuracy far out: `Q(u) − Q(v)` when the interval lies on one side
//! of 0 (`u = (|d| − l)/σ`, `v = (|d| + l)/σ`), `1 − Q(l − |d|) − Q(l + |d|)`
//! when it straddles 0. Beyond [`TAIL_CUTOFF`] standard deviations the mass is
//! 0 by definition (it is below 1e-17 there): the MPC then skips the update, and
//! a target far from every footprint costs no `erfc` at all.
//!
//! Monotonicity: the exact function is non-increasing in `|d|` and
//! non-decreasing in `l`; the floating-point one follows it up to a relative
//! rounding of a few ulps (`erfc` is accurate to < 1 ulp, and the subtraction
//! of two tails loses at most a few bits) and an absolute [`MASS_TOLERANCE`]
//! (the dropped tails beyond the cutoff). Callers that bound the mass over a
//! box take it at the nearest distance and the widest footprint and pad it by a
//! relative `1e-12` and [`MASS_TOLERANCE`], far above these errors.

use std::f64::consts::{FRAC_1_SQRT_2, PI};

/// Standard deviations beyond which [`interval_mass`] is exactly 0
/// (`Q(8.5) ≈ 9.5e-18`).
pub const TAIL_CUTOFF: f64 = 8.5;

/// Largest absolute departure of [`interval_mass`] from monotonicity: twice
/// the tail dropped at [`TAIL_CUTOFF`].
pub const MASS_TOLERANCE: f64 = 2e-17;

/// Upper tail `Q(x) = P(Z > x)` of the standard normal, `½·erfc(x/√2)`.
///
/// For `0 ≤ t = x/√2 < ERFC_RANGE` (every tail [`interval_mass`] needs) it is
/// a piecewise Chebyshev interpolant of `erfc` itself ([`ErfcTable`]: 205
/// pieces of width 1/32, degree 9, built once from `libm::erfc` at the
/// Chebyshev nodes): no `exp` and no `libm::erfc`, about a third of their
/// instructions. Relative error below 1e-14 (tested against `libm::erfc`):
/// on a piece at `t` the interpolation error is about
/// `(2t·w/2)^10 / (2^9·10!)` relative, under 1e-17 at the range's end, so what
/// remains is the rounding of Clenshaw's recurrence. Elsewhere (negative `x`,
/// or beyond the range, where `Q < 1e-18`) `libm::erfc`.
#[inline]
pub fn normal_sf(x: f64) -> f64 {
    let t = x * FRAC_1_SQRT_2;
    if (0.0..ERFC_RANGE).contains(&t) {
        0.5 * ERFC_TABLE.eval(t)
    } else {
        0.5 * libm::erfc(t)
    }
}

/// Pieces and degree of the `erfc` interpolant of [`normal_sf`].
/// The width is a power of two, so that a piece's ends and `t`'s offset in
/// its piece are exact.
pub const ERFC_PIECES: usize = 205;
pub const ERFC_DEGREE: usize = 9;
const ERFC_WIDTH: f64 = 1.0 / 32.0;
/// The interpolant covers `t ∈ [0, ERFC_RANGE)`, beyond `TAIL_CUTOFF/√2 ≈ 6.01`.
const ERFC_RANGE: f64 = ERFC_PIECES as f64 * ERFC_WIDTH;

/// Chebyshev coefficients of `erfc` on each piece of `[0, ERFC_RANGE)`,
/// piece-major: [`ERFC_COEF`], computed by the build script with `libm` (a
/// constant, so no solve pays for building it; a test rebuilds it here and
/// requires the same bits).
pub struct ErfcTable;

include!(concat!(env!("OUT_DIR"), "/erfc_table.rs"));

const ERFC_TABLE: ErfcTable = ErfcTable;

impl ErfcTable {
    /// Interpolation at the `ERFC_DEGREE + 1` Chebyshev nodes of each piece
    /// (the build script's construction, repeated for the test).
    #[cfg(test)]
    fn build() -> Vec<[f64; ERFC_DEGREE + 1]> {
        let n = ERFC_DEGREE + 1;
        (0..ERFC_PIECES)
            .map(|p| {
                let (a, b) = (p as f64 * ERFC_WIDTH, (p + 1) as f64 * ERFC_WIDTH);
                let f: Vec<f64> = (0..n)
                    .map(|k| {
                        let u = libm::cos(PI * (k as f64 + 0.5) / n as f64);
                        libm::erfc(0.5 * (a + b) + 0.5 * (b - a) * u)
                    })
                    .collect();
                let mut c = [0.0; ERFC_DEGREE + 1];
                for (j, cj) in c.iter_mut().enumerate() {
                    let sum: f64 = (0..n)
                        .map(|k| f[k] * libm::cos(PI * j as f64 * (k as f64 + 0.5) / n as f64))
                        .sum();
                    *cj = 2.0 * sum / n as f64;
                }
                c
            })
            .collect()
    }

    /// Clenshaw's recurrence on the piece holding `t` (`0 ≤ t < ERFC_RANGE`).
    #[inline]
    fn eval(&self, t: f64) -> f64 {
        let p = ((t * (1.0 / ERFC_WIDTH)) as usize).min(ERFC_PIECES - 1);
        let a = p as f64 * ERFC_WIDTH;
        let u = (t - a) * (2.0 / ERFC_WIDTH) - 1.0;
        let c = &ERFC_COEF[p];
        let (mut b1, mut b2) = (0.0, 0.0);
        for &cj in c[1..].iter().rev() {
            let b0 = 2.0 * u * b1 - b2 + cj;
            b2 = b1;
            b1 = b0;
        }
        u * b1 - b2 + 0.5 * c[0]
    }
}

/// The standard normal CDF `Φ(x)`.
#[inline]
pub fn normal_cdf(x: f64) -> f64 {
    normal_sf(-x)
}

/// Mass of `N(0, σ²)` inside `[d − half, d + half]`: symmetric in `d` (it
/// depends on `|d|` only), 0 beyond [`TAIL_CUTOFF`] standard deviations, the
/// indicator `|d| ≤ half` for `σ = 0`, and 0 for `half ≤ 0` (except the
/// degenerate point mass `σ = half = d = 0`). Clamped to `[0, 1]`.
#[inline]
pub fn interval_mass(d: f64, half: f64, sigma: f64) -> f64 {
    let a = d.abs();
    if half.is_nan() || half <= 0.0 {
        return if half == 0.0 && sigma == 0.0 && a == 0.0 {
            1.0
        } else {
            0.0
        };
    }
    if sigma.is_nan() || sigma <= 0.0 {
        return if a <= half { 1.0 } else { 0.0 };
    }
    let near = (a - half) / sigma;
    if near.is_nan() || near > TAIL_CUTOFF {
        // Also a NaN (or infinite) distance: no mass.
        return 0.0;
    }
    let far = (a + half) / sigma;
    // The farther tail is below Q(TAIL_CUTOFF) ≈ 1e-17 beyond the cutoff: dropped,
    // which saves an erfc for every well-tracked target (σ ≪ footprint).
    let far_tail = if far <= TAIL_CUTOFF {
        normal_sf(far)
    } else {
        0.0
    };
    let m = if near >= 0.0 {
        normal_sf(near) - far_tail
    } else {
        // Likewise the nearer tail of a window that holds the mean deep inside.
        let near_tail = if -near <= TAIL_CUTOFF {
            normal_sf(-near)
        } else {
            0.0
        };
        1.0 - near_tail - far_tail
    };
    m.clamp(0.0, 1.0)
}

/// Nodes and weights of the 20-point Gauss–Legendre rule on `[−1, 1]` (positive
/// half; the rule is symmetric).
const GL20: [(f64, f64); 10] = [
    (0.076_526_521_133_497_33, 0.152_753_387_130_725_85),
    (0.227_785_851_141_645_08, 0.149_172_986_472_603_75),
    (0.373_706_088_715_419_56, 0.142_096_109_318_382_05),
    (0.510_867_001_950_827_1, 0.131_688_638_449_176_63),
    (0.636_053_680_726_515, 0.118_194_531_961_518_42),
    (0.746_331_906_460_150_8, 0.101_930_119_817_240_44),
    (0.839_116_971_822_218_8, 0.083_276_741_576_704_75),
    (0.912_234_428_251_326, 0.062_672_048_334_109_06),
    (0.963_971_927_277_913_8, 0.040_601_429_800_386_94),
    (0.993_128_599_185_094_9, 0.017_614_007_139_152_12),
];

/// `P(X ≤ h, Y ≤ k)` for a standard bivariate normal with correlation `rho`.
///
/// Plackett's identity `∂Φ₂/∂ρ = φ₂(h, k; ρ)` with `ρ = sin θ` gives
/// `Φ₂(h, k; ρ) = Φ(h)Φ(k) + (1/2π) ∫₀^{asin ρ} exp(−(h² + k² − 2hk sin θ)/(2cos²θ)) dθ`
/// (the form Genz (2004) integrates for moderate `|ρ|`), evaluated here by
/// Gauss–Legendre quadrature on 8 panels (the integrand is smooth and bounded
/// by 1). For `|ρ| > 0.95` the integrand steepens near `θ = ±π/2`, so the
/// integral is taken from the other end: `Φ₂(h, k; ρ) = Φ₂(h, k; ±1) ∓
/// (1/2π) ∫_{asin ρ}^{±π/2} …`, where the integrand vanishes at `±π/2` unless
/// `h = ±k`. `ρ = ±1`: `Φ(min(h, k))` and `max(0, Φ(h) + Φ(k) − 1)`.
pub fn bvn_cdf(h: f64, k: f64, rho: f64) -> f64 {
    if rho.is_nan() {
        return f64::NAN;
    }
    BvnQuadrature::new(rho).cdf(h, k)
}

/// Which end [`bvn_cdf`] integrates from.
#[derive(Clone, Copy)]
enum BvnBranch {
    /// `|ρ| ≤ 0.95`: `Φ(h)Φ(k) + ∫₀^{asin ρ}`.
    Centre,
    /// `ρ > 0.95`: `Φ₂(h, k; 1) − ∫_{asin ρ}^{π/2}`.
    Upper,
    /// `ρ < −0.95`: `Φ₂(h, k; −1) + ∫_{−π/2}^{asin ρ}`.
    Lower,
    /// `ρ = ±1` exactly: the bound itself.
    Degenerate,
}

/// The quadrature of [`bvn_cdf`] for one correlation: `sin θ` and `cos² θ`
/// at its 320 nodes, which do not depend on `(h, k)`, so that the four
/// corners of [`rect_mass`] share them (the same operations in the same
/// order as evaluating each corner alone: the same bits).
struct BvnQuadrature {
    rho: f64,
    branch: BvnBranch,
    /// Per node pair `mid ∓ half·x`: the weight, then `sin θ` and `cos² θ`
    /// at `mid − half·x` and at `mid + half·x`.
    nodes: [[f64; 5]; 8 * GL20.len()],
    /// The panel width `w = (b − a)/8`.
    width: f64,
}

impl BvnQuadrature {
    fn new(rho: f64) -> BvnQuadrature {
        let rho = rho.clamp(-1.0, 1.0);
        let th = rho.asin();
        let (branch, a, b) = if rho >= 1.0 || rho <= -1.0 {
            (BvnBranch::Degenerate, 0.0, 0.0)
        } else if rho.abs() <= 0.95 {
            (BvnBranch::Centre, 0.0, th)
        } else if rho > 0.0 {
            (BvnBranch::Upper, th, PI / 2.0)
        } else {
            (BvnBranch::Lower, -PI / 2.0, th)
        };
        let n = 8;
        let w = (b - a) / n as f64;
        let mut nodes = [[0.0; 5]; 8 * GL20.len()];
        for i in 0..n {
            let mid = a + (i as f64 + 0.5) * w;
            let half = 0.5 * w;
            for (j, &(x, wt)) in GL20.iter().enumerate() {
                let (t0, t1) = (mid - half * x, mid + half * x);
                nodes[i * GL20.len() + j] =
                    [wt, t0.sin(), t0.cos().powi(2), t1.sin(), t1.cos().powi(2)];
            }
        }
        BvnQuadrature {
            rho,
            branch,
            nodes,
            width: w,
        }
    }

    /// `∫ exp(−(h² + k² − 2hk sin θ)/(2cos²θ)) dθ` over the branch's range.
    fn integral(&self, h: f64, k: f64) -> f64 {
        let g = |s: f64, c2: f64| {
            if c2 <= 0.0 {
                return 0.0;
            }
            (-(h * h + k * k - 2.0 * h * k * s) / (2.0 * c2)).exp()
        };
        let mut total = 0.0;
        for &[wt, s0, c0, s1, c1] in &self.nodes {
            total += wt * (g(s0, c0) + g(s1, c1));
        }
        total * 0.5 * self.width
    }

    fn cdf(&self, h: f64, k: f64) -> f64 {
        if h.is_nan() || k.is_nan() {
            return f64::NAN;
        }
        let upper = normal_cdf(h.min(k));
        // Fréchet bounds; rounding may put the lower one an ulp above the upper.
        let lower = (normal_cdf(h) - normal_sf(k)).max(0.0).min(upper);
        let v = match self.branch {
            BvnBranch::Degenerate if self.rho >= 1.0 => return upper,
            BvnBranch::Degenerate => return lower,
            BvnBranch::Centre => normal_cdf(h) * normal_cdf(k) + self.integral(h, k) / (2.0 * PI),
            BvnBranch::Upper => upper - self.integral(h, k) / (2.0 * PI),
            BvnBranch::Lower => lower + self.integral(h, k) / (2.0 * PI),
        };
        v.clamp(lower, upper)
    }
}

/// Mass of `N(0, [[σx², sxy], [sxy, σy²]])` inside
/// `[dx − lx, dx + lx] × [dy − ly, dy + ly]` (`sx`, `sy` the standard
/// deviations, `sxy` the covariance). With `sxy = 0` it is the product of the
/// two [`interval_mass`]es (bit for bit); otherwise the inclusion–exclusion of
/// [`bvn_cdf`] over the standardised corners, clamped to `[0, min(marginals)]`
/// so that either marginal bounds it from above.
#[allow(clippy::too_many_arguments)]
pub fn rect_mass(dx: f64, dy: f64, lx: f64, ly: f64, sx: f64, sy: f64, sxy: f64) -> f64 {
    let mx = interval_mass(dx, lx, sx);
    let my = interval_mass(dy, ly, sy);
    if sxy == 0.0 || !(sx > 0.0 && sy > 0.0) {
        return mx * my;
    }
    if mx == 0.0 || my == 0.0 {
        return 0.0;
    }
    let rho = (sxy / (sx * sy)).clamp(-1.0, 1.0);
    // Corners of the rectangle of X − d in standard units: X ∈ [d − l, d + l]
    // for X ~ N(0, σ²) ⇔ Z = X/σ ∈ [(d − l)/σ, (d + l)/σ].
    let (x0, x1) = ((dx - lx) / sx, (dx + lx) / sx);
    let (y0, y1) = ((dy - ly) / sy, (dy + ly) / sy);
    let q = BvnQuadrature::new(rho);
    let f = |a: f64, b: f64| q.cdf(a, b);
    let m = f(x1, y1) - f(x0, y1) - f(x1, y0) + f(x0, y0);
    m.clamp(0.0, mx.min(my))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// `∫_a^b f` by 20-point Gauss–Legendre on `n` equal panels.
    fn gauss_legendre(f: impl Fn(f64) -> f64, a: f64, b: f64, n: usize) -> f64 {
        let w = (b - a) / n as f64;
        let mut total = 0.0;
        for i in 0..n {
            let mid = a + (i as f64 + 0.5) * w;
            let half = 0.5 * w;
            for &(x, wt) in &GL20 {
                total += wt * (f(mid - half * x) + f(mid + half * x));
            }
        }
        total * 0.5 * w
    }

    /// [`bvn_cdf`] as it was before its nodes were shared: each corner its own
    /// quadrature.
    fn bvn_cdf_one_corner(h: f64, k: f64, rho: f64) -> f64 {
        if h.is_nan() || k.is_nan() || rho.is_nan() {
            return f64::NAN;
        }
        let rho = rho.clamp(-1.0, 1.0);
        let upper = normal_cdf(h.min(k));
        let lower = (normal_cdf(h) - normal_sf(k)).max(0.0).min(upper);
        if rho >= 1.0 {
            return upper;
        }
        if rho <= -1.0 {
            return lower;
        }
        let integrand = |t: f64| {
            let (s, c2) = (t.sin(), t.cos().powi(2));
            if c2 <= 0.0 {
                return 0.0;
            }
            (-(h * h + k * k - 2.0 * h * k * s) / (2.0 * c2)).exp()
        };
        let th = rho.asin();
        let v = if rho.abs() <= 0.95 {
            normal_cdf(h) * normal_cdf(k) + gauss_legendre(integrand, 0.0, th, 8) / (2.0 * PI)
        } else if rho > 0.0 {
            upper - gauss_legendre(integrand, th, PI / 2.0, 8) / (2.0 * PI)
        } else {
            lower + gauss_legendre(integrand, -PI / 2.0, th, 8) / (2.0 * PI)
        };
        v.clamp(lower, upper)
    }

    #[test]
    fn shared_nodes_give_the_same_bits_as_one_quadrature_per_corner() {
        let mut state = 0x2545_f491_4f6c_dd1d_u64;
        let mut uniform = move || {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            (state >> 11) as f64 / (1u64 << 53) as f64
        };
        let specials = [
            -1.0, -0.999, -0.96, -0.95, -0.3, 0.0, 0.3, 0.95, 0.96, 0.999, 1.0,
        ];
        for i in 0..20_000 {
            let rho = if i < specials.len() {
                specials[i]
            } else {
                2.0 * uniform() - 1.0
            };
            let (h, k) = (8.0 * uniform() - 4.0, 8.0 * uniform() - 4.0);
            let (a, b) = (bvn_cdf(h, k, rho), bvn_cdf_one_corner(h, k, rho));
            assert_eq!(
                a.to_bits(),
                b.to_bits(),
                "h {h} k {k} rho {rho}: {a} vs {b}"
            );
        }
    }

    /// `∫ density` over `[lo, hi]` by composite Simpson with `n` panels.
    fn simpson(f: impl Fn(f64) -> f64, lo: f64, hi: f64, n: usize) -> f64 {
        let h = (hi - lo) / n as f64;
        let mut s = f(lo) + f(hi);
        for i in 1..n {
            s += f(lo + i as f64 * h) * if i % 2 == 1 { 4.0 } else { 2.0 };
        }
        s * h / 3.0
    }

    fn density(x: f64, sigma: f64) -> f64 {
        (-0.5 * (x / sigma).powi(2)).exp() / (sigma * (2.0 * PI).sqrt())
    }

    #[test]
    fn tails_at_known_values() {
        let cases = [
            (0.0, 0.5),
            (1.0, 0.158_655_253_931_457_05),
            (5.0, 2.866_515_718_791_939e-7),
            (10.0, 7.619_853_024_160_527e-24),
            (-3.0, 0.998_650_101_968_369_9),
        ];
        for (x, q) in cases {
            assert!(
                (normal_sf(x) - q).abs() <= 1e-14 * q,
                "Q({x}) = {}",
                normal_sf(x)
            );
        }
    }

    #[test]
    fn erfc_table_is_its_construction() {
        assert_eq!(ErfcTable::build(), ERFC_COEF.to_vec());
    }

    #[test]
    fn fast_tail_matches_libm() {
        let mut worst = 0.0f64;
        for i in 0..=200_000 {
            let x = i as f64 * (TAIL_CUTOFF + 0.5) / 200_000.0;
            let want = 0.5 * libm::erfc(x * FRAC_1_SQRT_2);
            let got = normal_sf(x);
            worst = worst.max((got - want).abs() / want);
        }
        assert!(worst < 1e-14, "largest relative error {worst:e}");
        // Monotone up to rounding (the bounds pad by a relative 1e-12),
        // across the pieces' joins too.
        let mut last = 1.0;
        for i in 0..=200_000 {
            let q = normal_sf(i as f64 * 9.0 / 200_000.0);
            assert!(q <= last * (1.0 + 1e-14));
            last = q;
        }
    }

    #[test]
    fn interval_mass_matches_integration() {
        for &sigma in &[0.05, 0.3, 1.0, 4.0, 30.0] {
            for &half in &[0.01, 0.5, 4.4, 6.7, 20.0] {
                for &d in &[0.0, 0.2, 3.0, 6.0, 15.0, -7.5] {
                    let want = simpson(|x| density(x, sigma), d - half, d + half, 20_000);
                    let got = interval_mass(d, half, sigma);
                    let near = (d.abs() - half) / sigma;
                    if near > TAIL_CUTOFF {
                        assert_eq!(got, 0.0);
                        assert!(want < 1e-16);
                    } else {
                        assert!(
                            (got - want).abs() <= 1e-11 * want.max(1e-300) + 1e-15,
                            "σ {sigma} l {half} d {d}: {got} vs {want}"
                        );
                    }
                }
            }
        }
    }

    #[test]
    fn interval_mass_is_symmetric_monotone_and_degenerate_safe() {
        for &sigma in &[0.1, 1.0, 7.0] {
            let mut last = f64::INFINITY;
            for i in 0..4000 {
                let d = i as f64 * 0.01;
                let m = interval_mass(d, 4.4, sigma);
                assert_eq!(m, interval_mass(-d, 4.4, sigma));
                assert!(m <= last * (1.0 + 1e-14), "σ {sigma} d {d}: {m} > {last}");
                last = m;
            }
            let mut last = 0.0;
            for i in 0..4000 {
                let half = i as f64 * 0.01;
                let m = interval_mass(10.0, half, sigma);
                assert!(m >= last * (1.0 - 1e-14), "σ {sigma} l {half}");
                last = m;
            }
        }
        assert_eq!(interval_mass(1.0, 2.0, 0.0), 1.0);
        assert_eq!(interval_mass(3.0, 2.0, 0.0), 0.0);
        assert_eq!(interval_mass(0.0, 0.0, 0.0), 1.0);
        assert_eq!(interval_mass(0.0, -1.0, 1.0), 0.0);
        assert_eq!(interval_mass(f64::NAN, 1.0, 1.0), 0.0);
        assert_eq!(interval_mass(f64::INFINITY, 1.0, 1.0), 0.0);
        assert!((interval_mass(0.0, f64::INFINITY, 1.0) - 1.0).abs() < 1e-15);
    }

    #[test]
    fn bivariate_cdf_identities() {
        for &(h, k) in &[(0.0, 0.0), (0.5, -1.0), (-2.0, 1.5), (3.0, 2.0)] {
            assert!((bvn_cdf(h, k, 0.0) - normal_cdf(h) * normal_cdf(k)).abs() < 1e-15);
            for &rho in &[-0.99, -0.6, 0.3, 0.97] {
                assert!((bvn_cdf(h, k, rho) - bvn_cdf(k, h, rho)).abs() < 1e-14);
            }
            assert_eq!(bvn_cdf(h, k, 1.0), normal_cdf(h.min(k)));
        }
        for &rho in &[-0.999f64, -0.9, -0.5, 0.0, 0.4, 0.93, 0.999] {
            let want = 0.25 + rho.asin() / (2.0 * PI);
            assert!((bvn_cdf(0.0, 0.0, rho) - want).abs() < 1e-13, "ρ {rho}");
        }
    }

    #[test]
    fn bivariate_cdf_matches_integration() {
        // Φ₂(h, k; ρ) = ∫_{−∞}^{h} φ(x) Φ((k − ρx)/√(1 − ρ²)) dx.
        for &(h, k, rho) in &[
            (0.3f64, -0.7f64, 0.5f64),
            (1.2, 0.4, -0.8),
            (-0.5, 1.0, 0.96),
            (0.8, 0.9, -0.97),
        ] {
            let s: f64 = (1.0 - rho * rho).sqrt();
            let want = simpson(
                |x| density(x, 1.0) * normal_cdf((k - rho * x) / s),
                -12.0,
                h,
                200_000,
            );
            let got = bvn_cdf(h, k, rho);
            assert!(
                (got - want).abs() < 1e-10,
                "({h}, {k}, {rho}): {got} vs {want}"
            );
        }
    }

    #[test]
    fn rectangle_mass_general_and_diagonal() {
        // Diagonal: the product, bit for bit.
        let p = rect_mass(1.0, -2.0, 3.0, 2.0, 2.0, 1.0, 0.0);
        assert_eq!(
            p,
            interval_mass(1.0, 3.0, 2.0) * interval_mass(-2.0, 2.0, 1.0)
        );
        // A tiny correlation is continuous with the product.
        let q = rect_mass(1.0, -2.0, 3.0, 2.0, 2.0, 1.0, 1e-9);
        assert!((p - q).abs() < 1e-8, "{p} {q}");
        // A correlated case against a 2-D integration of the density.
        let (sxx, sxy, syy) = (2.0, 1.2, 1.5);
        let det: f64 = sxx * syy - sxy * sxy;
        let dens = |x: f64, y: f64| {
            let q = (syy * x * x - 2.0 * sxy * x * y + sxx * y * y) / det;
            (-0.5 * q).exp() / (2.0 * PI * det.sqrt())
        };
        let (dx, dy, lx, ly) = (0.7, -0.4, 1.5, 1.0);
        let want = simpson(
            |x| simpson(|y| dens(x, y), dy - ly, dy + ly, 400),
            dx - lx,
            dx + lx,
            400,
        );
        let got = rect_mass(dx, dy, lx, ly, sxx.sqrt(), syy.sqrt(), sxy);
        assert!((got - want).abs() < 1e-9, "{got} vs {want}");
        assert!(
            got <= interval_mass(dx, lx, sxx.sqrt()) && got <= interval_mass(dy, ly, syy.sqrt())
        );
        assert!((0.0..=1.0).contains(&rect_mass(50.0, 0.0, 1.0, 1.0, 1.0, 1.0, 0.9)));
        // Near-coincident Fréchet bounds (found by the bnb property test) never panic.
        for &(h, k) in &[(-6.4, -6.40001), (-7.9, -7.9), (6.0, 6.0)] {
            for &rho in &[-0.99, 0.999, 1.0 - 1e-12] {
                assert!(bvn_cdf(h, k, rho).is_finite());
            }
        }
    }
}
