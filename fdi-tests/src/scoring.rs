//! Per-run scores and the statistics computed from them over runs: the exceedance score of a
//! statistic against its acceptance region, ROC points from per-run scores, and the per-sample
//! false-alarm rate over runs with an interval that treats each run as one batch.
//!
//! These are the one implementation the application's Monte Carlo studies use (the rows of
//! `runs.csv` hold each run's largest score and its alarm counts).
//!
//! ```
//! use fdi_tests::scoring::{exceedance, rate_over_runs};
//! use fdi_traits::Bounds;
//! // A two-sided positive region [70, 130]: 130 and 70 lie exactly on its boundary.
//! let b = Bounds::two_sided(70.0, 130.0);
//! assert_eq!(exceedance(130.0, &b), 1.0);
//! assert_eq!(exceedance(70.0, &b), 1.0);
//! // Three runs of 100 samples with 1, 2 and 3 alarms: rate 0.02.
//! let r = rate_over_runs(&[(1.0, 100.0), (2.0, 100.0), (3.0, 100.0)], 0.95).unwrap();
//! assert!((r.rate - 0.02).abs() < 1e-15);
//! ```

use fdi_traits::{Bounds, FdiError};

use crate::metrics::Interval;

/// Exceedance score of a statistic against an acceptance region: > 1 exactly when it lies outside,
/// = 1 on the boundary, scale-free. Symmetric signed regions [−u, u] use |s|/u; positive two-sided
/// regions [l, u] (0 < l) use max(s/u, l/s); one-sided regions s/u. NaN for a non-finite statistic.
pub fn exceedance(stat: f64, b: &Bounds) -> f64 {
    if !stat.is_finite() {
        return f64::NAN;
    }
    let symmetric = b.lower.is_finite() && (b.lower + b.upper).abs() <= 1e-12 * b.upper.abs();
    if symmetric {
        stat.abs() / b.upper
    } else if b.lower.is_finite() && b.lower > 0.0 {
        if stat <= 0.0 {
            f64::INFINITY
        } else {
            (stat / b.upper).max(b.lower / stat)
        }
    } else {
        stat / b.upper
    }
}

/// ROC points (probability of a false alarm per run, detection rate) as an alarm threshold c on the
/// per-run largest score moves over every observed score, from (1, 1) to (0, 0). `fault` and `null`
/// are the per-run scores of fault and fault-free runs; an alarm is a score strictly above c. Empty
/// when either set is empty.
pub fn roc_points(fault: &[f64], null: &[f64]) -> Vec<(f64, f64)> {
    if fault.is_empty() || null.is_empty() {
        return Vec::new();
    }
    let mut cs: Vec<f64> = fault
        .iter()
        .chain(null)
        .copied()
        .filter(|x| x.is_finite())
        .collect();
    cs.sort_by(f64::total_cmp);
    cs.dedup();
    // O((m + n) log(m + n)): the scores sorted once (NaN never exceeds a threshold and is left
    // out; ±∞ stay), then one sweep counting the scores ≤ c as c rises.
    let sorted = |v: &[f64]| {
        let mut s: Vec<f64> = v.iter().copied().filter(|x| !x.is_nan()).collect();
        s.sort_by(f64::total_cmp);
        s
    };
    let (ns, fs) = (sorted(null), sorted(fault));
    let (mut i, mut j) = (0usize, 0usize);
    let mut pts = Vec::with_capacity(cs.len() + 2);
    pts.push((1.0, 1.0));
    for c in cs {
        while i < ns.len() && ns[i] <= c {
            i += 1;
        }
        while j < fs.len() && fs[j] <= c {
            j += 1;
        }
        let pf = (ns.len() - i) as f64 / null.len() as f64;
        let pd = (fs.len() - j) as f64 / fault.len() as f64;
        pts.push((pf, pd));
    }
    pts.push((0.0, 0.0));
    pts
}

/// A per-sample rate pooled over runs.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PooledRate {
    /// Σ events / Σ trials.
    pub rate: f64,
    /// Interval with each run as one batch (ratio estimator, Student-t over runs); `None` with
    /// fewer than two runs.
    pub interval: Option<Interval>,
}

/// The per-sample rate Σeᵢ/Σnᵢ over runs i given as (events eᵢ, trials nᵢ), with an interval that
/// treats each run as one batch: alarms of overlapping windows are correlated within a run, so the
/// naive binomial interval is too narrow. The ratio estimator's standard error is
/// √(Σ((eᵢ − r·nᵢ)/n̄)² / (m(m − 1))) and the interval r ± t_{m−1}(½ + c/2)·se, clipped to [0, 1].
/// `None` when there are no trials.
pub fn rate_over_runs(runs: &[(f64, f64)], confidence: f64) -> Option<PooledRate> {
    rate_over_runs_checked(runs, confidence).ok().flatten()
}

