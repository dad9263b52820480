//! Building a bank of residual tests from configuration data.
//!
//! The application maps its scenario file (TOML) onto [`TestSpec`] values — this crate stays
//! serde-free — and calls [`build_bank`] to get `Vec<Box<dyn ResidualTest<T>>>`. Calibration
//! swaps the threshold with [`TestSpec::set_threshold`] and rebuilds.

use alloc::boxed::Box;
use alloc::vec::Vec;

use fdi_traits::{Bounds, FdiError, Real, ResidualTest};

use crate::common::{Mode, Threshold};
use crate::cusum::{Cusum, CusumConfig, CusumVariance, CusumVarianceConfig};
use crate::glr::{Glr, GlrConfig};
use crate::page_hinkley::{PageHinkley, PageHinkleyConfig};
use crate::param_change::{ParameterChange, ParameterChangeConfig};
use crate::persist::{PersistenceConfig, Persistent};
use crate::window::{
    ChiSquare, ChiSquareConfig, Fisher, FisherConfig, FisherForm, Student, StudentConfig,
};

/// One residual test as data.
#[derive(Clone, Debug, PartialEq)]
pub enum TestSpec {
    /// [`ChiSquare`], name `"chi2"`.
    ChiSquare(ChiSquareConfig),
    /// [`Fisher`], name `"fisher"` (centred) or `"fisher_ms"` (mean-square form).
    Fisher(FisherConfig),
    /// [`Student`], name `"student"`.
    Student(StudentConfig),
    /// [`Cusum`], name `"cusum"`.
    Cusum(CusumConfig),
    /// [`CusumVariance`], name `"cusum_var"`.
    CusumVariance(CusumVarianceConfig),
    /// [`Glr`], name `"glr"`.
    Glr(GlrConfig),
    /// [`PageHinkley`], name `"page_hinkley"`.
    PageHinkley(PageHinkleyConfig),
    /// [`ParameterChange`], name `"param_change"`.
    ParameterChange(ParameterChangeConfig),
}

