//! Configuration vocabulary shared by the residual tests, and the front end every test runs first
//! (NaN policy, reference window, standardisation).

use alloc::format;

use fdi_traits::{Arith, Bounds, Decision, FdiError, Lanes, Observation, Real};

/// Which deviations of the statistic count as faults when the threshold is nominal.
///
/// With [`Threshold::Calibrated`] the bounds themselves say which side is tested; the mode then only
/// tells a [`Calibrator`](crate::calibrate::Calibrator) which tails to estimate.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum Mode {
    /// Alarm below the lower or above the upper quantile (α split α/2 + α/2).
    #[default]
    TwoSided,
    /// Alarm above the upper (1 − α) quantile only (e.g. variance increase).
    Upper,
}

/// Where a test's acceptance region comes from.
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub enum Threshold {
    /// From the statistic's H0 distribution: α-quantiles (statrs, f64, once at construction) for the
    /// window and parameter tests; the configured `h` for the sequential tests.
    #[default]
    Nominal,
    /// Bounds calibrated on fault-free runs (see [`crate::calibrate`]). No quantile is computed, so
    /// this also works without the `std` feature.
    Calibrated(Bounds),
}

/// Where σ0 and μ0 of the residual come from (SPEC 5).
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Reference {
    /// Known mean and standard deviation: no reference window, the test monitors from its first
    /// valid sample. Mainly for H0 calibration studies.
    Known {
        /// μ0.
        mean: f64,
        /// σ0 (> 0).
        sigma: f64,
    },
    /// Estimate μ̂0 (sample mean) and σ̂0² (sample variance, N − 1 denominator) from the first `len`
    /// valid samples with sample index `k ≥ start` (missing samples extend the window, so N_ref =
    /// `len` exactly and the exact thresholds stay exact). The test is in warm-up until the reference
    /// is complete; its windows fill with the samples after it (never overlapping the reference, which
    /// keeps the window statistic independent of σ̂0).
    Window {
        /// First sample index of the reference.
        start: u64,
        /// N_ref, number of valid samples (≥ 2, and ≥ the test window).
        len: usize,
    },
}

impl Default for Reference {
    /// SPEC 7: [0.5, 1.0) s at dt = 0.1 ms, i.e. samples 5000..10000.
    fn default() -> Self {
        Reference::Window {
            start: 5000,
            len: 5000,
        }
    }
}

impl Reference {
    /// The reference window `[t_start, t_end)` in seconds at sampling period `dt`
    /// (start = round(t_start/dt), len = round(t_end/dt) − start).
    ///
    /// ```
    /// use fdi_tests::Reference;
    /// assert_eq!(Reference::seconds(0.5, 1.0, 1e-4).unwrap(),
    ///            Reference::Window { start: 5000, len: 5000 });
    /// ```
    pub fn seconds(t_start: f64, t_end: f64, dt: f64) -> Result<Self, FdiError> {
        if !(dt.is_finite() && dt > 0.0) {
            return Err(FdiError::invalid(
                "dt",
                format!("sampling period must be finite and > 0, got {dt}"),
            ));
        }
        if !(t_start.is_finite() && t_start >= 0.0 && t_end.is_finite() && t_end > t_start) {
            return Err(FdiError::invalid(
                "reference",
                format!("need 0 <= t_start < t_end (finite), got [{t_start}, {t_end})"),
            ));
        }
        let start = libm::round(t_start / dt) as u64;
        let end = libm::round(t_end / dt) as u64;
        Ok(Reference::Window {
            start,
            len: end.saturating_sub(start) as usize,
        })
    }

    /// N_ref for an estimated reference, `None` for a known one.
    pub fn n_ref(&self) -> Option<usize> {
        match *self {
            Reference::Known { .. } => None,
            Reference::Window { len, .. } => Some(len),
        }
    }
}

