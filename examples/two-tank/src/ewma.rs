//! The residual test: Roberts' two-sided EWMA chart, as written in `docs/adding-a-residual-test.md`.
//!
//! z(k) = λ r(k) + (1 − λ) z(k − 1) on the standardised residual r = (ε − μ̂0)/σ̂0 (reference window
//! from the experiment). Under H0 (r i.i.d. N(0, 1)) z has stationary variance λ/(2 − λ), so the
//! nominal two-sided test at level α per sample accepts |z| ≤ z_{1−α/2}·√(λ/(2 − λ)).
//!
//! The statistic is **signed**: a fault may push it to either side, so its calibrated acceptance
//! region must be two-sided ([`EwmaTest`] answers [`Mode::TwoSided`] to
//! [`TestPlugin::calibration_region`]). An upper-only region would leave the lower tail without any
//! threshold at all.

use serde::{Deserialize, Serialize};

use fdi::registry::{ConfigIssue, TestContext, TestPlugin};
use fdi_tests::common::{
    Next, ResidualFront, check_alpha, check_nan, check_reference, check_threshold,
};
use fdi_tests::{Mode, NanPolicy, Reference, ResidualInput, Threshold};
use fdi_traits::{Bounds, Decision, FdiError, Observation, Real, ResidualTest};

/// Configuration of [`Ewma`] (the guide's, unchanged).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct EwmaConfig {
    /// Smoothing λ ∈ (0, 1].
    pub lambda: f64,
    /// Per-sample false-alarm level α for the nominal bounds.
    pub alpha: f64,
    /// μ0, σ0: known or from a reference window.
    pub reference: Reference,
    /// Nominal or calibrated bounds.
    pub threshold: Threshold,
    /// Non-finite residuals.
    pub nan: NanPolicy,
}

impl Default for EwmaConfig {
    fn default() -> Self {
        EwmaConfig {
            lambda: 0.2,
            alpha: 0.01,
            reference: Reference::default(),
            threshold: Threshold::Nominal,
            nan: NanPolicy::Invalid,
        }
    }
}

/// EWMA chart on r = (ε − μ0)/σ0 (copied from `docs/adding-a-residual-test.md`).
pub struct Ewma<T: Real> {
    front: ResidualFront<T>,
    lambda: T,
    z: T,
    bounds: Bounds,
}

impl<T: Real> Ewma<T> {
    /// Validates `cfg` and computes the nominal bounds (f64, once).
    pub fn new(cfg: EwmaConfig) -> Result<Self, FdiError> {
        if !(cfg.lambda > 0.0 && cfg.lambda <= 1.0) {
            return Err(FdiError::invalid(
                "lambda",
                format!("smoothing must lie in (0, 1], got {}", cfg.lambda),
            ));
        }
        check_alpha(cfg.alpha)?;
        check_reference(&cfg.reference, 2)?;
        check_nan(&cfg.nan)?;
        let bounds = match check_threshold(&cfg.threshold)? {
            Some(b) => b,
            None => {
                let sd = (cfg.lambda / (2.0 - cfg.lambda)).sqrt();
                let z = fdi_tests::quantiles::normal(1.0 - cfg.alpha / 2.0)?;
                Bounds::two_sided(-z * sd, z * sd)
            }
        };
        Ok(Ewma {
            front: ResidualFront::new(cfg.reference, ResidualInput::Raw, cfg.nan),
            lambda: T::lit(cfg.lambda),
            z: T::lit(0.0),
            bounds,
        })
    }
}

impl<T: Real> ResidualTest<T> for Ewma<T> {
    fn name(&self) -> &str {
        "ewma"
    }

    fn update(&mut self, obs: &Observation<'_, T>) -> Decision {
        let r = match self.front.next(obs) {
            Next::Residual { r, .. } => r,
            Next::Return(d) => return d,
        };
        self.z = self.lambda * r + (T::lit(1.0) - self.lambda) * self.z;
        Decision::classify(self.z.to_f64(), self.bounds)
    }

    fn reset(&mut self) {
        self.front.reset();
        self.z = T::lit(0.0);
    }
}

/// `[tests.ewma]`. `Default`: λ = 0.2, α = 0.01.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct EwmaTable {
    /// Smoothing λ ∈ (0, 1] (1: no smoothing, the chart is a Shewhart chart on r).
    pub lambda: f64,
    /// Nominal per-sample level α ∈ (0, 1).
    pub alpha: f64,
}

impl Default for EwmaTable {
    fn default() -> Self {
        let d = EwmaConfig::default();
        EwmaTable {
            lambda: d.lambda,
            alpha: d.alpha,
        }
    }
}

/// The plug-in: `"ewma"` in `[tests] enabled`, its knobs in `[tests.ewma]`.
pub struct EwmaTest;

impl TestPlugin for EwmaTest {
    const NAME: &'static str = "ewma";
    const ABOUT: &'static str =
        "two-sided EWMA chart z = λr + (1 − λ)z of r = ε/σ̂0 (examples/two-tank)";
    type Config = EwmaTable;

    fn validate(c: &EwmaTable, _: &TestContext) -> Result<(), ConfigIssue> {
        if !(c.lambda > 0.0 && c.lambda <= 1.0) {
            return Err(ConfigIssue::new(
                "lambda",
                format!("smoothing must lie in (0, 1], got {}", c.lambda),
            ));
        }
        ConfigIssue::open_interval("alpha", c.alpha, 0.0, 1.0)
    }

    fn calibration_region(_: &EwmaTable) -> Mode {
        // z is signed: it alarms on both tails.
        Mode::TwoSided
    }

    fn restarts_after_alarm(_: &EwmaTable) -> bool {
        false
    }

    fn statistic_label(_: &EwmaTable) -> String {
        "EWMA z(k)".into()
    }

    fn build<T: Real>(
        c: &EwmaTable,
        ctx: &TestContext,
        threshold: Threshold,
    ) -> Result<Box<dyn ResidualTest<T>>, FdiError> {
        Ok(Box::new(Ewma::<T>::new(EwmaConfig {
            lambda: c.lambda,
            alpha: c.alpha,
            reference: ctx.reference,
            threshold,
            nan: NanPolicy::Invalid,
        })?))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn nominal_bounds_are_symmetric_and_a_4_sigma_residual_alarms() {
        let known = EwmaConfig {
            reference: Reference::Known {
                mean: 0.0,
                sigma: 1e-3,
            },
            alpha: 0.05,
            ..Default::default()
        };
        let mut t = Ewma::<f64>::new(known).unwrap();
        // z = 0.2·4 = 0.8 > 1.96·√(0.2/1.8) = 0.653, and −4σ alarms as well (two-sided).
        assert!(t.update(&Observation::of_residual(0, 4e-3)).is_alarm());
        t.reset();
        assert!(t.update(&Observation::of_residual(0, -4e-3)).is_alarm());
        t.reset();
        assert!(!t.update(&Observation::of_residual(0, 3e-3)).is_alarm());
    }

    #[test]
    fn bad_lambda_is_a_typed_error() {
        let bad = Ewma::<f32>::new(EwmaConfig {
            lambda: 1.5,
            ..Default::default()
        });
        assert!(matches!(
            bad,
            Err(FdiError::InvalidConfig {
                field: "lambda",
                ..
            })
        ));
    }
}
