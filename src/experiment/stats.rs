//! Statistics for experiment reports (REPORTING.md "Metrics"): means with
//! seeded percentile-bootstrap confidence intervals, paired ratios, the shifted
//! geometric mean of solve times and performance-profile ratios.
//!
//! Every bootstrap draws its resamples from a ChaCha8 stream seeded with
//! [`crate::rng::derive_seed`] of a fixed master and a label naming the
//! quantity, so a report computed twice from the same rows prints the same
//! intervals on any machine.

use rand::Rng;

use crate::metrics::quantile_sorted;
use crate::rng::{derive_seed, stream_rng};

/// Bootstrap resamples used by the reports.
pub const RESAMPLES: usize = 2000;
/// Master seed of every report bootstrap (the label varies per quantity).
pub const BOOTSTRAP_MASTER: u64 = 0x0B00_7575;
/// Default shift of the shifted geometric mean of solve times: 1 ms, in µs.
pub const DEFAULT_SHIFT_US: f64 = 1000.0;

/// An estimate with a two-sided 95 % confidence interval (defined with the
/// claims that read it, [`crate::report::claims`]).
pub use crate::report::claims::Ci;

/// Arithmetic mean (`NaN` when empty).
pub fn mean(x: &[f64]) -> f64 {
    if x.is_empty() {
        f64::NAN
    } else {
        x.iter().sum::<f64>() / x.len() as f64
    }
}

/// Shifted geometric mean `exp(mean(ln(t + sh))) − sh` (REPORTING.md); `NaN` when empty.
pub fn shifted_geomean(t: &[f64], shift: f64) -> f64 {
    if t.is_empty() {
        return f64::NAN;
    }
    let s: f64 = t.iter().map(|&x| (x + shift).ln()).sum();
    (s / t.len() as f64).exp() - shift
}

/// Percentile bootstrap of a statistic of resampled indices `0..n`.
///
/// `stat` receives the resampled index list (length `n`) and returns the
/// statistic; non-finite resample statistics are ignored.
fn bootstrap(n: usize, label: &str, stat: impl Fn(&[usize]) -> f64) -> Ci {
    if n == 0 {
        return Ci::none();
    }
    let all: Vec<usize> = (0..n).collect();
    let estimate = stat(&all);
    if n == 1 {
        return Ci {
            estimate,
            lo: estimate,
            hi: estimate,
        };
    }
    let mut rng = stream_rng(derive_seed(BOOTSTRAP_MASTER, label));
    let mut idx = vec![0usize; n];
    let mut stats = Vec::with_capacity(RESAMPLES);
    for _ in 0..RESAMPLES {
        for slot in idx.iter_mut() {
            *slot = rng.random_range(0..n);
        }
        let s = stat(&idx);
        if s.is_finite() {
            stats.push(s);
        }
    }
    if stats.is_empty() {
        return Ci {
            estimate,
            lo: f64::NAN,
            hi: f64::NAN,
        };
    }
    stats.sort_by(f64::total_cmp);
    Ci {
        estimate,
        lo: quantile_sorted(&stats, 0.025),
        hi: quantile_sorted(&stats, 0.975),
    }
}

/// Mean of `x` with a 95 % percentile-bootstrap interval; `label` seeds the resampling.
pub fn mean_ci(x: &[f64], label: &str) -> Ci {
    bootstrap(x.len(), label, |idx| {
        idx.iter().map(|&i| x[i]).sum::<f64>() / idx.len() as f64
    })
}

/// Paired ratio of means `mean(a) / mean(b)` (pairs `(a_i, b_i)` resampled together).
pub fn ratio_of_means_ci(a: &[f64], b: &[f64], label: &str) -> Ci {
    let n = a.len().min(b.len());
    bootstrap(n, label, |idx| {
        let sa: f64 = idx.iter().map(|&i| a[i]).sum();
        let sb: f64 = idx.iter().map(|&i| b[i]).sum();
        sa / sb
    })
}

