//! The built-in residual tests (SPEC 5), each with its own table `[tests.<name>]`, and the
//! whitening / adaptive scale every test's setup is wrapped in ([`Conditioning`]).

use std::sync::Arc;

use serde::{Deserialize, Serialize};

use fdi_tests::whiten::MAX_AR_ORDER;
use fdi_tests::{
    ChiSquare, ChiSquareConfig, Cusum, CusumConfig, CusumVariance, CusumVarianceConfig, Fisher,
    FisherConfig, FisherForm, Glr, GlrConfig, Mode, PageHinkley, PageHinkleyConfig, ParamReference,
    ParameterChange, ParameterChangeConfig, Reference, ScaleConfig, Scaled, Student, StudentConfig,
    Threshold, WhitenConfig, Whitened,
};
use fdi_traits::fixed::{Q15, Q31};
use fdi_traits::{FdiError, Real, ResidualTest};

use crate::registry::{ConfigIssue, TestContext, TestPlugin, TestSetup};

/// Which tails alarm.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Tails {
    /// Both tails (α/2 each).
    #[default]
    TwoSided,
    /// The upper tail only.
    Upper,
}

impl Tails {
    fn mode(self) -> Mode {
        match self {
            Tails::TwoSided => Mode::TwoSided,
            Tails::Upper => Mode::Upper,
        }
    }

    fn of(m: Mode) -> Tails {
        match m {
            Mode::TwoSided => Tails::TwoSided,
            Mode::Upper => Tails::Upper,
        }
    }
}

fn check_window(ctx: &TestContext, window: usize) -> Result<(), ConfigIssue> {
    if window < 2 {
        return Err(ConfigIssue::new(
            "window",
            format!("must be ≥ 2 samples, got {window}"),
        ));
    }
    if let Reference::Window { len, .. } = ctx.reference
        && len < window
    {
        return Err(ConfigIssue::new(
            "window",
            format!(
                "{window} samples is longer than the reference window ({len} samples, tests.reference_start..reference_end)"
            ),
        ));
    }
    Ok(())
}

/// α in (0, 1) with each tail α/2 at least the quantiles' smallest supported tail
/// ([`fdi_tests::quantiles::MIN_TAIL`]), so the message blames `alpha`, not a derived probability.
fn check_alpha(alpha: f64) -> Result<(), ConfigIssue> {
    ConfigIssue::open_interval("alpha", alpha, 0.0, 1.0)?;
    let min = 2.0 * fdi_tests::quantiles::MIN_TAIL;
    if alpha < min || 1.0 - alpha < min {
        return Err(ConfigIssue::new(
            "alpha",
            format!(
                "{alpha:e} is too close to 0 or 1: the thresholds need α/2 and 1 − α/2 at least {:e} from 0 and 1",
                fdi_tests::quantiles::MIN_TAIL
            ),
        ));
    }
    Ok(())
}

/// `[tests.chi2]`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ChiSquareTable {
    /// Window length n, samples.
    pub window: usize,
    /// Nominal level α (the paper's ξ).
    pub alpha: f64,
    /// `two_sided` (the paper) | `upper`.
    pub mode: Tails,
    /// Exact n·F(n, N_ref − 1) quantiles with the estimated σ̂0 (`false`: the paper's χ²(n)).
    pub exact_reference: bool,
}

impl Default for ChiSquareTable {
    fn default() -> Self {
        let d = ChiSquareConfig::default();
        ChiSquareTable {
            window: d.window,
            alpha: d.alpha,
            mode: Tails::TwoSided,
            exact_reference: d.exact_reference,
        }
    }
}

/// χ² window test (eq. 14).
pub struct ChiSquareTest;

