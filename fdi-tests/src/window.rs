//! The paper's three window tests made statistically sound (SPEC 5, paper eqs. 14–16): χ², Fisher
//! and Student, each over the last n residuals, O(1) per sample.
//!
//! All three standardise the residual with the reference constants, x = (ε − shift)/scale, push x
//! into a ring preallocated at construction and evaluate the statistic in f64 from the ring's sums
//! Σx and Σx² (kept in the detector's scalar T). Samples after the reference fill the window; the
//! first decision comes once it holds n samples.
//!
//! # Running sums without drift
//!
//! The sums are updated by adding the new sample and subtracting the one that leaves the window (two
//! additions and two subtractions whatever n). In f32 that alone would drift: every add/subtract pair
//! leaves a rounding error behind, a random walk of ~eps·√k·scale after k samples. So a second pair
//! of sums accumulates, by additions only, the samples written since the ring's write position was
//! last at slot 0; when the position wraps to slot 0 again those sums hold exactly the n-term sum of
//! the current window and *replace* the running sums. That is the periodic exact recomputation, done
//! incrementally: every n samples the sums are re-based on a plain n-term summation, in O(1)
//! worst-case time per update (no O(n) pass, no latency spike), so the error never exceeds that of
//! ~2n roundings (tested over 10⁶ f32 samples with a large offset).

use alloc::boxed::Box;
use core::any::Any;

use fdi_traits::{Bounds, Decision, FdiError, LaneTest, Observation, Real, ResidualTest};

use crate::common::{
    Mode, NanPolicy, Next, Reference, ResidualFront, ResidualInput, Scaling, Threshold,
    check_alpha, check_nan, check_reference, check_threshold, check_window, sqrt64,
};
use crate::ring::WindowSums;

/// Nominal bounds from a quantile function: two-sided [q(α/2), q(1 − α/2)], upper (−∞, q(1 − α)].
#[cfg(feature = "std")]
/// `lower(p)` is the quantile at lower-tail probability p, `upper(q)` the one at upper-tail
/// probability q (so that 1 − α/2 is never rounded: the upper bound is exact for α down to 1e-12).
pub(crate) fn nominal_bounds(
    mode: Mode,
    alpha: f64,
    lower: impl Fn(f64) -> Result<f64, FdiError>,
    upper: impl Fn(f64) -> Result<f64, FdiError>,
) -> Result<Bounds, FdiError> {
    Ok(match mode {
        Mode::TwoSided => Bounds::two_sided(lower(0.5 * alpha)?, upper(0.5 * alpha)?),
        Mode::Upper => Bounds::upper(upper(alpha)?),
    })
}

/// Resolves a [`Threshold`]: calibrated bounds as given, nominal ones from `nominal` (which returns
/// `Unsupported` in builds without `std`).
pub(crate) fn resolve_bounds(
    threshold: &Threshold,
    nominal: impl FnOnce() -> Result<Bounds, FdiError>,
) -> Result<Bounds, FdiError> {
    match check_threshold(threshold)? {
        Some(b) => Ok(b),
        None => nominal(),
    }
}

/// What the three window tests share — a front end, a window of standardised residuals and a
/// statistic of the full window's sums Σx, Σx² — so that their scalar update ([`window_update`])
/// and their lock-step form (`crate::window_lanes`) are one implementation.
pub(crate) trait WindowStat<T: Real>: WindowFields<T> + Clone + Send + 'static {
    /// The decision of a full window with sums Σx = `s1`, Σx² = `s2`.
    fn decide(&self, s1: T, s2: T) -> Decision;
}

/// A window test's front end and window (implemented by `window_residual_test!`).
pub(crate) trait WindowFields<T: Real> {
    /// The front end and the window.
    fn parts(&mut self) -> (&mut ResidualFront<T>, &mut WindowSums<T>);
    /// The window.
    fn window(&self) -> &WindowSums<T>;
}

