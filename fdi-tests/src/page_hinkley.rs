//! Page–Hinkley test with a running mean (Page 1954, Hinkley 1971; the data-stream form of Gama et
//! al. 2013): detects a change of the residual's level relative to its own past, not to μ0.

use alloc::format;

use fdi_traits::{Bounds, Decision, FdiError, Observation, Real, ResidualTest};

use crate::common::{
    Mode, NanPolicy, Next, Reference, ResidualFront, ResidualInput, Threshold, check_nan,
    check_reference,
};
use crate::cusum::sequential_bounds;

/// Configuration of [`PageHinkley`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PageHinkleyConfig {
    /// Tolerated magnitude δ ≥ 0 in units of σ0 (default 0.5).
    pub delta: f64,
    /// Threshold λ = h > 0 in units of σ0 (default 5).
    pub h: f64,
    /// Two-sided (default) or upper.
    pub mode: Mode,
    /// σ0 (and μ0) used to standardise.
    pub reference: Reference,
    /// Nominal (h) or calibrated bounds.
    pub threshold: Threshold,
    /// After an alarm, restart the sums *and* the running mean, so the new level becomes the
    /// baseline (default `true`).
    pub restart: bool,
    /// Raw or normalised residual.
    pub input: ResidualInput,
    /// Non-finite residuals.
    pub nan: NanPolicy,
}

impl Default for PageHinkleyConfig {
    fn default() -> Self {
        PageHinkleyConfig {
            delta: 0.5,
            h: 5.0,
            mode: Mode::TwoSided,
            reference: Reference::default(),
            threshold: Threshold::Nominal,
            restart: true,
            input: ResidualInput::Raw,
            nan: NanPolicy::Invalid,
        }
    }
}

/// Page–Hinkley test: with r = (ε − μ0)/σ0 and x̄(t) the running mean of r since monitoring (re)started,
/// m⁺(t) = Σ_{s≤t} (r(s) − x̄(s) − δ), PH⁺ = m⁺(t) − min_{s≤t} m⁺(s), and symmetrically
/// PH⁻ = max_{s≤t} m⁻(s) − m⁻(t) with m⁻ = Σ (r − x̄ + δ). Statistic max(PH⁺, PH⁻) (upper: PH⁺),
/// alarm when it exceeds h.
///
/// PH⁺ is kept in the recursive form PH⁺(t) = max(0, PH⁺(t−1) + r − x̄ − δ) — the same number
/// without the unbounded sum m⁺, which in f32 would lose all digits after ~10⁶ samples. Against a
/// known level the test is the CUSUM; the running mean makes it self-referencing (it tracks slow
/// drifts of the level and reacts to changes relative to the past).
///
/// ```
/// use fdi_tests::{Mode, PageHinkley, PageHinkleyConfig, Reference};
/// use fdi_traits::{Observation, ResidualTest};
/// let mut t = PageHinkley::<f64>::new(PageHinkleyConfig {
///     delta: 0.0, mode: Mode::Upper, reference: Reference::Known { mean: 0.0, sigma: 1.0 },
///     ..Default::default()
/// }).unwrap();
/// // r = 0, 0, 3: x̄ = 0, 0, 1; increments 0, 0, 2
/// let mut s = None;
/// for (k, e) in [0.0, 0.0, 3.0].into_iter().enumerate() {
///     s = t.update(&Observation::of_residual(k as u64, e)).statistic();
/// }
/// assert_eq!(s, Some(2.0));
/// ```
#[derive(Clone, Debug)]
pub struct PageHinkley<T: Real> {
    cfg: PageHinkleyConfig,
    front: ResidualFront<T>,
    bounds: Bounds,
    delta: T,
    count: u64,
    mean: T,
    up: T,
    down: T,
}

impl<T: Real> PageHinkley<T> {
    /// Validates `cfg`.
    pub fn new(cfg: PageHinkleyConfig) -> Result<Self, FdiError> {
        if !(cfg.delta.is_finite() && cfg.delta >= 0.0) {
            return Err(FdiError::invalid(
                "delta",
                format!(
                    "Page-Hinkley delta must be finite and >= 0, got {}",
                    cfg.delta
                ),
            ));
        }
        let bounds = sequential_bounds(cfg.h, &cfg.threshold)?;
        check_reference(&cfg.reference, 2)?;
        check_nan(&cfg.nan)?;
        Ok(PageHinkley {
            front: ResidualFront::new(cfg.reference, cfg.input, cfg.nan),
            bounds,
            delta: T::lit(cfg.delta),
            count: 0,
            mean: T::zero(),
            up: T::zero(),
            down: T::zero(),
            cfg,
        })
    }

    /// The acceptance region in use.
    pub fn bounds(&self) -> Bounds {
        self.bounds
    }

    /// The configuration.
    pub fn config(&self) -> &PageHinkleyConfig {
        &self.cfg
    }

    fn restart(&mut self) {
        self.count = 0;
        self.mean = T::zero();
        self.up = T::zero();
        self.down = T::zero();
    }
}

impl<T: Real> ResidualTest<T> for PageHinkley<T> {
    fn name(&self) -> &str {
        "page_hinkley"
    }

    #[inline]
    fn update(&mut self, obs: &Observation<'_, T>) -> Decision {
        let r = match self.front.next(obs) {
            Next::Residual { r, .. } => r,
            Next::Return(d) => return d,
        };
        self.count += 1;
        self.mean += (r - self.mean) / T::lit(self.count as f64);
        let dev = r - self.mean;
        let zero = T::zero();
        self.up = (self.up + dev - self.delta).max(zero);
        let g = if self.cfg.mode == Mode::TwoSided {
            self.down = (self.down - dev - self.delta).max(zero);
            self.up.max(self.down)
        } else {
            self.up
        };
        let d = Decision::classify(g.to_f64(), self.bounds);
        if self.cfg.restart && d.is_alarm() {
            self.restart();
        }
        d
    }

    fn reset(&mut self) {
        self.front.reset();
        self.restart();
    }
}