/// What a test does with a non-finite (missing) residual. In every case the sample is not used and
/// the test's statistic state is unchanged.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum NanPolicy {
    /// Report [`Decision::Invalid`] (the trait's contract; the default).
    #[default]
    Invalid,
    /// Report `Invalid` for the first `m − 1` consecutive invalid samples and an
    /// [`Decision::Alarm`] from the m-th on ("sensor lost" is a fault), with the count of
    /// consecutive invalid samples as the statistic and bounds `(-∞, m − 1]`. `m ≥ 1`.
    AlarmAfter(u32),
}

/// Which residual the test reads from the [`Innovation`](fdi_traits::Innovation).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum ResidualInput {
    /// ε(k) as it is (SPEC 5: r(k) = ε(k)/σ̂0).
    #[default]
    Raw,
    /// ε(k)/√scale(k): the innovation normalised by the estimator's a-priori variance factor.
    /// With forgetting this is not exactly unit-variance either (research note A4), so calibrate.
    Normalised,
}

/// Validates a false-alarm level: `InvalidConfig { field: "alpha" }` unless 0 < α < 1.
pub fn check_alpha(alpha: f64) -> Result<(), FdiError> {
    if alpha.is_finite() && alpha > 0.0 && alpha < 1.0 {
        Ok(())
    } else {
        Err(FdiError::invalid(
            "alpha",
            format!("false-alarm level must lie in (0, 1), got {alpha}"),
        ))
    }
}

/// Validates a window length: `InvalidConfig { field: "window" }` unless n ≥ 2.
pub fn check_window(window: usize) -> Result<(), FdiError> {
    if window >= 2 {
        Ok(())
    } else {
        Err(FdiError::invalid(
            "window",
            format!("window length must be >= 2, got {window}"),
        ))
    }
}

/// `InvalidConfig { field }` unless `x` is finite and > 0.
pub fn check_positive(field: &'static str, x: f64) -> Result<(), FdiError> {
    if x.is_finite() && x > 0.0 {
        Ok(())
    } else {
        Err(FdiError::invalid(
            field,
            format!("must be finite and > 0, got {x}"),
        ))
    }
}

/// Validates the reference and, for a window, that it is at least `min_len` long (the test window).
pub fn check_reference(reference: &Reference, min_len: usize) -> Result<(), FdiError> {
    match *reference {
        Reference::Known { mean, sigma } => {
            if !mean.is_finite() {
                return Err(FdiError::invalid(
                    "reference.mean",
                    format!("known mean must be finite, got {mean}"),
                ));
            }
            check_positive("reference.sigma", sigma)
        }
        Reference::Window { len, .. } => {
            if len < 2 {
                return Err(FdiError::invalid(
                    "reference.len",
                    format!("reference window needs >= 2 samples, got {len}"),
                ));
            }
            if len < min_len {
                return Err(FdiError::invalid(
                    "reference.len",
                    format!(
                        "reference window ({len} samples) is shorter than the test window ({min_len})"
                    ),
                ));
            }
            Ok(())
        }
    }
}

/// Validates a NaN policy (`AlarmAfter(0)` is refused, field `"nan"`).
pub fn check_nan(nan: &NanPolicy) -> Result<(), FdiError> {
    match *nan {
        NanPolicy::AlarmAfter(0) => Err(FdiError::invalid(
            "nan",
            "AlarmAfter(m) needs m >= 1 consecutive invalid samples",
        )),
        _ => Ok(()),
    }
}

/// Validates calibrated bounds (lower ≤ upper, neither NaN); returns them, or `None` for nominal.
pub fn check_threshold(threshold: &Threshold) -> Result<Option<Bounds>, FdiError> {
    match *threshold {
        Threshold::Nominal => Ok(None),
        Threshold::Calibrated(b) => {
            if b.lower.is_nan() || b.upper.is_nan() || b.lower > b.upper {
                Err(FdiError::invalid(
                    "threshold",
                    format!(
                        "calibrated bounds need lower <= upper (not NaN), got [{}, {}]",
                        b.lower, b.upper
                    ),
                ))
            } else {
                Ok(Some(b))
            }
        }
    }
}

/// Error for a nominal α-threshold requested in a build without `std` (no statrs).
#[cfg(not(feature = "std"))]
pub(crate) fn nominal_unavailable() -> FdiError {
    FdiError::Unsupported {
        what: "nominal threshold",
        reason: alloc::string::String::from(
            "quantiles need the `std` feature (statrs); pass Threshold::Calibrated(bounds)",
        ),
    }
}