impl TestPlugin for ChiSquareTest {
    const NAME: &'static str = "chi2";
    const ABOUT: &'static str =
        "windowed χ² of r = ε/σ̂0 (eq. 14); exact n·F(n, N_ref − 1) thresholds";
    type Config = ChiSquareTable;
    fn validate(c: &ChiSquareTable, ctx: &TestContext) -> Result<(), ConfigIssue> {
        check_window(ctx, c.window)?;
        check_alpha(c.alpha)
    }
    fn calibration_region(c: &ChiSquareTable) -> Mode {
        c.mode.mode()
    }
    fn restarts_after_alarm(_: &ChiSquareTable) -> bool {
        false
    }
    fn statistic_label(_: &ChiSquareTable) -> String {
        "χ² statistic β(k)".into()
    }
    fn log_scale(_: &ChiSquareTable) -> bool {
        true
    }
    fn build<T: Real>(
        c: &ChiSquareTable,
        ctx: &TestContext,
        threshold: Threshold,
    ) -> Result<Box<dyn ResidualTest<T>>, FdiError> {
        Ok(Box::new(ChiSquare::<T>::new(ChiSquareConfig {
            window: c.window,
            alpha: c.alpha,
            mode: c.mode.mode(),
            reference: ctx.reference,
            threshold,
            exact_reference: c.exact_reference,
            ..Default::default()
        })?))
    }
}

/// Fisher's forms, as written in scenario files.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum FisherFormName {
    /// Sample variances (the paper, eq. 15).
    #[default]
    Centred,
    /// Mean squares (sees a mean shift).
    MeanSquare,
}

/// `[tests.fisher]`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct FisherTable {
    /// Window length n1, samples.
    pub window: usize,
    /// Nominal level α.
    pub alpha: f64,
    /// `two_sided` (the paper) | `upper`.
    pub mode: Tails,
    /// `centred` (the paper) | `mean_square`.
    pub form: FisherFormName,
}

impl Default for FisherTable {
    fn default() -> Self {
        let d = FisherConfig::default();
        FisherTable {
            window: d.window,
            alpha: d.alpha,
            mode: Tails::TwoSided,
            form: FisherFormName::Centred,
        }
    }
}

/// Fisher variance-ratio window test (eq. 15).
pub struct FisherTest;

impl TestPlugin for FisherTest {
    const NAME: &'static str = "fisher";
    const ABOUT: &'static str = "variance ratio s1²/s2² of the window to the reference (eq. 15)";
    type Config = FisherTable;
    fn validate(c: &FisherTable, ctx: &TestContext) -> Result<(), ConfigIssue> {
        check_window(ctx, c.window)?;
        check_alpha(c.alpha)
    }
    fn calibration_region(c: &FisherTable) -> Mode {
        c.mode.mode()
    }
    fn restarts_after_alarm(_: &FisherTable) -> bool {
        false
    }
    fn statistic_label(_: &FisherTable) -> String {
        "Fisher ratio F(k)".into()
    }
    fn log_scale(_: &FisherTable) -> bool {
        true
    }
    fn monitors_variance(_: &FisherTable) -> bool {
        true
    }
    fn build<T: Real>(
        c: &FisherTable,
        ctx: &TestContext,
        threshold: Threshold,
    ) -> Result<Box<dyn ResidualTest<T>>, FdiError> {
        Ok(Box::new(Fisher::<T>::new(FisherConfig {
            window: c.window,
            alpha: c.alpha,
            mode: c.mode.mode(),
            form: match c.form {
                FisherFormName::Centred => FisherForm::Centred,
                FisherFormName::MeanSquare => FisherForm::MeanSquare,
            },
            reference: ctx.reference,
            threshold,
            ..Default::default()
        })?))
    }
}

/// `[tests.student]`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct StudentTable {
    /// Window length n, samples.
    pub window: usize,
    /// Nominal level α.
    pub alpha: f64,
    /// `two_sided` | `upper` (the t statistic is signed: two-sided alarms on both tails).
    pub mode: Tails,
}

impl Default for StudentTable {
    fn default() -> Self {
        let d = StudentConfig::default();
        StudentTable {
            window: d.window,
            alpha: d.alpha,
            mode: Tails::TwoSided,
        }
    }
}

