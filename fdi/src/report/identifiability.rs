//! Identifiability diagnostics of a run: is there information in the windows that "before" and
//! "after" average over? A run without it (no excitation, a constant or all-NaN column) would
//! otherwise report parameter ratios and isolate parameters from noise.
//!
//! Per window the diagnostics are the number of estimator updates N (non-missing samples) and the
//! condition number κ of the **normalised information matrix** C = D^{-1/2} M D^{-1/2}, where
//! M = (1/N) Σ φ(k)φ(k)ᵀ over the window and D = diag(M): C is the correlation matrix of the
//! regressors, invariant to their units (so the MLV's φ entries of 1e-5 m beside 1 V do not count
//! as bad conditioning). κ(C) = 1 for orthogonal regressors and grows without bound as they become
//! collinear; a regressor that is identically zero (D_ii = 0) has no information at all (κ = ∞).
//!
//! κ alone does not see a closed loop without external excitation: measurement noise fed back
//! through the controller excites every regressor (the default scenario with `amplitude = 0` has
//! κ ≈ 20–50) but carries no information that separates plant from controller, and the estimates
//! are biased. So where the excitation w(k) is known (simulated runs) it must also vary over the
//! window (`excitation_variance` > 0).
//!
//! The run is **identifiable** when both windows have N ≥ [`MIN_UPDATES_PER_PARAMETER`]·n_θ,
//! κ ≤ [`MAX_CONDITION`] and, where w is known, a non-constant w. Otherwise the summary says why, the command warns on stderr and nothing
//! is isolated. The eigenvalues come from nalgebra's symmetric eigen-decomposition with an iteration
//! cap (`SymmetricEigen::try_new`).

use nalgebra::DMatrix;
use serde::{Deserialize, Serialize};

use super::Num;
use crate::detector::{Observer, Sample, StepView};
use crate::error::AppError;

/// Largest condition number κ of the normalised information matrix that counts as identifiable.
/// 1/κ bounds the relative information of the worst-determined direction; at κ = 1e8 that is the
/// f64 precision left for it after one squaring (√ε ≈ 1.5e-8). The default scenario has κ ≈ 10²
/// to 10³ (measured, docs/errors.md).
pub const MAX_CONDITION: f64 = 1e8;

/// Fewest estimator updates per estimated parameter a window must have.
pub const MIN_UPDATES_PER_PARAMETER: u64 = 10;

/// Cap on the Jacobi/QR sweeps of the symmetric eigen-decomposition.
const EIGEN_ITERATIONS: usize = 10_000;

/// The diagnostics of one window.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct WindowExcitation {
    /// First sample of the window.
    pub from_sample: u64,
    /// One past its last sample.
    pub to_sample: u64,
    /// Estimator updates in the window (non-missing samples).
    pub updates: u64,
    /// κ of the normalised information matrix (`null`: undefined — no update, or a zero
    /// regressor).
    pub condition_number: Num,
    /// Regressors φᵢ (0-based) that were identically zero over the window.
    pub zero_regressors: Vec<usize>,
    /// Variance of the excitation w(k) over the window (`null`: w unknown, e.g. recorded data).
    pub excitation_variance: Num,
}

/// `identifiability` in `summary.json`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Identifiability {
    /// The window that "before" averages over.
    pub before: WindowExcitation,
    /// The window that "after" averages over.
    pub after: WindowExcitation,
    /// [`MAX_CONDITION`].
    pub max_condition_number: f64,
    /// [`MIN_UPDATES_PER_PARAMETER`] · n_θ.
    pub min_updates: u64,
    /// Both windows pass.
    pub identifiable: bool,
    /// Why not (`null` when identifiable).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub reason: Option<String>,
}

/// Sums φφᵀ over the "before" and "after" windows.
#[derive(Clone, Debug)]
pub struct ExcitationObserver {
    windows: [(u64, u64); 2],
    sums: [DMatrix<f64>; 2],
    count: [u64; 2],
    /// Per window: samples with a finite w, Σw, Σw² (shifted by the first w, for accuracy).
    w: [(u64, f64, f64, Option<f64>); 2],
    /// A sample of the window had an unknown (non-finite) w.
    w_unknown: [bool; 2],
}

impl ExcitationObserver {
    /// Windows in samples `[from, to)`, for `n` regressors.
    pub fn new(before: (u64, u64), after: (u64, u64), n: usize) -> Self {
        ExcitationObserver {
            windows: [before, after],
            sums: [DMatrix::zeros(n, n), DMatrix::zeros(n, n)],
            count: [0, 0],
            w: [(0, 0.0, 0.0, None); 2],
            w_unknown: [false; 2],
        }
    }