/// The [`ResidualTest`] and [`WindowFields`] impls of a window test `$ty<T>` with fields `front`
/// and `win` (its [`WindowStat`] impl adds `decide`): the name from `|t| …`, everything else
/// shared.
macro_rules! window_residual_test {
    ($ty:ident, |$t:ident| $name:block) => {
        impl<T: Real> ResidualTest<T> for $ty<T> {
            fn name(&self) -> &str {
                let $t = self;
                $name
            }

            #[inline]
            fn update(&mut self, obs: &Observation<'_, T>) -> Decision {
                window_update(self, obs)
            }

            fn reset(&mut self) {
                self.front.reset();
                self.win.clear();
            }

            fn as_any(&self) -> Option<&dyn Any> {
                Some(self)
            }

            fn lanes(&self, others: &[&dyn ResidualTest<T>]) -> Option<Box<dyn LaneTest<T>>> {
                crate::window_lanes::lanes_of(self, others)
            }
        }

        impl<T: Real> WindowFields<T> for $ty<T> {
            #[inline(always)]
            fn parts(&mut self) -> (&mut ResidualFront<T>, &mut WindowSums<T>) {
                (&mut self.front, &mut self.win)
            }
            #[inline(always)]
            fn window(&self) -> &WindowSums<T> {
                &self.win
            }
        }
    };
}

/// One update of a window test: the front end, then [`window_tail`].
#[inline(always)]
pub(crate) fn window_update<T: Real, X: WindowStat<T>>(
    t: &mut X,
    obs: &Observation<'_, T>,
) -> Decision {
    match t.parts().0.next(obs) {
        Next::Residual { r, .. } => window_tail(t, r),
        Next::Return(d) => d,
    }
}

/// Pushes the standardised residual `r` and decides (warm-up until the window is full).
#[inline(always)]
pub(crate) fn window_tail<T: Real, X: WindowStat<T>>(t: &mut X, r: T) -> Decision {
    let win = t.parts().1;
    win.push(r);
    if !win.full() {
        return Decision::Warmup;
    }
    let (s1, s2) = (win.sum(), win.sum_sq());
    t.decide(s1, s2)
}

// ---------------------------------------------------------------------------------------------
// χ²
// ---------------------------------------------------------------------------------------------

/// Configuration of [`ChiSquare`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ChiSquareConfig {
    /// Window length n (≥ 2; default 100 = 10 ms at dt = 0.1 ms, SPEC 7).
    pub window: usize,
    /// False-alarm level α, the paper's ξ (default 0.10).
    pub alpha: f64,
    /// Two-sided (default) or upper.
    pub mode: Mode,
    /// Where σ0 comes from (default: samples 5000..10000).
    pub reference: Reference,
    /// Nominal (default) or calibrated bounds.
    pub threshold: Threshold,
    /// With an estimated σ̂0, use the exact n·F(n, N_ref − 1) quantiles (default `true`); `false` uses
    /// the paper's χ²(n) quantiles, whose size is too large for short references (research note A4:
    /// 0.102 instead of 0.05 at n = 20, N_ref = 50).
    pub exact_reference: bool,
    /// Raw or normalised residual.
    pub input: ResidualInput,
    /// Non-finite residuals.
    pub nan: NanPolicy,
}

impl Default for ChiSquareConfig {
    fn default() -> Self {
        ChiSquareConfig {
            window: 100,
            alpha: 0.10,
            mode: Mode::TwoSided,
            reference: Reference::default(),
            threshold: Threshold::Nominal,
            exact_reference: true,
            input: ResidualInput::Raw,
            nan: NanPolicy::Invalid,
        }
    }
}