/// Student mean test (eq. 16, corrected).
pub struct StudentTest;

impl TestPlugin for StudentTest {
    const NAME: &'static str = "student";
    const ABOUT: &'static str = "Student t of the window mean against μ̂0 (eq. 16, exact with μ̂0)";
    type Config = StudentTable;
    fn validate(c: &StudentTable, ctx: &TestContext) -> Result<(), ConfigIssue> {
        check_window(ctx, c.window)?;
        check_alpha(c.alpha)
    }
    fn calibration_region(c: &StudentTable) -> Mode {
        c.mode.mode()
    }
    fn restarts_after_alarm(_: &StudentTable) -> bool {
        false
    }
    fn statistic_label(_: &StudentTable) -> String {
        "Student t(k)".into()
    }
    fn build<T: Real>(
        c: &StudentTable,
        ctx: &TestContext,
        threshold: Threshold,
    ) -> Result<Box<dyn ResidualTest<T>>, FdiError> {
        Ok(Box::new(Student::<T>::new(StudentConfig {
            window: c.window,
            alpha: c.alpha,
            mode: c.mode.mode(),
            reference: ctx.reference,
            threshold,
            ..Default::default()
        })?))
    }
}

/// `[tests.cusum]`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct CusumTable {
    /// Drift ν, in units of σ̂0.
    pub drift: f64,
    /// Threshold h.
    pub h: f64,
    /// `two_sided` (g+ and g−) | `upper` (g+ only).
    pub mode: Tails,
    /// Restart the sums after an alarm.
    pub restart: bool,
}

impl Default for CusumTable {
    fn default() -> Self {
        let d = CusumConfig::default();
        CusumTable {
            drift: d.drift,
            h: d.h,
            mode: Tails::of(d.mode),
            restart: d.restart,
        }
    }
}

/// Two-sided CUSUM for a mean shift of r.
pub struct CusumTest;

impl TestPlugin for CusumTest {
    const NAME: &'static str = "cusum";
    const ABOUT: &'static str = "Page CUSUM for a mean shift of r: max(g+, g−) > h";
    type Config = CusumTable;
    fn validate(c: &CusumTable, _: &TestContext) -> Result<(), ConfigIssue> {
        ConfigIssue::non_negative("drift", c.drift)?;
        ConfigIssue::positive("h", c.h)
    }
    fn calibration_region(_: &CusumTable) -> Mode {
        // max(g+, g−) ≥ 0 alarms on large values only, whichever side drifted.
        Mode::Upper
    }
    fn restarts_after_alarm(c: &CusumTable) -> bool {
        c.restart
    }
    fn statistic_label(_: &CusumTable) -> String {
        "CUSUM max(g+, g−)".into()
    }
    fn build<T: Real>(
        c: &CusumTable,
        ctx: &TestContext,
        threshold: Threshold,
    ) -> Result<Box<dyn ResidualTest<T>>, FdiError> {
        Ok(Box::new(Cusum::<T>::new(CusumConfig {
            drift: c.drift,
            h: c.h,
            mode: c.mode.mode(),
            reference: ctx.reference,
            threshold,
            restart: c.restart,
            ..Default::default()
        })?))
    }
}

/// `[tests.cusum_var]`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct CusumVarianceTable {
    /// Variance ratio κ the test is tuned to (σ² → κσ²).
    pub ratio: f64,
    /// Threshold h.
    pub h: f64,
    /// Restart after an alarm.
    pub restart: bool,
}

impl Default for CusumVarianceTable {
    fn default() -> Self {
        let d = CusumVarianceConfig::default();
        CusumVarianceTable {
            ratio: d.ratio,
            h: d.h,
            restart: d.restart,
        }
    }
}

/// CUSUM for a variance increase.
pub struct CusumVarianceTest;