/// [`rate_over_runs`] with the quantile's error reported.
pub fn rate_over_runs_checked(
    runs: &[(f64, f64)],
    confidence: f64,
) -> Result<Option<PooledRate>, FdiError> {
    let (sa, sn) = runs
        .iter()
        .fold((0.0, 0.0), |(a, b), (e, n)| (a + e, b + n));
    if sn.is_nan() || sn <= 0.0 {
        return Ok(None);
    }
    let rate = sa / sn;
    let m = runs.len();
    let interval = if m >= 2 {
        let nbar = sn / m as f64;
        let ss: f64 = runs
            .iter()
            .map(|(e, n)| {
                let d = (e - rate * n) / nbar;
                d * d
            })
            .sum();
        let se = (ss / (m as f64 * (m as f64 - 1.0))).sqrt();
        let q = crate::quantiles::student(m as f64 - 1.0, 0.5 + confidence / 2.0)?;
        Some(Interval {
            low: (rate - q * se).max(0.0),
            high: (rate + q * se).min(1.0),
        })
    } else {
        None
    };
    Ok(Some(PooledRate { rate, interval }))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn exceedance_is_one_on_the_boundary() {
        let two = Bounds::two_sided(70.0, 130.0);
        assert_eq!(exceedance(130.0, &two), 1.0);
        assert_eq!(exceedance(70.0, &two), 1.0);
        assert!(exceedance(100.0, &two) < 1.0);
        let sym = Bounds::two_sided(-2.0, 2.0);
        assert_eq!(exceedance(-3.0, &sym), 1.5);
        let up = Bounds::upper(5.0);
        assert_eq!(exceedance(10.0, &up), 2.0);
    }

    #[test]
    fn roc_runs_from_one_to_zero() {
        let r = roc_points(&[3.0, 0.5], &[1.0, 0.2]);
        assert_eq!(r.first(), Some(&(1.0, 1.0)));
        assert_eq!(r.last(), Some(&(0.0, 0.0)));
        // c = 1.0: null scores > 1: none; fault scores > 1: one of two.
        assert!(r.contains(&(0.0, 0.5)));
    }

    #[test]
    fn pooled_rate_by_hand() {
        // e = [1, 2, 3], n = 100 each: r = 0.02, n̄ = 100, residuals (e − 2)/100 = [−0.01, 0, 0.01],
        // se = √(2e-4/6) = 0.0057735; t_2(0.975) = 4.302652729749464 (scipy 1.17.1).
        let r = rate_over_runs(&[(1.0, 100.0), (2.0, 100.0), (3.0, 100.0)], 0.95).unwrap();
        let se = (2e-4f64 / 6.0).sqrt();
        let i = r.interval.unwrap();
        assert!((i.high - (0.02 + 4.302652729749464 * se)).abs() < 1e-12);
        assert_eq!(i.low, 0.0);
        assert!(rate_over_runs(&[], 0.95).is_none());
        assert!(
            rate_over_runs(&[(0.0, 10.0)], 0.95)
                .unwrap()
                .interval
                .is_none()
        );
    }

    /// The definition, by brute force: for each distinct finite score c, the fractions of scores
    /// strictly above c.
    fn roc_by_definition(fault: &[f64], null: &[f64]) -> Vec<(f64, f64)> {
        if fault.is_empty() || null.is_empty() {
            return Vec::new();
        }
        let mut cs: Vec<f64> = fault
            .iter()
            .chain(null)
            .copied()
            .filter(|x| x.is_finite())
            .collect();
        cs.sort_by(f64::total_cmp);
        cs.dedup();
        let above =
            |v: &[f64], c: f64| v.iter().filter(|&&s| s > c).count() as f64 / v.len() as f64;
        let mut pts = vec![(1.0, 1.0)];
        pts.extend(cs.into_iter().map(|c| (above(null, c), above(fault, c))));
        pts.push((0.0, 0.0));
        pts
    }

    fn score() -> impl proptest::strategy::Strategy<Value = f64> {
        use proptest::prelude::*;
        prop_oneof![
            8 => (-5i32..5).prop_map(|k| k as f64 * 0.5), // ties
            4 => -10.0..10.0f64,
            1 => Just(f64::NAN),
            1 => Just(f64::INFINITY),
            1 => Just(f64::NEG_INFINITY),
        ]
    }

    proptest::proptest! {
        #[test]
        fn roc_sweep_equals_the_definition(
            fault in proptest::collection::vec(score(), 0..40),
            null in proptest::collection::vec(score(), 0..40),
        ) {
            let got = roc_points(&fault, &null);
            let want = roc_by_definition(&fault, &null);
            proptest::prop_assert_eq!(got.len(), want.len());
            for (g, w) in got.iter().zip(&want) {
                proptest::prop_assert_eq!(g.0.to_bits(), w.0.to_bits());
                proptest::prop_assert_eq!(g.1.to_bits(), w.1.to_bits());
            }
        }
    }
}