/// f64 square root that works without std.
#[inline(always)]
pub(crate) fn sqrt64(x: f64) -> f64 {
    #[cfg(feature = "std")]
    {
        x.sqrt()
    }
    #[cfg(not(feature = "std"))]
    {
        libm::sqrt(x)
    }
}

/// What the reference established (all in f64, once).
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum RefStats {
    /// Known μ0 and σ0 ([`Reference::Known`]).
    Known {
        /// μ0.
        mean: f64,
        /// σ0.
        sigma: f64,
    },
    /// Estimated from the reference window.
    Estimated {
        /// N_ref.
        n: usize,
        /// μ̂0.
        mean: f64,
        /// σ̂0², N − 1 denominator.
        var: f64,
        /// Σε²/N (uncentred mean square).
        mean_square: f64,
    },
}

impl RefStats {
    /// μ used to centre the residual (μ̂0 or the known mean).
    pub fn mean(&self) -> f64 {
        match *self {
            RefStats::Known { mean, .. } | RefStats::Estimated { mean, .. } => mean,
        }
    }
    /// σ used to scale it (σ̂0 or the known σ).
    pub fn sigma(&self) -> f64 {
        match *self {
            RefStats::Known { sigma, .. } => sigma,
            RefStats::Estimated { var, .. } => sqrt64(var),
        }
    }
}

/// Welford accumulator of the reference window (f64: it runs once per run, not per monitored sample,
/// and its results become constants).
#[derive(Clone, Copy, Debug, Default)]
struct RefAccumulator {
    n: usize,
    mean: f64,
    m2: f64,
    sum_sq: f64,
}

impl RefAccumulator {
    fn push(&mut self, x: f64) {
        self.n += 1;
        let d = x - self.mean;
        self.mean += d / self.n as f64;
        self.m2 += d * (x - self.mean);
        self.sum_sq += x * x;
    }
}

/// How the reference statistics become the standardisation constants of
/// x = (ε − shift)/scale ([`ResidualFront::with_scaling`]). With a known reference every variant
/// uses (μ0, σ0); they differ for an estimated one.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum Scaling {
    /// (μ̂0, σ̂0): r = (ε − μ̂0)/σ̂0. The default; CUSUMs, GLR, Page–Hinkley, Student, centred
    /// Fisher.
    #[default]
    MeanSigma,
    /// (0, σ̂0): the innovation has zero mean under H0, so only the spread is estimated
    /// (χ², SPEC 5: β = Σ(ε/σ̂0)²).
    ZeroMeanSigma,
    /// (0, √(Σε²/N)): scaled by the reference's root mean square about zero (Fisher's mean-square
    /// form, whose s2² is that mean square).
    RootMeanSquare,
}

impl Scaling {
    /// (shift, scale) for the reference `s` (f64, once per reference).
    pub fn constants(self, s: &RefStats) -> (f64, f64) {
        match (self, *s) {
            (Scaling::MeanSigma, _) | (_, RefStats::Known { .. }) => (s.mean(), s.sigma()),
            (Scaling::ZeroMeanSigma, RefStats::Estimated { .. }) => (0.0, s.sigma()),
            (Scaling::RootMeanSquare, RefStats::Estimated { mean_square, .. }) => {
                (0.0, sqrt64(mean_square))
            }
        }
    }

    /// The standardisation for the reference `s`.
    pub fn standardise<T: Real>(self, s: &RefStats) -> Standardise<T> {
        let (shift, scale) = self.constants(s);
        Standardise::new(shift, scale)
    }
}

/// Outcome of [`ResidualFront::next`]: the standardised residual to test, or the decision to return
/// instead.
#[derive(Clone, Copy, Debug, PartialEq)]
#[must_use]
pub enum Next<T> {
    /// A usable sample of the monitoring phase.
    Residual {
        /// The standardised residual x = (ε − shift)/scale ([`Scaling`]).
        r: T,
        /// ε as selected by the [`ResidualInput`] (ε or ε/√scale), before standardisation.
        raw: T,
    },
    /// Return this decision: invalid sample (NaN policy), warm-up (before or during the
    /// reference, including the sample that completes it), or `Invalid` because the reference has
    /// no usable spread.
    Return(Decision),
}