impl TestPlugin for CusumVarianceTest {
    const NAME: &'static str = "cusum_var";
    const ABOUT: &'static str = "log-likelihood-ratio CUSUM for a variance increase σ² → κσ²";
    type Config = CusumVarianceTable;
    fn validate(c: &CusumVarianceTable, _: &TestContext) -> Result<(), ConfigIssue> {
        if !(c.ratio > 1.0 && c.ratio.is_finite()) {
            return Err(ConfigIssue::new(
                "ratio",
                format!("must be a finite number > 1, got {}", c.ratio),
            ));
        }
        ConfigIssue::positive("h", c.h)
    }
    fn calibration_region(_: &CusumVarianceTable) -> Mode {
        Mode::Upper
    }
    fn restarts_after_alarm(c: &CusumVarianceTable) -> bool {
        c.restart
    }
    fn statistic_label(_: &CusumVarianceTable) -> String {
        "variance CUSUM".into()
    }
    fn log_scale(_: &CusumVarianceTable) -> bool {
        true
    }
    fn monitors_variance(_: &CusumVarianceTable) -> bool {
        true
    }
    fn build<T: Real>(
        c: &CusumVarianceTable,
        ctx: &TestContext,
        threshold: Threshold,
    ) -> Result<Box<dyn ResidualTest<T>>, FdiError> {
        Ok(Box::new(CusumVariance::<T>::new(CusumVarianceConfig {
            ratio: c.ratio,
            h: c.h,
            reference: ctx.reference,
            threshold,
            restart: c.restart,
            ..Default::default()
        })?))
    }
}

/// `[tests.glr]`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct GlrTable {
    /// Onsets searched, samples back.
    pub window: usize,
    /// Threshold h.
    pub h: f64,
    /// `two_sided` | `upper`.
    pub mode: Tails,
    /// Restart after an alarm.
    pub restart: bool,
}

impl Default for GlrTable {
    fn default() -> Self {
        let d = GlrConfig::default();
        GlrTable {
            window: d.window,
            h: d.h,
            mode: Tails::of(d.mode),
            restart: d.restart,
        }
    }
}

/// Windowed GLR for a mean change of unknown size.
pub struct GlrTest;

impl TestPlugin for GlrTest {
    const NAME: &'static str = "glr";
    const ABOUT: &'static str = "windowed GLR for a mean change of unknown size and onset";
    type Config = GlrTable;
    fn validate(c: &GlrTable, ctx: &TestContext) -> Result<(), ConfigIssue> {
        check_window(ctx, c.window)?;
        ConfigIssue::positive("h", c.h)
    }
    fn calibration_region(_: &GlrTable) -> Mode {
        Mode::Upper
    }
    fn restarts_after_alarm(c: &GlrTable) -> bool {
        c.restart
    }
    fn statistic_label(_: &GlrTable) -> String {
        "GLR statistic".into()
    }
    fn build<T: Real>(
        c: &GlrTable,
        ctx: &TestContext,
        threshold: Threshold,
    ) -> Result<Box<dyn ResidualTest<T>>, FdiError> {
        Ok(Box::new(Glr::<T>::new(GlrConfig {
            window: c.window,
            h: c.h,
            mode: c.mode.mode(),
            reference: ctx.reference,
            threshold,
            restart: c.restart,
            ..Default::default()
        })?))
    }
}

/// `[tests.page_hinkley]`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct PageHinkleyTable {
    /// Tolerance δ, in units of σ̂0.
    pub delta: f64,
    /// Threshold h.
    pub h: f64,
    /// `two_sided` | `upper`.
    pub mode: Tails,
    /// Restart after an alarm.
    pub restart: bool,
}

impl Default for PageHinkleyTable {
    fn default() -> Self {
        let d = PageHinkleyConfig::default();
        PageHinkleyTable {
            delta: d.delta,
            h: d.h,
            mode: Tails::of(d.mode),
            restart: d.restart,
        }
    }
}

/// Page–Hinkley test.
pub struct PageHinkleyTest;