    fn window(&self, w: usize) -> WindowExcitation {
        let (from_sample, to_sample) = self.windows[w];
        let n = self.count[w];
        let m = &self.sums[w];
        let d: Vec<f64> = (0..m.nrows()).map(|i| m[(i, i)]).collect();
        let zero_regressors: Vec<usize> = d
            .iter()
            .enumerate()
            .filter(|(_, x)| x.is_nan() || **x <= 0.0)
            .map(|(i, _)| i)
            .collect();
        let condition = if n == 0 || !zero_regressors.is_empty() {
            f64::NAN
        } else {
            condition_number(m, &d)
        };
        let (nw, s1, s2, _) = self.w[w];
        let excitation_variance = if self.w_unknown[w] || nw == 0 {
            f64::NAN
        } else {
            let m = s1 / nw as f64;
            (s2 / nw as f64 - m * m).max(0.0)
        };
        WindowExcitation {
            from_sample,
            to_sample,
            updates: n,
            condition_number: Num(condition),
            zero_regressors,
            excitation_variance: Num(excitation_variance),
        }
    }

    /// The diagnostics for `n_params` estimated parameters.
    pub fn finish(&self, n_params: usize) -> Identifiability {
        let (before, after) = (self.window(0), self.window(1));
        let min_updates = MIN_UPDATES_PER_PARAMETER * n_params as u64;
        let mut why = Vec::new();
        for (name, w) in [("before", &before), ("after", &after)] {
            let span = format!(
                "the \"{name}\" window (samples {}..{})",
                w.from_sample, w.to_sample
            );
            if w.updates < min_updates {
                why.push(format!(
                    "{span} has {} estimator updates, fewer than {min_updates} ({MIN_UPDATES_PER_PARAMETER} per parameter): missing or non-finite data",
                    w.updates
                ));
            } else if !w.zero_regressors.is_empty() {
                why.push(format!(
                    "in {span} the regressors φ{:?} are identically zero: no excitation reaches them (a constant or all-zero column, or no excitation signal)",
                    w.zero_regressors
                ));
            } else if w.excitation_variance.0 == 0.0 {
                why.push(format!(
                    "in {span} the excitation w is constant: without external excitation the loop carries only noise fed back through the controller, which does not identify the plant (set [excitation] amplitude > 0)"
                ));
            } else if w.condition_number.0.is_nan() || w.condition_number.0 > MAX_CONDITION {
                why.push(format!(
                    "in {span} the normalised information matrix has condition number {:.3e} > {MAX_CONDITION:e}: the regressors are (nearly) collinear, the excitation is not persistent",
                    w.condition_number.0
                ));
            }
        }
        Identifiability {
            before,
            after,
            max_condition_number: MAX_CONDITION,
            min_updates,
            identifiable: why.is_empty(),
            reason: (!why.is_empty()).then(|| why.join("; ")),
        }
    }
}

/// κ of D^{-1/2} M D^{-1/2} (D = diag(M) > 0); infinite when it is singular or the eigen
/// decomposition does not converge within its cap.
fn condition_number(m: &DMatrix<f64>, d: &[f64]) -> f64 {
    let n = m.nrows();
    let c = DMatrix::from_fn(n, n, |i, j| m[(i, j)] / (d[i] * d[j]).sqrt());
    if c.iter().any(|x| !x.is_finite()) {
        return f64::INFINITY;
    }
    match nalgebra::SymmetricEigen::try_new(c, f64::EPSILON, EIGEN_ITERATIONS) {
        Some(e) => {
            let max = e.eigenvalues.iter().copied().fold(0.0, f64::max);
            let min = e.eigenvalues.iter().copied().fold(f64::INFINITY, f64::min);
            if min > 0.0 { max / min } else { f64::INFINITY }
        }
        None => f64::INFINITY,
    }
}