/// Paired reduction of the median, `1 − median(to)/median(from)`, with a
/// 95 % percentile-bootstrap interval (pairs `(from_i, to_i)` resampled
/// together; non-finite members are left out of each median).
pub fn median_reduction_ci(from: &[f64], to: &[f64], label: &str) -> Ci {
    let n = from.len().min(to.len());
    let median_of = |x: &[f64], idx: &[usize]| {
        let mut v: Vec<f64> = idx
            .iter()
            .map(|&i| x[i])
            .filter(|v| v.is_finite())
            .collect();
        v.sort_by(f64::total_cmp);
        quantile_sorted(&v, 0.5)
    };
    bootstrap(n, label, |idx| {
        1.0 - median_of(to, idx) / median_of(from, idx)
    })
}

/// Paired difference of means `mean(a) − mean(b)` with a 95 %
/// percentile-bootstrap interval (pairs `(a_i, b_i)` resampled together).
pub fn mean_difference_ci(a: &[f64], b: &[f64], label: &str) -> Ci {
    let n = a.len().min(b.len());
    bootstrap(n, label, |idx| {
        idx.iter().map(|&i| a[i] - b[i]).sum::<f64>() / idx.len() as f64
    })
}

/// Paired geometric mean of the ratios `a_i / b_i`; pairs with a non-positive
/// or non-finite member are left out.
pub fn geomean_ratio_ci(a: &[f64], b: &[f64], label: &str) -> Ci {
    let logs: Vec<f64> = a
        .iter()
        .zip(b)
        .filter(|(x, y)| x.is_finite() && y.is_finite() && **x > 0.0 && **y > 0.0)
        .map(|(x, y)| (x / y).ln())
        .collect();
    let ci = mean_ci(&logs, label);
    Ci {
        estimate: ci.estimate.exp(),
        lo: ci.lo.exp(),
        hi: ci.hi.exp(),
    }
}

/// Performance-profile ratios (Dolan–Moré): for each problem `p` (a row of
/// `times[p][s]`, `None` = failure), `r = t / min_s t`, failures `∞`. Returns
/// one ratio list per solver. A problem every solver failed gives `∞` to all.
pub fn profile_ratios(times: &[Vec<Option<f64>>], n_solvers: usize) -> Vec<Vec<f64>> {
    let mut out = vec![Vec::with_capacity(times.len()); n_solvers];
    for row in times {
        let best = row
            .iter()
            .flatten()
            .copied()
            .filter(|t| t.is_finite())
            .fold(f64::INFINITY, f64::min);
        for (s, ratios) in out.iter_mut().enumerate() {
            let r = match row.get(s).copied().flatten() {
                Some(t) if t.is_finite() && best.is_finite() => {
                    if best > 0.0 {
                        t / best
                    } else if t > 0.0 {
                        f64::INFINITY
                    } else {
                        1.0
                    }
                }
                _ => f64::INFINITY,
            };
            ratios.push(r);
        }
    }
    out
}

