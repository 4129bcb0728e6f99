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
/// For `1.25 ≤ t = x/√2 < 6.4` (the far half of the tails used here) it is
/// `½·e^{−t²}·erfcx(t)` with the scaled complementary error function `erfcx`
/// (smooth, between 0.09 and 0.4 there) from a piecewise Chebyshev
/// interpolant ([`ERFCX_COEF`], built from `libm::erfc` at the Chebyshev
/// nodes by [`erfcx_coefficients`]): one `exp` instead of the two `libm::erfc`
/// spends there. Relative error below 1e-14 (tested against `libm::erfc`;
/// `e^{−t²}` rounds with a relative error of at most `t²·ε`). Elsewhere
/// `libm::erfc`, which needs no `exp` below 1.25.
#[inline]
pub fn normal_sf(x: f64) -> f64 {
    let t = x * FRAC_1_SQRT_2;
    if (ERFCX_FROM..ERFCX_RANGE).contains(&t) {
        0.5 * libm::exp(-t * t) * erfcx_eval(&ERFCX_COEF, t)
    } else {
        0.5 * libm::erfc(t)
    }
}

/// Pieces and degree of the `erfcx` interpolant of [`normal_sf`].
pub const ERFCX_PIECES: usize = 16;
pub const ERFCX_DEGREE: usize = 12;
/// The interpolant covers `t ∈ [0, ERFCX_RANGE)` (beyond `TAIL_CUTOFF/√2`)
/// and is used from `ERFCX_FROM` on.
const ERFCX_RANGE: f64 = 6.4;
const ERFCX_FROM: f64 = 1.25;

type ErfcxCoef = [[f64; ERFCX_DEGREE + 1]; ERFCX_PIECES];

/// Chebyshev coefficients of `erfcx` on each piece of `[0, ERFCX_RANGE)`:
/// interpolation at the Chebyshev nodes of `libm::erfc(t)·libm::exp(t²)`.
/// [`ERFCX_COEF`] is its output (a test checks it bit for bit).
#[cfg_attr(not(test), allow(dead_code))]
fn erfcx_coefficients() -> ErfcxCoef {
    use std::f64::consts::PI;
    let n = ERFCX_DEGREE + 1;
    let w = ERFCX_RANGE / ERFCX_PIECES as f64;
    let mut coef = [[0.0; ERFCX_DEGREE + 1]; ERFCX_PIECES];
    for (p, c) in coef.iter_mut().enumerate() {
        let (a, b) = (p as f64 * w, (p + 1) as f64 * w);
        let f: Vec<f64> = (0..n)
            .map(|k| {
                let u = libm::cos(PI * (k as f64 + 0.5) / n as f64);
                let t = 0.5 * (a + b) + 0.5 * (b - a) * u;
                libm::erfc(t) * libm::exp(t * t)
            })
            .collect();
        for (j, cj) in c.iter_mut().enumerate() {
            let sum: f64 = (0..n)
                .map(|k| f[k] * libm::cos(PI * j as f64 * (k as f64 + 0.5) / n as f64))
                .sum();
            *cj = 2.0 * sum / n as f64;
        }
    }
    coef
}

/// Clenshaw's recurrence on the piece holding `t` (`0 ≤ t < ERFCX_RANGE`).
#[inline]
fn erfcx_eval(coef: &ErfcxCoef, t: f64) -> f64 {
    let w = ERFCX_RANGE / ERFCX_PIECES as f64;
    let p = ((t / w) as usize).min(ERFCX_PIECES - 1);
    let a = p as f64 * w;
    let u = (2.0 * (t - a) - w) / w;
    let c = &coef[p];
    let (mut b1, mut b2) = (0.0, 0.0);
    for &cj in c[1..].iter().rev() {
        let b0 = 2.0 * u * b1 - b2 + cj;
        b2 = b1;
        b1 = b0;
    }
    u * b1 - b2 + 0.5 * c[0]
}

