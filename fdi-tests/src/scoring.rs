//! Per-run scores and the statistics computed from them over runs: the exceedance score of a
//! statistic against its acceptance region, ROC points from per-run scores, and the per-sample
//! false-alarm rate over runs with an interval that treats each run as one batch.
//!
//! The area under the ROC ([`auc_delong`], with DeLong's variance) and how well a number of
//! calibration runs resolves a tail probability ([`quantile_resolution`]) live here too.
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

/// Keeps `max = max(max, exceedance(stat, b))` over a stream of statistics without evaluating most
/// exceedances: [`ExceedanceHull::raise`] leaves `max` exactly as
/// `let s = exceedance(stat, b); if s > *max { *max = s }` leaves it (NaN never raises it), bit for
/// bit, but skips the divisions for a statistic that provably cannot raise it.
///
/// Why the skip is exact: for a region with a finite upper edge u > 0, [`exceedance`] as a function
/// of the statistic x (with the same region) is quasi-convex — |x|/u, x/u (rounded divisions by
/// u > 0 are non-decreasing in the dividend), or max(x/u, l/x) with +∞ for x ≤ 0 (the maximum of a
/// non-decreasing and a non-increasing function) — so on every x between two statistics a and b it
/// is at most max(exceedance(a), exceedance(b)). The hull `[lo, hi]` of the statistics seen with the
/// current region (each ≤ `max` once seen, since `max` only grows) therefore holds no statistic that
/// exceeds `max`. A region of another shape, or a new region (compared bit for bit), starts an empty
/// hull; a non-finite statistic (exceedance NaN) never enters it.
#[derive(Clone, Copy, Debug)]
pub struct ExceedanceHull {
    bounds: Bounds,
    /// u finite and > 0: the hull may be used.
    shaped: bool,
    lo: f64,
    hi: f64,
}

impl Default for ExceedanceHull {
    fn default() -> Self {
        Self::new()
    }
}

impl ExceedanceHull {
    /// An empty hull.
    pub const fn new() -> Self {
        ExceedanceHull {
            bounds: Bounds::two_sided(f64::NAN, f64::NAN),
            shaped: false,
            lo: f64::INFINITY,
            hi: f64::NEG_INFINITY,
        }
    }

    /// `let s = exceedance(stat, b); if s > *max { *max = s }`. `max` must be the same value this
    /// hull last left it (or larger): only then does the hull's guarantee hold.
    #[inline]
    pub fn raise(&mut self, max: &mut f64, stat: f64, b: &Bounds) {
        if stat >= self.lo
            && stat <= self.hi
            && b.upper.to_bits() == self.bounds.upper.to_bits()
            && b.lower.to_bits() == self.bounds.lower.to_bits()
        {
            return;
        }
        self.raise_slow(max, stat, b);
    }