impl TestPlugin for PageHinkleyTest {
    const NAME: &'static str = "page_hinkley";
    const ABOUT: &'static str = "Page–Hinkley: CUSUM of r about its running mean";
    type Config = PageHinkleyTable;
    fn validate(c: &PageHinkleyTable, _: &TestContext) -> Result<(), ConfigIssue> {
        ConfigIssue::non_negative("delta", c.delta)?;
        ConfigIssue::positive("h", c.h)
    }
    fn calibration_region(_: &PageHinkleyTable) -> Mode {
        Mode::Upper
    }
    fn restarts_after_alarm(c: &PageHinkleyTable) -> bool {
        c.restart
    }
    fn statistic_label(_: &PageHinkleyTable) -> String {
        "Page–Hinkley statistic".into()
    }
    fn build<T: Real>(
        c: &PageHinkleyTable,
        ctx: &TestContext,
        threshold: Threshold,
    ) -> Result<Box<dyn ResidualTest<T>>, FdiError> {
        Ok(Box::new(PageHinkley::<T>::new(PageHinkleyConfig {
            delta: c.delta,
            h: c.h,
            mode: c.mode.mode(),
            reference: ctx.reference,
            threshold,
            restart: c.restart,
            ..Default::default()
        })?))
    }
}

/// `[tests.param_change]`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ParameterChangeTable {
    /// Nominal level α (χ²(p) quantile).
    pub alpha: f64,
    /// Add the reference covariance to the current one (both estimates uncertain).
    pub add_reference_covariance: bool,
}

impl Default for ParameterChangeTable {
    fn default() -> Self {
        ParameterChangeTable {
            alpha: 0.1,
            add_reference_covariance: ParameterChangeConfig::default().add_reference_covariance,
        }
    }
}

/// Mahalanobis distance of θ̂ from its reference value.
pub struct ParameterChangeTest;

impl TestPlugin for ParameterChangeTest {
    const NAME: &'static str = "param_change";
    const ABOUT: &'static str = "Mahalanobis distance of θ̂ from its reference value, ~χ²(p)";
    type Config = ParameterChangeTable;
    fn validate(c: &ParameterChangeTable, _: &TestContext) -> Result<(), ConfigIssue> {
        check_alpha(c.alpha)
    }
    fn calibration_region(_: &ParameterChangeTable) -> Mode {
        Mode::Upper
    }
    fn restarts_after_alarm(_: &ParameterChangeTable) -> bool {
        false
    }
    fn statistic_label(_: &ParameterChangeTable) -> String {
        "Mahalanobis distance".into()
    }
    fn build<T: Real>(
        c: &ParameterChangeTable,
        ctx: &TestContext,
        threshold: Threshold,
    ) -> Result<Box<dyn ResidualTest<T>>, FdiError> {
        let (start, len) = match ctx.reference {
            Reference::Window { start, len } => (start, len),
            Reference::Known { .. } => (0, 0),
        };
        Ok(Box::new(ParameterChange::<T>::new(
            ParameterChangeConfig {
                n_params: ctx.n_params,
                alpha: c.alpha,
                reference: ParamReference::Window { start, len },
                covariance_scale: ctx.covariance_scale,
                add_reference_covariance: c.add_reference_covariance,
                threshold,
                ..Default::default()
            },
        )?))
    }
}

// ---------------------------------------------------------------------------------------------
// Whitening and adaptive scale of the residual, for every residual test plug-in
// ---------------------------------------------------------------------------------------------

/// `[tests.whiten]` and `[tests.scale]` resolved: what every test of the bank is wrapped in
/// ([`fdi_tests::Whitened`], [`fdi_tests::Scaled`]). The test plug-ins do not know about it: the
/// wrapping happens on their [`TestSetup`], so their calibration runs the same wrapped tests.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Conditioning {
    /// The AR prewhitening, if on.
    pub whiten: Option<WhitenConfig>,
    /// The EWMA scale, if on (applied to the tests in [`Conditioning::resolve`]'s list).
    pub scale: Option<ScaleConfig>,
}