/// Outcome of [`ResidualFront::feed`] for one observation (the lower-level form of
/// [`ResidualFront::next`], for tests that standardise the residual themselves).
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Feed<T> {
    /// The decision is already known (invalid sample, warm-up).
    Decided(Decision),
    /// This sample completed the reference; the test sets its constants and reports warm-up.
    ReferenceDone(RefStats),
    /// A usable residual for the monitoring phase (not standardised).
    Sample(T),
}

/// The NaN policy's state: counts consecutive invalid samples and gives the decision the policy asks for.
#[derive(Clone, Copy, Debug)]
pub struct NanGuard {
    policy: NanPolicy,
    run: u32,
}

impl NanGuard {
    /// A guard with no invalid samples seen.
    pub fn new(policy: NanPolicy) -> Self {
        NanGuard { policy, run: 0 }
    }

    /// An invalid sample: returns the decision the policy asks for.
    pub fn invalid(&mut self) -> Decision {
        self.run = self.run.saturating_add(1);
        match self.policy {
            NanPolicy::AlarmAfter(m) if self.run >= m => Decision::Alarm {
                statistic: self.run as f64,
                bounds: Bounds::upper((m - 1) as f64),
            },
            _ => Decision::Invalid,
        }
    }

    /// A valid sample ends a run of invalid ones.
    #[inline(always)]
    pub fn valid(&mut self) {
        if self.run != 0 {
            self.run = 0;
        }
    }
}

/// The front end every residual-stream test runs first: residual selection ([`ResidualInput`]), the
/// NaN policy, the reference window and the standardisation ([`Scaling`]), in the detector's scalar
/// `T`. [`ResidualFront::next`] hands out the next standardised residual, or the decision to return
/// instead (invalid sample, warm-up); [`ResidualFront::feed`] is the same without the
/// standardisation. See docs/adding-a-residual-test.md.
///
/// ```
/// use fdi_tests::common::{Next, ResidualFront};
/// use fdi_tests::{NanPolicy, Reference, ResidualInput};
/// use fdi_traits::{Decision, Observation};
/// let mut f = ResidualFront::<f64>::new(
///     Reference::Known { mean: 1.0, sigma: 2.0 }, ResidualInput::Raw, NanPolicy::Invalid);
/// assert_eq!(f.next(&Observation::of_residual(0, 5.0)), Next::Residual { r: 2.0, raw: 5.0 });
/// assert_eq!(f.next(&Observation::of_residual(1, f64::NAN)), Next::Return(Decision::Invalid));
/// ```
#[derive(Clone, Debug)]
pub struct ResidualFront<T> {
    reference: Reference,
    input: ResidualInput,
    scaling: Scaling,
    nan: NanGuard,
    acc: RefAccumulator,
    stats: Option<RefStats>,
    st: Standardise<T>,
}

impl<T: Real> ResidualFront<T> {
    /// A front end in its initial state (reference not yet estimated unless known), standardising
    /// with [`Scaling::MeanSigma`].
    pub fn new(reference: Reference, input: ResidualInput, nan: NanPolicy) -> Self {
        let mut f = ResidualFront {
            reference,
            input,
            scaling: Scaling::default(),
            nan: NanGuard::new(nan),
            acc: RefAccumulator::default(),
            stats: None,
            st: Standardise::unset(),
        };
        f.reset();
        f
    }

    /// The same front end standardising with `scaling`.
    pub fn with_scaling(mut self, scaling: Scaling) -> Self {
        self.scaling = scaling;
        self.reset();
        self
    }

    /// Back to the initial state.
    pub fn reset(&mut self) {
        self.nan.valid();
        self.acc = RefAccumulator::default();
        self.stats = match self.reference {
            Reference::Known { mean, sigma } => Some(RefStats::Known { mean, sigma }),
            Reference::Window { .. } => None,
        };
        self.st = match &self.stats {
            Some(s) => self.scaling.standardise(s),
            None => Standardise::unset(),
        };
    }