/// Windowed χ² test, SPEC 5 / paper eq. 14: β(k) = Σ_{i=k−n+1..k} r(i)², r = (ε − μ0)/σ0 with μ0 the
/// known mean (0 when σ̂0 is estimated: the innovation has zero mean under H0).
///
/// H0: β ~ χ²(n) with σ0 known; β/n ~ F(n, N_ref − 1) exactly with σ̂0² the reference sample variance
/// (window and reference are disjoint, hence independent). No fault iff lower ≤ β ≤ upper.
///
/// ```
/// use fdi_tests::{ChiSquare, ChiSquareConfig, Reference};
/// use fdi_traits::{Observation, ResidualTest};
/// let mut t = ChiSquare::<f64>::new(ChiSquareConfig {
///     window: 4, reference: Reference::Known { mean: 0.0, sigma: 1.0 }, ..Default::default()
/// }).unwrap();
/// for k in 0..3 { assert!(t.update(&Observation::of_residual(k, 1.0)).statistic().is_none()); }
/// let d = t.update(&Observation::of_residual(3, 1.0));
/// assert_eq!(d.statistic(), Some(4.0)); // 4 × 1²
/// assert!(!d.is_alarm());               // χ²_4(0.05) = 0.71 ≤ 4 ≤ χ²_4(0.95) = 9.49
/// ```
#[derive(Clone, Debug)]
pub struct ChiSquare<T: Real> {
    cfg: ChiSquareConfig,
    front: ResidualFront<T>,
    win: WindowSums<T>,
    bounds: Bounds,
}

impl<T: Real> ChiSquare<T> {
    /// Validates `cfg`, computes the bounds (f64, once) and preallocates the window.
    pub fn new(cfg: ChiSquareConfig) -> Result<Self, FdiError> {
        check_window(cfg.window)?;
        check_alpha(cfg.alpha)?;
        check_reference(&cfg.reference, cfg.window)?;
        check_nan(&cfg.nan)?;
        let bounds = resolve_bounds(&cfg.threshold, || {
            #[cfg(feature = "std")]
            {
                let n = cfg.window as f64;
                match (cfg.reference.n_ref(), cfg.exact_reference) {
                    (Some(nr), true) => nominal_bounds(
                        cfg.mode,
                        cfg.alpha,
                        |p| Ok(n * crate::quantiles::fisher(n, (nr - 1) as f64, p)?),
                        |q| Ok(n * crate::quantiles::fisher_upper(n, (nr - 1) as f64, q)?),
                    ),
                    _ => nominal_bounds(
                        cfg.mode,
                        cfg.alpha,
                        |p| crate::quantiles::chi_squared(n, p),
                        |q| crate::quantiles::chi_squared_upper(n, q),
                    ),
                }
            }
            #[cfg(not(feature = "std"))]
            Err(crate::common::nominal_unavailable())
        })?;
        Ok(ChiSquare {
            // μ0 = 0 with an estimated reference (SPEC 5: β = Σ (ε/σ̂0)²).
            front: ResidualFront::new(cfg.reference, cfg.input, cfg.nan)
                .with_scaling(Scaling::ZeroMeanSigma),
            win: WindowSums::new(cfg.window),
            bounds,
            cfg,
        })
    }

    /// The acceptance region in use.
    pub fn bounds(&self) -> Bounds {
        self.bounds
    }

    /// The configuration.
    pub fn config(&self) -> &ChiSquareConfig {
        &self.cfg
    }
}

window_residual_test!(ChiSquare, |_t| { "chi2" });

impl<T: Real> WindowStat<T> for ChiSquare<T> {
    #[inline(always)]
    fn decide(&self, _s1: T, s2: T) -> Decision {
        let beta = s2.to_f64().max(0.0);
        Decision::classify(beta, self.bounds)
    }
}

// ---------------------------------------------------------------------------------------------
// Fisher
// ---------------------------------------------------------------------------------------------