/// The output of [`erfcx_coefficients`]
/// (`PRINT_ERFCX=1 cargo test --lib erfcx_table -- --nocapture` prints it).
#[rustfmt::skip]
const ERFCX_COEF: ErfcxCoef = [
    [1.644299802136725, -0.1636867336627122, 0.013187018379184097, -0.0009161539671351804, 5.6804827142542536e-5, -3.211488324418054e-6, 1.679930238166568e-7, -8.217838597646987e-9, 3.789744244915465e-10, -1.6580361015773912e-11, 6.912077747773975e-13, -2.674356462779752e-14, 1.2297855042001734e-15],
    [1.1477098212520163, -0.09048142208473438, 0.006069689294954345, -0.00036119706076413846, 1.954161275277486e-5, -9.768768829751741e-7, 4.564109311002194e-8, -2.010088249694884e-9, 8.400125039997874e-11, -3.3483984815610222e-12, 1.2759451614932423e-13, -4.11209527966933e-15, 2.7115062332191325e-16],
    [0.8613873818047847, -0.055121116624370345, 0.0031176993506206218, -0.00016013181933115773, 7.598692324942787e-6, -3.3714172295798215e-7, 1.4109537222344999e-8, -5.607378920165965e-10, 2.1274614548671113e-11, -7.738339883408466e-13, 2.680761595614128e-14, -4.718447854656915e-16, 1.1956247957501685e-16],
    [0.6809821836558154, -0.03621376242691631, 0.0017508270745797759, -7.831989892350164e-5, 3.2808059349840834e-6, -1.2982735350023452e-7, 4.885591461304491e-9, -1.757537107302745e-10, 6.0696063559799556e-12, -2.018598963196347e-13, 6.31119088613839e-15, 1.2383256813126746e-16, 7.899663829063614e-17],
    [0.559231332949312, -0.02523702477437994, 0.0010571174592169342, -4.157818879014529e-5, 1.548486999676417e-6, -5.495593750156539e-8, 1.8679236448202974e-9, -6.1051061642012e-11, 1.9251267247000214e-12, -5.867101676288327e-14, 1.5607173673095951e-15, 2.113693835344048e-16, 3.736327486719277e-17],
    [0.472538592400447, -0.018424809053936245, 0.0006771200939670404, -2.3636569688793957e-5, 7.883502974699479e-7, -2.5239877423131564e-8, 7.786101336320755e-10, -2.3214784795354805e-11, 6.707113497073946e-13, -1.8814010178840152e-14, 3.7790283722817827e-16, 2.220446049250313e-16, 9.073938182032529e-17],
    [0.40813619830456227, -0.01396068474582676, 0.00045527952847869744, -1.4230231437676408e-5, 4.280825757421511e-7, -1.2436691680768501e-8, 3.4992279586741293e-10, -9.557905748909416e-12, 2.539656519272827e-13, -6.52042522539467e-15, 8.113168256876143e-17, 2.1884203850784337e-16, 2.935685882422289e-17],
    [0.35863914820542286, -0.010901393559891363, 0.00031866836683964046, -8.991362954547687e-6, 2.456133490523162e-7, -6.511985190398989e-9, 1.6793422208394304e-10, -4.220085819256907e-12, 1.0345143545228333e-13, -2.44889578700972e-15, 4.483592984063132e-17, 1.7400610866721203e-16, 7.045646117813493e-17],
    [0.31953176749859163, -0.00872547605170146, 0.00023066674624308773, -5.9188419045525394e-6, 1.4774118888966498e-7, -3.5941664986096975e-9, 8.535616657923129e-11, -1.9816178612549387e-12, 4.503448895849697e-14, -1.014146032109518e-15, 7.472654973438553e-18, 1.6439840941564819e-16, 4.056584128438072e-17],
    [0.2879210384864806, -0.00712888397015623, 0.0001717668716976249, -4.035055719843793e-6, 9.25681350845313e-8, -2.076797285426142e-9, 4.5623778259613785e-11, -9.82453434845026e-13, 2.081454666744356e-14, -4.355490327375614e-16, -6.938893903907228e-17, 1.793437193625253e-16, 2.455300919844096e-17],
    [0.26187892871569607, -0.005926064868981276, 0.00013103210973922726, -2.8349248560065854e-6, 6.008851433092488e-8, -1.2491095465664377e-9, 2.5491230920976066e-11, -5.110911693861908e-13, 1.0034708107188915e-14, -1.6226336513752287e-16, -6.191628406563373e-17, 1.6866849797189877e-16, 2.6688053476566264e-18],
    [0.2400765449298075, -0.004999244749948284, 0.00010205289073279726, -2.0444102198134373e-6, 4.022902080048373e-8, -7.782252598752793e-10, 1.4811427725328705e-11, -2.7751519031500474e-13, 5.1219712232225974e-15, -9.500947037657589e-17, -4.910601839688192e-17, 1.6760097583283613e-16, 1.3610907273048794e-17],
    [0.22157106892336295, -0.004271080330092752, 8.092439359719688e-5, -1.5082922977207079e-6, 2.767389198995355e-8, -5.001722390963491e-10, 8.910393790328132e-12, -1.5652650116220019e-13, 2.7627472958941394e-15, -4.8038496257819275e-17, -5.124106267500723e-17, 8.86043375422e-17, 7.392590813008854e-17],
    [0.20567661896499578, -0.0036892474309081023, 6.518541702270022e-5, -1.1352500939865173e-6, 1.9498756980835125e-8, -3.304628066917832e-10, 5.528976849005902e-12, -9.133292412964413e-14, 1.4614378083767685e-15, 8.540177112501205e-18, -2.241796492031566e-17, 6.618637262188433e-17, -2.1884203850784335e-17],
    [0.19188319635305337, -0.003217411855776513, 5.323738226324541e-5, -8.697162479173097e-7, 1.4034077220849749e-8, -2.2377722538239417e-10, 3.527208439854016e-12, -5.4958174763223375e-14, 7.611432851516698e-16, -7.472654973438553e-18, 7.472654973438553e-18, 7.526031080391687e-17, -8.033104096446445e-17],
    [0.17980422396806134, -0.002829754559038282, 4.401395655845297e-5, -6.768490765832832e-7, 1.0294580245954284e-8, -1.549123244212106e-10, 2.3068747766731034e-12, -3.4024065616204796e-14, 6.074200971266481e-16, 5.764619550938313e-17, -1.0675221390626506e-17, 6.992270010860361e-17, 3.3893827915239157e-17],
];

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
    if h.is_nan() || k.is_nan() || rho.is_nan() {
        return f64::NAN;
    }
    let rho = rho.clamp(-1.0, 1.0);
    let upper = normal_cdf(h.min(k));
    // Fréchet bounds; rounding may put the lower one an ulp above the upper.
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
    let f = |a: f64, b: f64| bvn_cdf(a, b, rho);
    let m = f(x1, y1) - f(x0, y1) - f(x1, y0) + f(x0, y0);
    m.clamp(0.0, mx.min(my))
}

#[cfg(test)]
mod tests {
    use super::*;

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
    fn erfcx_table_is_its_construction() {
        let built = erfcx_coefficients();
        if std::env::var("PRINT_ERFCX").is_ok() {
            for row in &built {
                println!("    {row:?},");
            }
        }
        assert_eq!(built, ERFCX_COEF);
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
        // across the switch at t = 1.25 too.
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