    /// Reports an invalid sample detected by the test itself (e.g. a missing covariance).
    pub fn invalid(&mut self) -> Decision {
        self.nan.invalid()
    }

    /// The reference summary: known from construction, estimated once the reference window is
    /// complete (`None` before).
    pub fn reference_stats(&self) -> Option<RefStats> {
        self.stats
    }

    /// The standardisation in use (unset before an estimated reference completes).
    pub fn standardisation(&self) -> Standardise<T> {
        self.st
    }

    /// The standardisation, if this front end is steady: raw residual input, the reference
    /// known, the standardisation set and no invalid samples pending. Then [`ResidualFront::next`]
    /// of an observation with a finite residual e is exactly `Next::Residual { r: st.apply(e), raw:
    /// e }` and changes no state — which lets a lock-step test standardise several front ends'
    /// residuals at once (the window tests' lock-step form, with [`Standardise::lanes`]).
    pub fn steady(&self) -> Option<Standardise<T>> {
        (self.input == ResidualInput::Raw
            && self.stats.is_some()
            && self.st.is_set()
            && self.nan.run == 0)
            .then_some(self.st)
    }

    /// The first sample of the reference window, if this front end is waiting for it: raw
    /// residual input, an estimated reference not yet begun, no invalid samples pending. Then
    /// [`ResidualFront::next`] of an observation before that sample with a finite residual is
    /// `Next::Return(Decision::Warmup)` and changes no state — which lets a lock-step test skip
    /// its lanes' front ends until the reference begins.
    pub fn waiting(&self) -> Option<u64> {
        match self.reference {
            Reference::Window { start, .. }
                if self.input == ResidualInput::Raw
                    && self.stats.is_none()
                    && self.acc.n == 0
                    && self.nan.run == 0 =>
            {
                Some(start)
            }
            _ => None,
        }
    }

    /// Processes one observation: the standardised residual of a usable monitoring sample, or the
    /// decision to return (see [`Next`]).
    #[inline(always)]
    pub fn next(&mut self, obs: &Observation<'_, T>) -> Next<T> {
        match self.feed(obs) {
            Feed::Decided(d) => Next::Return(d),
            Feed::ReferenceDone(_) => Next::Return(Decision::Warmup),
            Feed::Sample(e) => {
                if !self.st.is_set() {
                    // The reference had no (finite) spread: nothing can be standardised.
                    return Next::Return(Decision::Invalid);
                }
                Next::Residual {
                    r: self.st.apply(e),
                    raw: e,
                }
            }
        }
    }

    /// Processes one observation without standardising it (see [`Feed`]).
    #[inline(always)]
    pub fn feed(&mut self, obs: &Observation<'_, T>) -> Feed<T> {
        let inn = &obs.innovation;
        let mut e = inn.error;
        if self.input == ResidualInput::Normalised {
            let s = inn.scale;
            if !(s.is_finite() && s > T::zero()) {
                return Feed::Decided(self.invalid());
            }
            e /= s.sqrt();
        }
        if !e.is_finite() {
            return Feed::Decided(self.invalid());
        }
        self.nan.valid();
        if self.stats.is_some() {
            return Feed::Sample(e);
        }
        let Reference::Window { start, len } = self.reference else {
            // Known references have stats from reset(); unreachable in practice.
            return Feed::Decided(Decision::Warmup);
        };
        if inn.k < start {
            return Feed::Decided(Decision::Warmup);
        }
        self.acc.push(e.to_f64());
        if self.acc.n < len {
            return Feed::Decided(Decision::Warmup);
        }
        let n = self.acc.n;
        let s = RefStats::Estimated {
            n,
            mean: self.acc.mean,
            var: self.acc.m2 / (n - 1) as f64,
            mean_square: self.acc.sum_sq / n as f64,
        };
        self.stats = Some(s);
        self.st = self.scaling.standardise(&s);
        Feed::ReferenceDone(s)
    }
}