/// Which variance ratio [`Fisher`] computes.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum FisherForm {
    /// s1²/s2², both sample variances (centred): SPEC 5 / paper eq. 15, H0 F(n1 − 1, n2 − 1).
    /// Blind to a pure mean shift (the centring removes it).
    #[default]
    Centred,
    /// Mean squares about zero (about the known mean with σ0 known): (Σε²/n1)/(Σε_ref²/n2),
    /// H0 F(n1, n2). Sees a mean shift as extra power.
    MeanSquare,
}

/// Configuration of [`Fisher`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FisherConfig {
    /// Window length n1 (≥ 2; default 100).
    pub window: usize,
    /// α (default 0.10).
    pub alpha: f64,
    /// Two-sided (default) or upper (variance increase).
    pub mode: Mode,
    /// Centred (default) or mean-square ratio.
    pub form: FisherForm,
    /// The reference window gives s2² (n2 = N_ref); with a known σ0, s2² = σ0² (n2 = ∞).
    pub reference: Reference,
    /// Nominal (default) or calibrated bounds.
    pub threshold: Threshold,
    /// Raw or normalised residual.
    pub input: ResidualInput,
    /// Non-finite residuals.
    pub nan: NanPolicy,
}

impl Default for FisherConfig {
    fn default() -> Self {
        FisherConfig {
            window: 100,
            alpha: 0.10,
            mode: Mode::TwoSided,
            form: FisherForm::Centred,
            reference: Reference::default(),
            threshold: Threshold::Nominal,
            input: ResidualInput::Raw,
            nan: NanPolicy::Invalid,
        }
    }
}

/// Fisher variance-ratio test, SPEC 5 / paper eq. 15: F(k) = s1²(k)/s2² with s1² over the last n1
/// residuals and s2² from the reference window.
///
/// H0 (centred): F ~ F(n1 − 1, n2 − 1), with σ0 known F ~ χ²(n1 − 1)/(n1 − 1). Mean-square form:
/// F(n1, n2), resp. χ²(n1)/n1. No fault iff F_{α/2} ≤ F ≤ F_{1−α/2} (the paper's pair of one-sided
/// comparisons at α is this test at level 2α, SPEC 5).
///
/// ```
/// use fdi_tests::{Fisher, FisherConfig, FisherForm, Reference};
/// use fdi_traits::{Observation, ResidualTest};
/// let cfg = FisherConfig { window: 3, reference: Reference::Known { mean: 0.0, sigma: 2.0 },
///                          ..Default::default() };
/// let mut t = Fisher::<f64>::new(cfg).unwrap();
/// let mut ms = Fisher::<f64>::new(FisherConfig { form: FisherForm::MeanSquare, ..cfg }).unwrap();
/// let mut last = (None, None);
/// for (k, e) in [4.0, 6.0, 8.0].into_iter().enumerate() {
///     let o = Observation::of_residual(k as u64, e);
///     last = (t.update(&o).statistic(), ms.update(&o).statistic());
/// }
/// // sample variance of (4, 6, 8) is 4 = σ0²; mean square is 116/3, over σ0² = 4
/// assert!((last.0.unwrap() - 1.0).abs() < 1e-12);
/// assert!((last.1.unwrap() - 116.0 / 12.0).abs() < 1e-12);
/// ```
#[derive(Clone, Debug)]
pub struct Fisher<T: Real> {
    cfg: FisherConfig,
    front: ResidualFront<T>,
    win: WindowSums<T>,
    bounds: Bounds,
    inv_n: f64,
    inv_n1: f64,
}