/// Quantiles at `(k + 0.5) / m`, `k = 0..m`, of a sample given as a histogram
/// with `width`-wide bins (value of bin `b` = its centre): a compact stand-in
/// for a large sample when drawing its empirical CDF.
pub fn histogram_quantiles(bins: &[(usize, u64)], width: f64, m: usize) -> Vec<f64> {
    let total: u64 = bins.iter().map(|b| b.1).sum();
    if total == 0 || m == 0 {
        return Vec::new();
    }
    let mut sorted = bins.to_vec();
    sorted.sort_unstable();
    let mut out = Vec::with_capacity(m);
    let mut it = sorted.iter();
    let mut cum = 0u64;
    let mut current: Option<&(usize, u64)> = None;
    for k in 0..m {
        // Rank (1-based) of the quantile in the pooled sample.
        let rank = (((k as f64 + 0.5) / m as f64) * total as f64)
            .ceil()
            .max(1.0) as u64;
        while cum < rank {
            match it.next() {
                Some(b) => {
                    cum += b.1;
                    current = Some(b);
                }
                None => break,
            }
        }
        if let Some(b) = current {
            out.push((b.0 as f64 + 0.5) * width);
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shifted_geomean_matches_hand_value() {
        // exp((ln 2 + ln 8)/2) − 0 = 4.
        assert!((shifted_geomean(&[2.0, 8.0], 0.0) - 4.0).abs() < 1e-12);
        // Shift 1: exp((ln 2 + ln 10)/2) − 1 = sqrt(20) − 1.
        assert!((shifted_geomean(&[1.0, 9.0], 1.0) - (20f64.sqrt() - 1.0)).abs() < 1e-12);
        assert!(shifted_geomean(&[], 1.0).is_nan());
    }

    #[test]
    fn bootstrap_is_seeded_and_brackets_the_mean() {
        let x: Vec<f64> = (0..50).map(|i| (i * 7 % 13) as f64).collect();
        let a = mean_ci(&x, "t");
        let b = mean_ci(&x, "t");
        assert_eq!(a, b);
        assert!(a.lo < a.estimate && a.estimate < a.hi, "{a:?}");
        assert!((a.estimate - mean(&x)).abs() < 1e-12);
        let c = mean_ci(&x, "other label");
        assert_ne!(a.lo, c.lo);
    }

    #[test]
    fn constant_sample_has_a_degenerate_interval() {
        let ci = mean_ci(&[3.0; 10], "c");
        assert_eq!((ci.estimate, ci.lo, ci.hi), (3.0, 3.0, 3.0));
    }

    #[test]
    fn paired_ratios() {
        let a = [2.0, 4.0, 8.0];
        let b = [1.0, 2.0, 4.0];
        let r = ratio_of_means_ci(&a, &b, "r");
        assert!((r.estimate - 2.0).abs() < 1e-12 && (r.lo - 2.0).abs() < 1e-12);
        let g = geomean_ratio_ci(&a, &b, "g");
        assert!((g.estimate - 2.0).abs() < 1e-12 && (g.hi - 2.0).abs() < 1e-12);
    }

    #[test]
    fn paired_median_reduction_and_difference() {
        // to = from / 10 on every pair: the median falls by 90 % in every resample.
        let from: Vec<f64> = (1..=40).map(|i| i as f64).collect();
        let to: Vec<f64> = from.iter().map(|x| x / 10.0).collect();
        let r = median_reduction_ci(&from, &to, "t");
        assert!((r.estimate - 0.9).abs() < 1e-12 && (r.lo - 0.9).abs() < 1e-12);
        assert!((r.hi - 0.9).abs() < 1e-12);
        // A paired difference that is 1 on half the pairs and 0 on the rest.
        let a: Vec<f64> = (0..40).map(|i| (i % 2) as f64).collect();
        let b = vec![0.0; 40];
        let d = mean_difference_ci(&a, &b, "d");
        assert!((d.estimate - 0.5).abs() < 1e-12);
        assert!(
            d.lo < 0.5 && d.hi > 0.5 && d.lo > 0.2 && d.hi < 0.8,
            "{d:?}"
        );
        assert_eq!(d, mean_difference_ci(&a, &b, "d"));
    }

    #[test]
    fn profile_ratios_put_failures_at_infinity() {
        let t = vec![vec![Some(2.0), Some(4.0)], vec![None, Some(3.0)]];
        let r = profile_ratios(&t, 2);
        assert_eq!(r[0], vec![1.0, f64::INFINITY]);
        assert_eq!(r[1], vec![2.0, 1.0]);
    }

    #[test]
    fn histogram_quantiles_follow_the_counts() {
        // 3 values in bin 2 (centre 0.25), 1 in bin 10 (centre 1.05).
        let q = histogram_quantiles(&[(10, 1), (2, 3)], 0.1, 4);
        assert_eq!(q.len(), 4);
        assert!((q[0] - 0.25).abs() < 1e-12 && (q[2] - 0.25).abs() < 1e-12);
        assert!((q[3] - 1.05).abs() < 1e-12);
    }
}