    #[inline(never)]
    fn raise_slow(&mut self, max: &mut f64, stat: f64, b: &Bounds) {
        if b.upper.to_bits() != self.bounds.upper.to_bits()
            || b.lower.to_bits() != self.bounds.lower.to_bits()
        {
            *self = ExceedanceHull {
                bounds: *b,
                shaped: b.upper.is_finite() && b.upper > 0.0,
                lo: f64::INFINITY,
                hi: f64::NEG_INFINITY,
            };
        }
        let s = exceedance(stat, b);
        if s > *max {
            *max = s;
        }
        if self.shaped && !s.is_nan() {
            self.lo = self.lo.min(stat);
            self.hi = self.hi.max(stat);
        }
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

/// The area under the ROC of per-run scores with its DeLong variance and a confidence interval.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Auc {
    /// Â = P(F > N) + ½·P(F = N) over all (fault, null) pairs: the Mann–Whitney statistic over
    /// m·n, equal to the trapezoidal area under [`roc_points`].
    pub auc: f64,
    /// DeLong's variance estimate S₁₀/m + S₀₁/n.
    pub variance: f64,
    /// Â ± z·√variance, clipped to [0, 1] (degenerate at Â = 0 or 1, where the variance is 0).
    pub interval: Interval,
    /// Fault runs m.
    pub fault_runs: u64,
    /// Null runs n.
    pub null_runs: u64,
}

/// The per-run score used for ordering: NaN (no finite statistic in the run) counts as the
/// lowest score, as in [`roc_points`], where it never exceeds a threshold.
fn ordered(x: f64) -> f64 {
    if x.is_nan() { f64::NEG_INFINITY } else { x }
}

/// Σ over `sorted` of ψ(x, y) = 1 (y < x), ½ (y = x), 0 (y > x).
fn psi_sum(sorted: &[f64], x: f64) -> f64 {
    let below = sorted.partition_point(|&y| y < x);
    let not_above = sorted.partition_point(|&y| y <= x);
    below as f64 + 0.5 * (not_above - below) as f64
}

/// The AUC of per-run scores `fault` (m runs) against `null` (n runs) with DeLong, DeLong and
/// Clarke-Pearson's (1988) variance: with the structural components V₁₀(Xᵢ) = (1/n)Σⱼψ(Xᵢ, Yⱼ)
/// and V₀₁(Yⱼ) = (1/m)Σᵢψ(Xᵢ, Yⱼ), Var(Â) = S₁₀/m + S₀₁/n (S the sample variances, m − 1 and
/// n − 1 denominators); the interval is Â ± z_{½+c/2}·√Var clipped to [0, 1] (pROC's DeLong
/// interval). Ties count ½. `None` with fewer than two runs of either kind.
///
/// ```
/// use fdi_tests::scoring::auc_delong;
/// // Pairs (3, 1), (3, 0.2), (0.5, 0.2) are ordered, (0.5, 1) is not: Â = 3/4.
/// let a = auc_delong(&[3.0, 0.5], &[1.0, 0.2], 0.95).unwrap().unwrap();
/// assert_eq!(a.auc, 0.75);
/// ```
pub fn auc_delong(fault: &[f64], null: &[f64], confidence: f64) -> Result<Option<Auc>, FdiError> {
    if !(confidence > 0.0 && confidence < 1.0) {
        return Err(FdiError::invalid(
            "confidence",
            format!("must lie in (0, 1), got {confidence}"),
        ));
    }
    let (m, n) = (fault.len(), null.len());
    if m < 2 || n < 2 {
        return Ok(None);
    }
    let mut xs: Vec<f64> = fault.iter().map(|&x| ordered(x)).collect();
    let mut ys: Vec<f64> = null.iter().map(|&y| ordered(y)).collect();
    xs.sort_by(f64::total_cmp);
    ys.sort_by(f64::total_cmp);
    let v10: Vec<f64> = xs.iter().map(|&x| psi_sum(&ys, x) / n as f64).collect();
    // ψ(x, y) seen from y: 1 for x > y, ½ for x = y: m − Σ over x of ψ(y, x).
    let v01: Vec<f64> = ys
        .iter()
        .map(|&y| (m as f64 - psi_sum(&xs, y)) / m as f64)
        .collect();
    let auc = v10.iter().sum::<f64>() / m as f64;
    let var = |v: &[f64]| {
        let mean = v.iter().sum::<f64>() / v.len() as f64;
        v.iter().map(|a| (a - mean) * (a - mean)).sum::<f64>() / (v.len() as f64 - 1.0)
    };
    let variance = var(&v10) / m as f64 + var(&v01) / n as f64;
    let z = crate::quantiles::normal(0.5 + 0.5 * confidence)?;
    let half = z * variance.sqrt();
    Ok(Some(Auc {
        auc,
        variance,
        interval: Interval {
            low: (auc - half).max(0.0),
            high: (auc + half).min(1.0),
        },
        fault_runs: m as u64,
        null_runs: n as u64,
    }))
}

/// How well an empirical tail quantile from `n` independent values resolves a tail probability
/// `b` (what a calibration of a per-run target b from n fault-free runs achieves).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct QuantileResolution {
    /// Values expected beyond the threshold, n·b (about 1: the threshold is the largest value).
    pub expected_beyond: f64,
    /// Relative standard deviation of the tail probability the threshold achieves,
    /// √((1 − b)/(b·(n + 2))).
    pub relative_sd: f64,
    /// Values needed for the requested relative standard deviation r: ⌈(1 − b)/(b·r²)⌉ − 2
    /// (at least 1).
    pub needed: u64,
}