impl<T: Real> Fisher<T> {
    /// Validates `cfg`, computes the bounds and preallocates the window.
    pub fn new(cfg: FisherConfig) -> Result<Self, FdiError> {
        check_window(cfg.window)?;
        check_alpha(cfg.alpha)?;
        check_reference(&cfg.reference, cfg.window)?;
        check_nan(&cfg.nan)?;
        let bounds = resolve_bounds(&cfg.threshold, || {
            #[cfg(feature = "std")]
            {
                use crate::quantiles::{chi_squared, chi_squared_upper, fisher, fisher_upper};
                let n = cfg.window as f64;
                let d1 = match cfg.form {
                    FisherForm::Centred => n - 1.0,
                    FisherForm::MeanSquare => n,
                };
                match cfg.reference.n_ref() {
                    Some(nr) => {
                        let d2 = match cfg.form {
                            FisherForm::Centred => (nr - 1) as f64,
                            FisherForm::MeanSquare => nr as f64,
                        };
                        nominal_bounds(
                            cfg.mode,
                            cfg.alpha,
                            |p| fisher(d1, d2, p),
                            |q| fisher_upper(d1, d2, q),
                        )
                    }
                    None => nominal_bounds(
                        cfg.mode,
                        cfg.alpha,
                        |p| Ok(chi_squared(d1, p)? / d1),
                        |q| Ok(chi_squared_upper(d1, q)? / d1),
                    ),
                }
            }
            #[cfg(not(feature = "std"))]
            Err(crate::common::nominal_unavailable())
        })?;
        let n = cfg.window as f64;
        let scaling = match cfg.form {
            // Centring by μ̂0 only conditions the sums; the sample variance is shift-invariant.
            FisherForm::Centred => Scaling::MeanSigma,
            // s2² = Σε_ref²/N_ref: scale by its root.
            FisherForm::MeanSquare => Scaling::RootMeanSquare,
        };
        Ok(Fisher {
            front: ResidualFront::new(cfg.reference, cfg.input, cfg.nan).with_scaling(scaling),
            win: WindowSums::new(cfg.window),
            bounds,
            inv_n: 1.0 / n,
            inv_n1: 1.0 / (n - 1.0),
            cfg,
        })
    }

    /// The acceptance region in use.
    pub fn bounds(&self) -> Bounds {
        self.bounds
    }

    /// The configuration.
    pub fn config(&self) -> &FisherConfig {
        &self.cfg
    }
}

window_residual_test!(Fisher, |t| {
    match t.cfg.form {
        FisherForm::Centred => "fisher",
        FisherForm::MeanSquare => "fisher_ms",
    }
});

impl<T: Real> WindowStat<T> for Fisher<T> {
    #[inline(always)]
    fn decide(&self, s1: T, s2: T) -> Decision {
        let s2 = s2.to_f64();
        let f = match self.cfg.form {
            FisherForm::Centred => {
                let s1 = s1.to_f64();
                ((s2 - s1 * s1 * self.inv_n) * self.inv_n1).max(0.0)
            }
            FisherForm::MeanSquare => (s2 * self.inv_n).max(0.0),
        };
        Decision::classify(f, self.bounds)
    }
}

// ---------------------------------------------------------------------------------------------
// Student
// ---------------------------------------------------------------------------------------------

/// Configuration of [`Student`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct StudentConfig {
    /// Window length n (≥ 2; default 100).
    pub window: usize,
    /// α (default 0.10).
    pub alpha: f64,
    /// Two-sided (default) or upper (mean increase).
    pub mode: Mode,
    /// μ0 (known, or μ̂0 from the reference window).
    pub reference: Reference,
    /// Nominal (default) or calibrated bounds.
    pub threshold: Threshold,
    /// Raw or normalised residual.
    pub input: ResidualInput,
    /// Non-finite residuals.
    pub nan: NanPolicy,
}

impl Default for StudentConfig {
    fn default() -> Self {
        StudentConfig {
            window: 100,
            alpha: 0.10,
            mode: Mode::TwoSided,
            reference: Reference::default(),
            threshold: Threshold::Nominal,
            input: ResidualInput::Raw,
            nan: NanPolicy::Invalid,
        }
    }
}