impl Observer for ExcitationObserver {
    fn on_step(&mut self, s: &Sample, v: &StepView<'_>) -> Result<(), AppError> {
        for w in 0..2 {
            let (lo, hi) = self.windows[w];
            if v.k >= lo && v.k < hi {
                if s.w.is_finite() {
                    let e = &mut self.w[w];
                    let w0 = *e.3.get_or_insert(s.w);
                    let d = s.w - w0;
                    e.0 += 1;
                    e.1 += d;
                    e.2 += d * d;
                } else {
                    self.w_unknown[w] = true;
                }
            }
        }
        if v.missing || v.phi.iter().any(|x| !x.is_finite()) {
            return Ok(());
        }
        for w in 0..2 {
            let (lo, hi) = self.windows[w];
            if v.k >= lo && v.k < hi {
                self.count[w] += 1;
                let s = &mut self.sums[w];
                for i in 0..v.phi.len() {
                    for j in 0..v.phi.len() {
                        s[(i, j)] += v.phi[i] * v.phi[j];
                    }
                }
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use fdi_traits::Decision;

    fn feed(obs: &mut ExcitationObserver, k: u64, phi: &[f64]) {
        // w unknown (as for recorded data): only φ counts.
        let s = Sample {
            w: f64::NAN,
            u: 0.0,
            y: 0.0,
        };
        let v = StepView {
            k,
            missing: false,
            eps: 0.0,
            phi,
            theta: &[],
            model: &[],
            decisions: &[] as &[Decision],
        };
        obs.on_step(&s, &v).unwrap();
    }

    #[test]
    fn orthogonal_regressors_have_condition_one() {
        // φ alternates e1, e2 (scaled differently): M = diag(a²/2, b²/2), C = I, κ = 1.
        let mut o = ExcitationObserver::new((0, 100), (100, 200), 2);
        for k in 0..200 {
            let phi = if k % 2 == 0 { [1e-5, 0.0] } else { [0.0, 3.0] };
            feed(&mut o, k, &phi);
        }
        let id = o.finish(2);
        assert!(id.identifiable, "{id:?}");
        assert_eq!(id.before.updates, 100);
        assert!((id.before.condition_number.0 - 1.0).abs() < 1e-12);
    }

    #[test]
    fn collinear_and_zero_regressors_are_not_identifiable() {
        // φ = (t, 2t): C = [[1, 1], [1, 1]] is singular.
        let mut o = ExcitationObserver::new((0, 50), (50, 100), 2);
        for k in 0..100 {
            let t = (k as f64).sin();
            feed(&mut o, k, &[t, 2.0 * t]);
        }
        let id = o.finish(2);
        assert!(!id.identifiable);
        assert!(
            id.reason.as_deref().unwrap().contains("collinear"),
            "{id:?}"
        );
        // φ₁ ≡ 0.
        let mut o = ExcitationObserver::new((0, 50), (50, 100), 2);
        for k in 0..100 {
            feed(&mut o, k, &[1.0 + k as f64, 0.0]);
        }
        let id = o.finish(2);
        assert_eq!(id.before.zero_regressors, [1]);
        assert!(id.reason.as_deref().unwrap().contains("identically zero"));
        // Too few updates: 15 < 10 · 2.
        let mut o = ExcitationObserver::new((0, 15), (15, 30), 2);
        for k in 0..30 {
            feed(&mut o, k, &[(k as f64).sin(), (k as f64).cos()]);
        }
        let id = o.finish(2);
        assert!(
            id.reason.as_deref().unwrap().contains("fewer than 20"),
            "{id:?}"
        );
    }

    #[test]
    fn a_constant_known_excitation_is_not_identifiable() {
        let mut o = ExcitationObserver::new((0, 50), (50, 100), 2);
        let phi = |k: u64| [(k as f64).sin(), (k as f64).cos()];
        for k in 0..100 {
            let v = StepView {
                k,
                missing: false,
                eps: 0.0,
                phi: &phi(k),
                theta: &[],
                model: &[],
                decisions: &[] as &[Decision],
            };
            // w = 0.5 before, a ±1 square wave after (variance 1).
            let w = if k < 50 {
                0.5
            } else if k % 2 == 0 {
                1.0
            } else {
                -1.0
            };
            o.on_step(&Sample { w, u: 0.0, y: 0.0 }, &v).unwrap();
        }
        let id = o.finish(2);
        assert_eq!(id.before.excitation_variance.0, 0.0);
        assert_eq!(id.after.excitation_variance.0, 1.0);
        assert!(!id.identifiable);
        let r = id.reason.unwrap();
        assert!(
            r.contains("\"before\"") && r.contains("constant") && !r.contains("\"after\""),
            "{r}"
        );
    }

    #[test]
    fn correlation_condition_by_hand() {
        // φ ∈ {(1, 1), (1, −1), (1, 1), (1, 3)} … use two points: (1, 0) and (1, 1) equally often:
        // M = [[1, 1/2], [1/2, 1/2]], C = [[1, 1/√2], [1/√2, 1]], κ = (1 + 1/√2)/(1 − 1/√2).
        let mut o = ExcitationObserver::new((0, 40), (40, 80), 2);
        for k in 0..80 {
            let phi = if k % 2 == 0 { [1.0, 0.0] } else { [1.0, 1.0] };
            feed(&mut o, k, &phi);
        }
        let r = std::f64::consts::FRAC_1_SQRT_2;
        let want = (1.0 + r) / (1.0 - r);
        let got = o.finish(2).before.condition_number.0;
        assert!((got - want).abs() < 1e-12 * want, "{got} vs {want}");
    }
}