impl Conditioning {
    /// Validates `[tests.whiten]` / `[tests.scale]` against the enabled `tests` (their setups) and
    /// returns the conditioning and, per test, whether it is scaled. Errors name the dotted key.
    pub fn resolve(
        section: &crate::scenario::TestsSection,
        ctx: &TestContext,
        tests: &[Arc<dyn TestSetup>],
    ) -> Result<(Conditioning, Vec<bool>), (String, String)> {
        if let Some(t) = tests
            .iter()
            .find(|t| crate::scenario::TESTS_OPTION_TABLES.contains(&t.name()))
        {
            return Err((
                "tests.enabled".into(),
                format!(
                    "a residual test plug-in may not be called `{}`: `[tests.{}]` is the table of the option of that name",
                    t.name(),
                    t.name()
                ),
            ));
        }
        let mut c = Conditioning::default();
        if let Some(w) = &section.whiten {
            if w.max_order > MAX_AR_ORDER {
                return Err((
                    "tests.whiten.max_order".into(),
                    format!("must be 0..={MAX_AR_ORDER}, got {}", w.max_order),
                ));
            }
            c.whiten = Some(WhitenConfig {
                max_order: w.max_order,
                reference: ctx.reference,
            });
        }
        let mut scaled = vec![false; tests.len()];
        if let Some(s) = &section.scale {
            let samples = match (s.half_life, s.half_life_samples) {
                (Some(t), None) => {
                    if !(t.is_finite() && t > 0.0) {
                        return Err((
                            "tests.scale.half_life".into(),
                            format!("must be a finite number of seconds > 0, got {t}"),
                        ));
                    }
                    t / ctx.dt
                }
                (None, Some(n)) => {
                    if !(n.is_finite() && n > 0.0) {
                        return Err((
                            "tests.scale.half_life_samples".into(),
                            format!("must be a finite number of samples > 0, got {n}"),
                        ));
                    }
                    n
                }
                _ => {
                    return Err((
                        "tests.scale".into(),
                        "give exactly one of `half_life` (seconds) and `half_life_samples`".into(),
                    ));
                }
            };
            c.scale = Some(ScaleConfig {
                half_life: samples,
                reference: ctx.reference,
            });
            if s.tests.is_empty() {
                for (i, t) in tests.iter().enumerate() {
                    scaled[i] = !t.monitors_variance();
                }
            } else {
                for (j, name) in s.tests.iter().enumerate() {
                    let Some(i) = tests.iter().position(|t| t.name() == name) else {
                        return Err((
                            "tests.scale.tests".into(),
                            format!(
                                "entry {j} `{name}` is not an enabled residual test; enabled: {:?}",
                                tests.iter().map(|t| t.name()).collect::<Vec<_>>()
                            ),
                        ));
                    };
                    // A variance test listed explicitly is scaled too (opt-in): it then sees a
                    // change of variance only for a few half-lives, like χ² (docs/diagnostics.md).
                    scaled[i] = true;
                }
            }
        }
        if let (true, Reference::Window { len, .. }) =
            (c.whiten.is_some() || c.scale.is_some(), ctx.reference)
            && len < 10
        {
            return Err((
                "tests.reference_end".into(),
                format!(
                    "whitening and scaling fit on the reference window, which needs ≥ 10 samples, got {len}"
                ),
            ));
        }
        Ok((c, scaled))
    }

    /// `setup` wrapped in the conditioning (`scaled`: with the scale); itself when nothing is on.
    pub fn apply(&self, setup: Arc<dyn TestSetup>, scaled: bool) -> Arc<dyn TestSetup> {
        let scale = self.scale.filter(|_| scaled);
        if self.whiten.is_none() && scale.is_none() {
            return setup;
        }
        Arc::new(Conditioned {
            inner: setup,
            whiten: self.whiten,
            scale,
        })
    }
}

/// A test setup whose tests are built wrapped: `Whitened<Scaled<test>>` (each part if on). Tests
/// that read θ̂ and P rather than the residual (`needs_covariance`, the parameter-change test) are
/// built unwrapped.
#[derive(Debug)]
struct Conditioned {
    inner: Arc<dyn TestSetup>,
    whiten: Option<WhitenConfig>,
    scale: Option<ScaleConfig>,
}