/// Student t test of the window mean, SPEC 5 / paper eq. 16 (garbled in print):
/// t(k) = (ē_n − μ0)/(s_n·c) over the last n residuals, H0: t ~ t(n − 1), no fault iff
/// |t| ≤ t_{n−1}(1 − α/2).
///
/// c = 1/√n with μ0 known (SPEC's form). With μ̂0 estimated from N_ref reference samples,
/// c = √(1/n + 1/N_ref): ē_n − μ̂0 then has variance σ²(1/n + 1/N_ref) and is independent of s_n,
/// so t ~ t(n − 1) *exactly* — the analogue of the exact n·F form of the χ² test (the SPEC's 1/√n
/// would inflate the size by the factor √(1 + n/N_ref), 1 % at n = 100, N_ref = 5000).
///
/// ```
/// use fdi_tests::{Reference, Student, StudentConfig};
/// use fdi_traits::{Observation, ResidualTest};
/// let mut t = Student::<f64>::new(StudentConfig {
///     window: 4, reference: Reference::Known { mean: 1.0, sigma: 1.0 }, ..Default::default()
/// }).unwrap();
/// let mut d = None;
/// for (k, e) in [1.0, 2.0, 3.0, 4.0].into_iter().enumerate() {
///     d = t.update(&Observation::of_residual(k as u64, e)).statistic();
/// }
/// // mean 2.5, s = √(5/3): t = 1.5/(√(5/3)/2)
/// assert!((d.unwrap() - 1.5 / ((5.0f64 / 3.0).sqrt() / 2.0)).abs() < 1e-12);
/// ```
#[derive(Clone, Debug)]
pub struct Student<T: Real> {
    cfg: StudentConfig,
    front: ResidualFront<T>,
    win: WindowSums<T>,
    bounds: Bounds,
    inv_n: f64,
    inv_n1: f64,
    /// 1/c.
    inv_c: f64,
}

impl<T: Real> Student<T> {
    /// Validates `cfg`, computes the bounds and preallocates the window.
    pub fn new(cfg: StudentConfig) -> Result<Self, FdiError> {
        check_window(cfg.window)?;
        check_alpha(cfg.alpha)?;
        check_reference(&cfg.reference, cfg.window)?;
        check_nan(&cfg.nan)?;
        let n = cfg.window as f64;
        let bounds = resolve_bounds(&cfg.threshold, || {
            #[cfg(feature = "std")]
            {
                nominal_bounds(
                    cfg.mode,
                    cfg.alpha,
                    |p| crate::quantiles::student(n - 1.0, p),
                    |q| crate::quantiles::student_upper(n - 1.0, q),
                )
            }
            #[cfg(not(feature = "std"))]
            Err(crate::common::nominal_unavailable())
        })?;
        let c2 = match cfg.reference.n_ref() {
            Some(nr) => 1.0 / n + 1.0 / nr as f64,
            None => 1.0 / n,
        };
        Ok(Student {
            front: ResidualFront::new(cfg.reference, cfg.input, cfg.nan),
            win: WindowSums::new(cfg.window),
            bounds,
            inv_n: 1.0 / n,
            inv_n1: 1.0 / (n - 1.0),
            inv_c: 1.0 / sqrt64(c2),
            cfg,
        })
    }

    /// The acceptance region in use.
    pub fn bounds(&self) -> Bounds {
        self.bounds
    }

    /// The configuration.
    pub fn config(&self) -> &StudentConfig {
        &self.cfg
    }
}

window_residual_test!(Student, |_t| { "student" });

impl<T: Real> WindowStat<T> for Student<T> {
    #[inline(always)]
    fn decide(&self, s1: T, s2: T) -> Decision {
        let s1 = s1.to_f64();
        let s2 = s2.to_f64();
        let mean = s1 * self.inv_n;
        let var = ((s2 - s1 * mean) * self.inv_n1).max(0.0);
        let t = if var > 0.0 {
            mean * self.inv_c / sqrt64(var)
        } else if mean == 0.0 {
            0.0
        } else {
            mean * f64::INFINITY
        };
        Decision::classify(t, self.bounds)
    }
}