/// Standardisation x = (ε − shift)/scale with the constants stored in the detector's scalar.
#[derive(Clone, Copy, Debug)]
pub struct Standardise<T> {
    shift: T,
    inv_scale: T,
    /// False when the reference had zero (or non-finite) spread: every later sample is Invalid.
    ok: bool,
}

impl<T: Real> Standardise<T> {
    /// Not yet known (the reference is still being collected).
    pub fn unset() -> Self {
        Standardise {
            shift: T::zero(),
            inv_scale: T::one(),
            ok: false,
        }
    }
    /// From f64 constants; unusable ([`Standardise::is_set`] false) unless both are finite and
    /// scale > 0.
    pub fn new(shift: f64, scale: f64) -> Self {
        let ok = shift.is_finite() && scale.is_finite() && scale > 0.0;
        Standardise {
            shift: T::lit(shift),
            inv_scale: T::lit(1.0 / scale),
            ok: ok && (1.0 / scale).is_finite(),
        }
    }
}

impl<A: Arith> Standardise<A> {
    /// True when the constants are usable.
    #[inline(always)]
    pub fn is_set(&self) -> bool {
        self.ok
    }

    /// (ε − shift)/scale, as (ε − shift)·(1/scale): for a scalar, or lane by lane for lanes
    /// ([`Standardise::lanes`]) — the same operations either way.
    #[inline(always)]
    pub fn apply(&self, e: A) -> A {
        (e - self.shift) * self.inv_scale
    }
}