/// The resolution of a tail probability `b` ∈ (0, 1) by an empirical quantile of `n` i.i.d.
/// values, and the count needed for a relative standard deviation `relative_precision` > 0.
///
/// The threshold with k of the n values above it is the (n − k)-th order statistic; the probability
/// beyond it is Beta(k + 1, n − k) distributed (the order statistics of U(0, 1)), with mean
/// m = (k + 1)/(n + 1) and variance m(1 − m)/(n + 2). At m ≈ b its relative standard deviation is
/// √((1 − b)/(b·(n + 2))); solving for n at r gives the count needed.
///
/// ```
/// use fdi_tests::scoring::quantile_resolution;
/// // A per-run target of 0.1 from 10 runs: one run expected above, ±87 %; ±20 % needs 223 runs.
/// let r = quantile_resolution(10, 0.1, 0.2).unwrap();
/// assert!((r.expected_beyond - 1.0).abs() < 1e-12);
/// assert!((r.relative_sd - 0.75f64.sqrt()).abs() < 1e-12);
/// assert_eq!(r.needed, 223);
/// ```
pub fn quantile_resolution(
    n: u64,
    b: f64,
    relative_precision: f64,
) -> Result<QuantileResolution, FdiError> {
    if !(b > 0.0 && b < 1.0) {
        return Err(FdiError::invalid(
            "target",
            format!("tail probability must lie in (0, 1), got {b}"),
        ));
    }
    if !(relative_precision.is_finite() && relative_precision > 0.0) {
        return Err(FdiError::invalid(
            "relative_precision",
            format!("must be finite and > 0, got {relative_precision}"),
        ));
    }
    let nf = n as f64;
    // Rounding guard: an exact integer quotient must not round up to the next count.
    let need = ((1.0 - b) / (b * relative_precision * relative_precision) - 1e-9).ceil() - 2.0;
    Ok(QuantileResolution {
        expected_beyond: nf * b,
        relative_sd: ((1.0 - b) / (b * (nf + 2.0))).sqrt(),
        needed: if need >= 1.0 { need as u64 } else { 1 },
    })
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

    /// Statistics and regions that exercise every branch of `exceedance`: ±0, ±∞, NaN, values on
    /// and around the edges, tiny and huge magnitudes.
    fn hull_stream(seed: u64, n: usize) -> Vec<(f64, Bounds)> {
        let mut s = seed | 1;
        let mut next = move || {
            s ^= s << 13;
            s ^= s >> 7;
            s ^= s << 17;
            s
        };
        let regions = [
            Bounds::upper(5.0),
            Bounds::upper(1e-300),
            Bounds::upper(0.0),
            Bounds::upper(-2.0),
            Bounds::upper(f64::INFINITY),
            Bounds::upper(f64::NAN),
            Bounds::two_sided(-2.0, 2.0),
            Bounds::two_sided(-2.0, 2.0 + 1e-13),
            Bounds::two_sided(0.5, 1.5),
            Bounds::two_sided(70.0, 130.0),
            Bounds::two_sided(1e-300, 1e300),
            Bounds::two_sided(0.0, 3.0),
            Bounds::two_sided(-1.0, 3.0),
            Bounds::two_sided(2.0, 1.0),
            Bounds::two_sided(-0.0, 0.0),
            Bounds::two_sided(f64::NAN, 1.0),
        ];
        let mut b = regions[0];
        (0..n)
            .map(|_| {
                if next() % 50 == 0 {
                    b = regions[(next() % regions.len() as u64) as usize];
                }
                let u = (next() >> 11) as f64 / (1u64 << 53) as f64;
                let x = match next() % 20 {
                    0 => f64::NAN,
                    1 => f64::INFINITY,
                    2 => f64::NEG_INFINITY,
                    3 => 0.0,
                    4 => -0.0,
                    5 => b.upper,
                    6 => b.lower,
                    7 => -b.upper,
                    8 => f64::from_bits(b.upper.to_bits().wrapping_add(next() % 3).wrapping_sub(1)),
                    9 => f64::from_bits(next()),
                    10 => (u - 0.5) * 1e-300,
                    _ => (u - 0.3) * 10.0 * (1 + next() % 4) as f64,
                };
                (x, b)
            })
            .collect()
    }

    #[test]
    fn exceedance_hull_keeps_the_plain_maximum_bit_for_bit() {
        for seed in 0..300u64 {
            let stream = hull_stream(seed.wrapping_mul(0x9E37_79B9_7F4A_7C15), 2000);
            let (mut plain, mut fast) = (f64::NEG_INFINITY, f64::NEG_INFINITY);
            let mut hull = ExceedanceHull::new();
            for (i, (x, b)) in stream.iter().enumerate() {
                let s = exceedance(*x, b);
                if s > plain {
                    plain = s;
                }
                hull.raise(&mut fast, *x, b);
                assert_eq!(
                    fast.to_bits(),
                    plain.to_bits(),
                    "seed {seed}, step {i}: {x} in {b:?}"
                );
            }
        }
    }

    proptest::proptest! {
        #[test]
        fn exceedance_hull_equals_the_plain_maximum(
            xs in proptest::collection::vec(proptest::num::f64::ANY, 0..200),
            lower in proptest::num::f64::ANY,
            upper in proptest::num::f64::ANY,
            change in 0usize..200,
        ) {
            let (mut plain, mut fast) = (f64::NEG_INFINITY, f64::NEG_INFINITY);
            let mut hull = ExceedanceHull::new();
            for (i, &x) in xs.iter().enumerate() {
                let b = if i < change { Bounds::two_sided(lower, upper) } else { Bounds::upper(upper) };
                let s = exceedance(x, &b);
                if s > plain {
                    plain = s;
                }
                hull.raise(&mut fast, x, &b);
                proptest::prop_assert_eq!(fast.to_bits(), plain.to_bits());
            }
        }
    }

    #[test]
    fn roc_runs_from_one_to_zero() {
        let r = roc_points(&[3.0, 0.5], &[1.0, 0.2]);
        assert_eq!(r.first(), Some(&(1.0, 1.0)));
        assert_eq!(r.last(), Some(&(0.0, 0.0)));
        // c = 1.0: null scores > 1: none; fault scores > 1: one of two.
        assert!(r.contains(&(0.0, 0.5)));
    }

    /// splitmix64 → uniform (0, 1) → Box–Muller: a small, fixed generator for synthetic scores.
    fn normals(seed: u64, n: usize, mean: f64) -> Vec<f64> {
        let mut s = seed;
        let mut next = || {
            s = s.wrapping_add(0x9E37_79B9_7F4A_7C15);
            let mut z = s;
            z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
            z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
            z ^= z >> 31;
            ((z >> 11) as f64 + 0.5) / (1u64 << 53) as f64
        };
        (0..n)
            .map(|_| {
                let (u, v) = (next(), next());
                mean + (-2.0 * u.ln()).sqrt() * (2.0 * core::f64::consts::PI * v).cos()
            })
            .collect()
    }

    #[test]
    fn auc_and_delong_variance_by_hand() {
        // fault [3, 0.5], null [1, 0.2]: V10 = [1, 1/2], V01 = [1/2, 1] (y = 1 is below 3 only),
        // Â = 3/4, S10 = S01 = 1/8, Var = 1/16 + 1/16 = 1/8.
        let a = auc_delong(&[3.0, 0.5], &[1.0, 0.2], 0.95).unwrap().unwrap();
        assert_eq!(a.auc, 0.75);
        assert!((a.variance - 0.125).abs() < 1e-15);
        // z_0.975 = 1.959963984540054 (scipy 1.17.1 norm.ppf(0.975)).
        assert!(
            (a.interval.low - (0.75 - 1.959963984540054 * 0.125f64.sqrt()).max(0.0)).abs() < 1e-12
        );
        assert_eq!(a.interval.high, 1.0);
        // A tie counts one half: fault [1, 1], null [1, 0]: pairs ½, 1, ½, 1 → 3/4.
        assert_eq!(
            auc_delong(&[1.0, 1.0], &[1.0, 0.0], 0.95)
                .unwrap()
                .unwrap()
                .auc,
            0.75
        );
        // Perfect separation, too few runs, NaN as the lowest score.
        assert_eq!(
            auc_delong(&[5.0, 6.0], &[1.0, 2.0], 0.95)
                .unwrap()
                .unwrap()
                .auc,
            1.0
        );
        assert!(auc_delong(&[5.0], &[1.0, 2.0], 0.95).unwrap().is_none());
        assert_eq!(
            auc_delong(&[f64::NAN, 3.0], &[1.0, 2.0], 0.95)
                .unwrap()
                .unwrap()
                .auc,
            0.5
        );
        assert!(auc_delong(&[1.0, 2.0], &[1.0, 2.0], 1.0).is_err());
    }

    #[test]
    fn auc_is_the_trapezoidal_area_under_the_roc() {
        let f = normals(3, 40, 0.7);
        let n = normals(4, 30, 0.0);
        let r = roc_points(&f, &n);
        let area: f64 = r
            .windows(2)
            .map(|w| (w[0].0 - w[1].0) * 0.5 * (w[0].1 + w[1].1))
            .sum();
        let a = auc_delong(&f, &n, 0.95).unwrap().unwrap();
        assert!((a.auc - area).abs() < 1e-12, "{} vs {area}", a.auc);
    }

    #[test]
    fn auc_of_two_normals_is_phi_of_d_over_root_two() {
        // N(1, 1) against N(0, 1): AUC = Φ(1/√2) = 0.7602499389065233 (scipy 1.17.1 norm.cdf).
        let a = auc_delong(&normals(1, 400, 1.0), &normals(2, 400, 0.0), 0.95)
            .unwrap()
            .unwrap();
        assert!(a.interval.contains(0.7602499389065233), "{a:?}");
        assert!(a.interval.high - a.interval.low < 0.1, "{a:?}");
        // Identical distributions: AUC ≈ ½, and DeLong's variance ≈ the exact null variance of the
        // Mann–Whitney statistic over mn, (m + n + 1)/(12mn) (continuous scores).
        let (m, n) = (300usize, 200usize);
        let b = auc_delong(&normals(5, m, 0.0), &normals(6, n, 0.0), 0.95)
            .unwrap()
            .unwrap();
        assert!(b.interval.contains(0.5), "{b:?}");
        assert!((b.auc - 0.5).abs() < 0.07, "{b:?}");
        let exact = (m + n + 1) as f64 / (12.0 * m as f64 * n as f64);
        assert!(
            (b.variance / exact - 1.0).abs() < 0.25,
            "{} vs {exact}",
            b.variance
        );
    }

    #[test]
    fn quantile_resolution_by_hand() {
        // b = 0.1, n = 10: n·b = 1, rel. sd √(0.9/(0.1·12)) = √0.75; r = 0.2: 0.9/0.004 − 2 = 223.
        let r = quantile_resolution(10, 0.1, 0.2).unwrap();
        assert_eq!(r.needed, 223);
        assert!((r.relative_sd - 0.75f64.sqrt()).abs() < 1e-12);
        // 223 values reach the precision, 222 do not.
        assert!(quantile_resolution(223, 0.1, 0.2).unwrap().relative_sd <= 0.2 + 1e-12);
        assert!(quantile_resolution(222, 0.1, 0.2).unwrap().relative_sd > 0.2);
        // b = 0.5, r = 0.5: 0.5/(0.5·0.25) − 2 = 2.
        assert_eq!(quantile_resolution(1, 0.5, 0.5).unwrap().needed, 2);
        assert!(quantile_resolution(10, 1.0, 0.2).is_err());
        assert!(quantile_resolution(10, 0.1, 0.0).is_err());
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