impl Conditioned {
    fn wrap<T: Real>(
        &self,
        t: Box<dyn ResidualTest<T>>,
    ) -> Result<Box<dyn ResidualTest<T>>, FdiError> {
        if t.needs_covariance() {
            return Ok(t);
        }
        let t: Box<dyn ResidualTest<T>> = match self.scale {
            Some(s) => Box::new(Scaled::new(t, s)?),
            None => t,
        };
        Ok(match self.whiten {
            Some(w) => Box::new(Whitened::new(t, w)?),
            None => t,
        })
    }
}

impl TestSetup for Conditioned {
    fn name(&self) -> &'static str {
        self.inner.name()
    }
    fn config_json(&self) -> serde_json::Value {
        self.inner.config_json()
    }
    fn calibration_region(&self) -> Mode {
        self.inner.calibration_region()
    }
    fn restarts_after_alarm(&self) -> bool {
        self.inner.restarts_after_alarm()
    }
    fn statistic_label(&self) -> String {
        self.inner.statistic_label()
    }
    fn log_scale(&self) -> bool {
        self.inner.log_scale()
    }
    fn monitors_variance(&self) -> bool {
        self.inner.monitors_variance()
    }
    fn build_f64(&self, th: Threshold) -> Result<Box<dyn ResidualTest<f64>>, FdiError> {
        self.wrap(self.inner.build_f64(th)?)
    }
    fn build_f32(&self, th: Threshold) -> Result<Box<dyn ResidualTest<f32>>, FdiError> {
        self.wrap(self.inner.build_f32(th)?)
    }
    fn build_q15(&self, th: Threshold) -> Result<Box<dyn ResidualTest<Q15>>, FdiError> {
        self.wrap(self.inner.build_q15(th)?)
    }
    fn build_q31(&self, th: Threshold) -> Result<Box<dyn ResidualTest<Q31>>, FdiError> {
        self.wrap(self.inner.build_q31(th)?)
    }
}

#[cfg(test)]
mod conditioning_tests {
    use crate::error::AppError;
    use crate::experiment::{Experiment, Overrides};
    use crate::scenario::Scenario;
    use fdi_traits::{Observation, ResidualTest};

    const BASE: &str = "[run]\nduration = 0.3\n[tests]\nreference_start = 0.05\nreference_end = 0.15\nhorizon = 0.05\ncalibrate = false\n[fault]\nonset = 0.22\n";

    fn resolve(extra: &str) -> Result<Experiment, AppError> {
        let sc = Scenario::from_toml(&format!("{BASE}{extra}"), "t.toml")?;
        Experiment::resolve(&crate::plugins::builtin(), &sc, Overrides::default())
    }

    fn refused(extra: &str, key: &str, words: &str) {
        match resolve(extra) {
            Err(AppError::ConfigValue { key: k, reason, .. }) => {
                assert_eq!(k, key, "{reason}");
                assert!(reason.contains(words), "{reason}");
            }
            Err(e) => panic!("{extra}: {e}"),
            Ok(_) => panic!("{extra}: accepted"),
        }
    }

    #[test]
    fn every_validation_branch_names_its_key() {
        refused(
            "[tests.whiten]\nmax_order = 65\n",
            "tests.whiten.max_order",
            "0..=64",
        );
        refused("[tests.scale]\n", "tests.scale", "exactly one");
        refused(
            "[tests.scale]\nhalf_life = 0.1\nhalf_life_samples = 10\n",
            "tests.scale",
            "exactly one",
        );
        refused(
            "[tests.scale]\nhalf_life = -1.0\n",
            "tests.scale.half_life",
            "> 0",
        );
        refused(
            "[tests.scale]\nhalf_life_samples = 0.0\n",
            "tests.scale.half_life_samples",
            "> 0",
        );
        refused(
            "[tests.scale]\nhalf_life = 0.1\ntests = [\"glr\"]\n",
            "tests.scale.tests",
            "not an enabled",
        );
        // an unknown key inside the option tables is a parse error naming it
        let e = Scenario::from_toml(&format!("{BASE}[tests.whiten]\norder = 3\n"), "t.toml")
            .unwrap_err()
            .to_string();
        assert!(e.contains("order"), "{e}");
    }