impl<T: Real> Standardise<T> {
    /// The standardisations `st[l]` as one over lanes (lane l: `st[l]`; lanes past `st.len()`
    /// repeat `st[0]`), set iff every one is. `None` for an empty `st` or more than `W`.
    pub fn lanes<const W: usize>(st: &[Standardise<T>]) -> Option<Standardise<Lanes<T, W>>> {
        if st.is_empty() || st.len() > W {
            return None;
        }
        let at = |l: usize| st[if l < st.len() { l } else { 0 }];
        Some(Standardise {
            shift: Lanes(core::array::from_fn(|l| at(l).shift)),
            inv_scale: Lanes(core::array::from_fn(|l| at(l).inv_scale)),
            ok: st.iter().all(|s| s.ok),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reference_seconds_rounds_and_validates() {
        assert_eq!(
            Reference::seconds(0.5, 1.0, 1e-4).unwrap(),
            Reference::Window {
                start: 5000,
                len: 5000
            }
        );
        assert!(matches!(
            Reference::seconds(0.5, 1.0, 0.0),
            Err(FdiError::InvalidConfig { field: "dt", .. })
        ));
        assert!(matches!(
            Reference::seconds(1.0, 0.5, 1e-3),
            Err(FdiError::InvalidConfig {
                field: "reference",
                ..
            })
        ));
    }

    #[test]
    fn front_estimates_reference_with_n_minus_one() {
        let mut f = ResidualFront::new(
            Reference::Window { start: 2, len: 4 },
            ResidualInput::Raw,
            NanPolicy::Invalid,
        );
        let data = [9.0, 9.0, 1.0, 2.0, f64::NAN, 3.0, 6.0, 0.5];
        let mut done = None;
        for (k, &e) in data.iter().enumerate() {
            match f.feed(&Observation::of_residual(k as u64, e)) {
                Feed::ReferenceDone(s) => done = Some((k, s)),
                Feed::Sample(_) => assert!(done.is_some()),
                Feed::Decided(_) => {}
            }
        }
        // samples k = 2, 3, 5, 6 (k = 4 is NaN and extends the window): 1, 2, 3, 6
        let (k, s) = done.unwrap();
        assert_eq!(k, 6);
        let RefStats::Estimated {
            n,
            mean,
            var,
            mean_square,
        } = s
        else {
            panic!()
        };
        assert_eq!(n, 4);
        assert!((mean - 3.0).abs() < 1e-15);
        // Σ(x − 3)² = 4 + 1 + 0 + 9 = 14, /3
        assert!((var - 14.0 / 3.0).abs() < 1e-14);
        assert!((mean_square - 50.0 / 4.0).abs() < 1e-14);
    }

    #[test]
    fn next_standardises_with_the_chosen_scaling() {
        // Reference 1, 2, 3, 6 (μ̂0 = 3, σ̂0² = 14/3, Σε²/N = 12.5), then one monitoring sample.
        let data = [1.0, 2.0, 3.0, 6.0, 10.0];
        for (scaling, shift, scale) in [
            (Scaling::MeanSigma, 3.0, sqrt64(14.0 / 3.0)),
            (Scaling::ZeroMeanSigma, 0.0, sqrt64(14.0 / 3.0)),
            (Scaling::RootMeanSquare, 0.0, sqrt64(12.5)),
        ] {
            let mut f = ResidualFront::<f64>::new(
                Reference::Window { start: 0, len: 4 },
                ResidualInput::Raw,
                NanPolicy::Invalid,
            )
            .with_scaling(scaling);
            for (k, &e) in data[..4].iter().enumerate() {
                assert_eq!(
                    f.next(&Observation::of_residual(k as u64, e)),
                    Next::Return(Decision::Warmup)
                );
            }
            let s = f.reference_stats().unwrap();
            assert_eq!(scaling.constants(&s), (shift, scale));
            let want = Standardise::<f64>::new(shift, scale).apply(10.0);
            assert_eq!(
                f.next(&Observation::of_residual(4, 10.0)),
                Next::Residual { r: want, raw: 10.0 }
            );
            f.reset();
            assert!(f.reference_stats().is_none() && !f.standardisation().is_set());
        }
        // Known references use (μ0, σ0) whatever the scaling.
        let known = RefStats::Known {
            mean: 1.0,
            sigma: 2.0,
        };
        for scaling in [
            Scaling::MeanSigma,
            Scaling::ZeroMeanSigma,
            Scaling::RootMeanSquare,
        ] {
            assert_eq!(scaling.constants(&known), (1.0, 2.0));
        }
    }

    #[test]
    fn next_refuses_a_reference_without_spread() {
        let mut f = ResidualFront::<f32>::new(
            Reference::Window { start: 0, len: 3 },
            ResidualInput::Raw,
            NanPolicy::AlarmAfter(1),
        );
        for k in 0..3 {
            assert_eq!(
                f.next(&Observation::of_residual(k, 0.5)),
                Next::Return(Decision::Warmup)
            );
        }
        // Invalid, but not through the NaN policy (which would alarm at once).
        assert_eq!(
            f.next(&Observation::of_residual(3, 1.0)),
            Next::Return(Decision::Invalid)
        );
    }

    #[test]
    fn alarm_after_policy_counts_consecutive_invalid() {
        let mut f = ResidualFront::new(
            Reference::Known {
                mean: 0.0,
                sigma: 1.0,
            },
            ResidualInput::Raw,
            NanPolicy::AlarmAfter(2),
        );
        let nan = Observation::of_residual(0, f64::NAN);
        assert!(matches!(f.feed(&nan), Feed::Decided(Decision::Invalid)));
        let Feed::Decided(d) = f.feed(&nan) else {
            panic!()
        };
        assert_eq!(
            d,
            Decision::Alarm {
                statistic: 2.0,
                bounds: Bounds::upper(1.0)
            }
        );
        assert!(matches!(
            f.feed(&Observation::of_residual(1, 0.1)),
            Feed::Sample(_)
        ));
        assert!(matches!(f.feed(&nan), Feed::Decided(Decision::Invalid)));
    }

    #[test]
    fn normalised_input_divides_by_sqrt_scale() {
        let mut f = ResidualFront::new(
            Reference::Known {
                mean: 0.0,
                sigma: 1.0,
            },
            ResidualInput::Normalised,
            NanPolicy::Invalid,
        );
        let mut obs = Observation::of_residual(0, 6.0);
        obs.innovation.scale = 4.0;
        let Feed::Sample(x) = f.feed(&obs) else {
            panic!()
        };
        assert_eq!(x, 3.0);
        obs.innovation.scale = 0.0;
        assert!(matches!(f.feed(&obs), Feed::Decided(Decision::Invalid)));
    }
}