impl TestSpec {
    /// The name the built test reports (without a persistence suffix).
    pub fn name(&self) -> &'static str {
        match self {
            TestSpec::ChiSquare(_) => "chi2",
            TestSpec::Fisher(c) => match c.form {
                FisherForm::Centred => "fisher",
                FisherForm::MeanSquare => "fisher_ms",
            },
            TestSpec::Student(_) => "student",
            TestSpec::Cusum(_) => "cusum",
            TestSpec::CusumVariance(_) => "cusum_var",
            TestSpec::Glr(_) => "glr",
            TestSpec::PageHinkley(_) => "page_hinkley",
            TestSpec::ParameterChange(_) => "param_change",
        }
    }

    /// The threshold setting.
    pub fn threshold(&self) -> Threshold {
        match self {
            TestSpec::ChiSquare(c) => c.threshold,
            TestSpec::Fisher(c) => c.threshold,
            TestSpec::Student(c) => c.threshold,
            TestSpec::Cusum(c) => c.threshold,
            TestSpec::CusumVariance(c) => c.threshold,
            TestSpec::Glr(c) => c.threshold,
            TestSpec::PageHinkley(c) => c.threshold,
            TestSpec::ParameterChange(c) => c.threshold,
        }
    }

    /// Replaces the threshold (e.g. with calibrated bounds).
    pub fn set_threshold(&mut self, threshold: Threshold) {
        match self {
            TestSpec::ChiSquare(c) => c.threshold = threshold,
            TestSpec::Fisher(c) => c.threshold = threshold,
            TestSpec::Student(c) => c.threshold = threshold,
            TestSpec::Cusum(c) => c.threshold = threshold,
            TestSpec::CusumVariance(c) => c.threshold = threshold,
            TestSpec::Glr(c) => c.threshold = threshold,
            TestSpec::PageHinkley(c) => c.threshold = threshold,
            TestSpec::ParameterChange(c) => c.threshold = threshold,
        }
    }

    /// Which tails a calibration must estimate: the window tests' configured mode (for the Student
    /// test the t statistic is signed, two-sided means both tails), `Upper` for the sequential and
    /// parameter tests (non-negative statistics, alarms on large values). Exhaustive on purpose: a
    /// new test must state its region.
    pub fn calibration_mode(&self) -> Mode {
        match self {
            TestSpec::ChiSquare(c) => c.mode,
            TestSpec::Fisher(c) => c.mode,
            TestSpec::Student(c) => c.mode,
            TestSpec::Cusum(_)
            | TestSpec::CusumVariance(_)
            | TestSpec::Glr(_)
            | TestSpec::PageHinkley(_)
            | TestSpec::ParameterChange(_) => Mode::Upper,
        }
    }

    /// True when the test's state depends on its own alarms (it restarts after one), so that a
    /// calibrated threshold needs a second copy of the test rather than a reclassification of its
    /// statistic. Exhaustive on purpose.
    pub fn restarts_after_alarm(&self) -> bool {
        match self {
            TestSpec::Cusum(c) => c.restart,
            TestSpec::CusumVariance(c) => c.restart,
            TestSpec::PageHinkley(c) => c.restart,
            TestSpec::Glr(c) => c.restart,
            TestSpec::ChiSquare(_)
            | TestSpec::Fisher(_)
            | TestSpec::Student(_)
            | TestSpec::ParameterChange(_) => false,
        }
    }

    /// A copy that never alarms (bounds (−∞, ∞)), for collecting statistics on fault-free runs:
    /// no alarm also means no restart, so a sequential test's statistic path is the unrestarted one
    /// (see [`crate::calibrate`]).
    pub fn for_calibration(&self) -> TestSpec {
        let mut s = self.clone();
        s.set_threshold(Threshold::Calibrated(Bounds::two_sided(
            f64::NEG_INFINITY,
            f64::INFINITY,
        )));
        s
    }

    /// Builds the test for scalar `T`.
    ///
    /// ```
    /// use fdi_tests::{ChiSquareConfig, TestSpec};
    /// let t = TestSpec::ChiSquare(ChiSquareConfig::default()).build::<f32>().unwrap();
    /// assert_eq!(t.name(), "chi2");
    /// ```
    pub fn build<T: Real>(&self) -> Result<Box<dyn ResidualTest<T>>, FdiError> {
        Ok(match self {
            TestSpec::ChiSquare(c) => Box::new(ChiSquare::<T>::new(*c)?),
            TestSpec::Fisher(c) => Box::new(Fisher::<T>::new(*c)?),
            TestSpec::Student(c) => Box::new(Student::<T>::new(*c)?),
            TestSpec::Cusum(c) => Box::new(Cusum::<T>::new(*c)?),
            TestSpec::CusumVariance(c) => Box::new(CusumVariance::<T>::new(*c)?),
            TestSpec::Glr(c) => Box::new(Glr::<T>::new(*c)?),
            TestSpec::PageHinkley(c) => Box::new(PageHinkley::<T>::new(*c)?),
            TestSpec::ParameterChange(c) => Box::new(ParameterChange::<T>::new(c.clone())?),
        })
    }

    /// Builds the test, wrapped in [`Persistent`] when `persistence` is given.
    pub fn build_with<T: Real>(
        &self,
        persistence: Option<PersistenceConfig>,
    ) -> Result<Box<dyn ResidualTest<T>>, FdiError> {
        let t = self.build::<T>()?;
        Ok(match persistence {
            None => t,
            Some(p) => Box::new(Persistent::new(t, p)?),
        })
    }
}

/// Builds one boxed test per spec, in order; the first invalid spec's error is returned.
///
/// ```
/// use fdi_tests::{build_bank, CusumConfig, StudentConfig, TestSpec};
/// let bank = build_bank::<f64>(&[
///     TestSpec::Student(StudentConfig::default()),
///     TestSpec::Cusum(CusumConfig::default()),
/// ]).unwrap();
/// let names: Vec<&str> = bank.iter().map(|t| t.name()).collect();
/// assert_eq!(names, ["student", "cusum"]);
/// ```
pub fn build_bank<T: Real>(specs: &[TestSpec]) -> Result<Vec<Box<dyn ResidualTest<T>>>, FdiError> {
    specs.iter().map(|s| s.build::<T>()).collect()
}

#[cfg(all(test, not(feature = "std")))]
mod no_std_tests {
    use super::*;
    use crate::common::Reference;
    use crate::{ChiSquareConfig, CusumConfig};

    #[test]
    fn nominal_alpha_thresholds_need_std() {
        let spec = TestSpec::ChiSquare(ChiSquareConfig::default());
        assert!(matches!(
            spec.build::<f32>(),
            Err(FdiError::Unsupported {
                what: "nominal threshold",
                ..
            })
        ));
        // Calibrated bounds, and the sequential tests' nominal h, need no quantile.
        let mut spec = spec;
        spec.set_threshold(Threshold::Calibrated(Bounds::two_sided(60.0, 140.0)));
        let mut t = spec.build::<f32>().unwrap();
        let k = Reference::Known {
            mean: 0.0,
            sigma: 1.0,
        };
        let mut c = TestSpec::Cusum(CusumConfig {
            reference: k,
            ..Default::default()
        })
        .build::<f32>()
        .unwrap();
        let o = fdi_traits::Observation::of_residual(0, 1.0f32);
        assert_eq!(t.update(&o), fdi_traits::Decision::Warmup);
        assert!(c.update(&o).statistic().is_some());
    }
}