    #[test]
    fn a_variance_test_is_scaled_only_when_listed() {
        // σ grows from 1 to 1.6 after the reference window [500, 1500): the plain Fisher test
        // alarms on the drift; listed in tests.scale.tests it sees e/σ̂(k) and (almost) does not.
        let mut r = fdi_traits::testing::rng(7);
        let e: Vec<f64> = (0..3000u64)
            .map(|k| {
                let s = 1.0 + 0.6 * (k.saturating_sub(1500) as f64 / 1500.0);
                s * fdi_traits::testing::standard_normal(&mut r)
            })
            .collect();
        let count = |exp: &Experiment| -> u64 {
            let mut t = exp.tests[1]
                .build_f64(fdi_tests::Threshold::Nominal)
                .unwrap();
            assert_eq!(t.name(), "fisher");
            e.iter()
                .enumerate()
                .map(|(k, &v)| t.update(&Observation::of_residual(k as u64, v)).is_alarm() as u64)
                .sum()
        };
        let plain = count(&resolve("[tests.scale]\nhalf_life = 0.02\n").unwrap());
        let listed =
            count(&resolve("[tests.scale]\nhalf_life = 0.02\ntests = [\"fisher\"]\n").unwrap());
        assert!(plain > 500, "unscaled by default: {plain} alarms");
        // (≈ α·1500 = 150 alarms expected without drift; the EWMA's lag behind the ramp adds some.)
        assert!(listed * 3 < plain, "listed {listed}, default {plain}");
    }

    #[test]
    fn the_options_wrap_every_test_without_the_plugins_knowing() {
        let plain = resolve("").unwrap();
        let exp =
            resolve("[tests.whiten]\nmax_order = 4\n[tests.scale]\nhalf_life = 0.02\n").unwrap();
        let names: Vec<&str> = exp.tests.iter().map(|t| t.name()).collect();
        assert_eq!(names, ["chi2", "fisher", "student"]);
        // AR(1) residual: the wrapped χ² sees a whitened, scaled stream, the plain one does not.
        let mut r = fdi_traits::testing::rng(1);
        let mut x = 0.0;
        let e: Vec<f64> = (0..3000)
            .map(|_| {
                x = 0.9 * x + fdi_traits::testing::standard_normal(&mut r);
                x
            })
            .collect();
        let count = |t: &mut dyn ResidualTest<f64>| -> u64 {
            e.iter()
                .enumerate()
                .map(|(k, &v)| t.update(&Observation::of_residual(k as u64, v)).is_alarm() as u64)
                .sum()
        };
        let th = fdi_tests::Threshold::Nominal;
        let mut a = plain.tests[0].build_f64(th).unwrap();
        let mut b = exp.tests[0].build_f64(th).unwrap();
        let (na, nb) = (count(a.as_mut()), count(b.as_mut()));
        assert!(nb * 3 < na, "plain {na} alarms, wrapped {nb}");
        // Fisher monitors the variance: whitened but not scaled by default.
        assert!(exp.tests[1].monitors_variance());
        // f32 builds too, and the parameter-change test is left as it is.
        exp.tests[2].build_f32(th).unwrap();
        let text = BASE.replace("[tests]\n", "[tests]\nenabled = [\"param_change\"]\n");
        let sc = Scenario::from_toml(&format!("{text}[tests.whiten]\n"), "t.toml").unwrap();
        let pc =
            Experiment::resolve(&crate::plugins::builtin(), &sc, Overrides::default()).unwrap();
        assert!(pc.tests[0].build_f64(th).unwrap().needs_covariance());
    }
}
