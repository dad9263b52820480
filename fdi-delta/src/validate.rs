//! Model validation on held-out data, as MATLAB's `compare`: the identified model's one-step-ahead
//! prediction and its simulation from the input alone, each scored by the normalised-RMSE fit
//! `100·(1 − ‖y − ŷ‖/‖y − ȳ‖)` per cent (100: perfect; 0: no better than the mean; negative: worse).
//!
//! Any linear [`ModelStructure`] is simulated through its own regression, so no structure needs to
//! hand out a transfer function: at sample k the regression residual with a frozen θ,
//! `e(y) = target(k) − φ(k)ᵀθ`, is affine in the sample's output y (the filters are linear), so two
//! trial evaluations on copies of the filter state give its root `ŷ(k) = −e(0)/((e(s) − e(0))/s)`:
//! the output the model predicts from the past. Then the state advances with
//!
//! * the **measured** y(k): ŷ is the **one-step prediction**. For the SVF structures this is the
//!   prediction of the model A(δ)y = B(δ)u + E(δ)e that least squares on the filtered regression
//!   fits (noise model E/A, E the SVF polynomial), and y − ŷ is the estimator's a-priori residual
//!   at θ;
//! * the predicted ŷ(k) itself: ŷ is the **simulation** (noise-free model driven by u only), the
//!   stricter test.
//!
//! Before `start` the filters run on the measured data (their state at `start` is the initial
//! condition of both, as `compare` estimates one from past data); a non-finite sample there holds
//! them (the detector's NaN policy). A simulation whose magnitude exceeds `limit` (an unstable
//! model: an open-loop unstable plant identified in closed loop, like the MLV, cannot be simulated
//! from its input alone) is cut there: its values become NaN from that sample on, and
//! [`nrmse_fit`] refuses them.
//!
//! ```
//! use fdi_delta::validate::nrmse_fit;
//! // y = [1, 2, 3, 4], ŷ = [1, 2, 3, 5]: ‖y − ŷ‖ = 1, ‖y − ȳ‖ = √5.
//! let fit = nrmse_fit(&[1.0, 2.0, 3.0, 4.0], &[1.0, 2.0, 3.0, 5.0]).unwrap();
//! assert!((fit - 100.0 * (1.0 - 1.0 / 5f64.sqrt())).abs() < 1e-12);
//! ```

use alloc::format;
use alloc::vec::Vec;

use nalgebra::DefaultAllocator;

use fdi_traits::{FdiError, ModelStructure, PVec, ParamAlloc, Real};

/// `100·(1 − ‖y − ŷ‖₂/‖y − ȳ‖₂)`, MATLAB `compare`'s NRMSE fit in per cent. Errors: different
/// lengths, fewer than 2 samples, a non-finite value, or a constant `y` (the fit is undefined).
pub fn nrmse_fit(y: &[f64], yhat: &[f64]) -> Result<f64, FdiError> {
    if y.len() != yhat.len() {
        return Err(FdiError::DimensionMismatch {
            what: "prediction",
            expected: y.len(),
            found: yhat.len(),
        });
    }
    if y.len() < 2 {
        return Err(FdiError::invalid("y", "need at least 2 samples"));
    }
    if let Some(i) = y.iter().chain(yhat).position(|v| !v.is_finite()) {
        return Err(FdiError::NonFinite {
            what: if i < y.len() { "output" } else { "prediction" },
            step: (i % y.len()) as u64,
        });
    }
    let mean = y.iter().sum::<f64>() / y.len() as f64;
    let (mut err, mut var) = (0.0, 0.0);
    for (a, b) in y.iter().zip(yhat) {
        err += (a - b) * (a - b);
        var += (a - mean) * (a - mean);
    }
    if var <= 0.0 {
        return Err(FdiError::invalid(
            "y",
            "the output is constant on the segment: the fit is undefined",
        ));
    }
    Ok(100.0 * (1.0 - libm::sqrt(err) / libm::sqrt(var)))
}

/// A model's predictions of `y[start..]`.
#[derive(Clone, Debug, PartialEq)]
pub struct Predictions {
    /// One-step-ahead predictions.
    pub one_step: Vec<f64>,
    /// Simulated output (NaN from the sample where it left the f64 range, if it did).
    pub simulated: Vec<f64>,
}

fn root<M: ModelStructure>(
    model: &M,
    st: &M::State,
    k: u64,
    u: M::T,
    theta: &PVec<M::T, M::Np>,
    s: M::T,
) -> Result<M::T, FdiError>
where
    DefaultAllocator: ParamAlloc<M::Np>,
{
    let e = |y: M::T| {
        let mut c = st.clone();
        let r = model.regress(&mut c, k, u, y);
        r.y - r.phi.dot(theta)
    };
    let e0 = e(M::T::lit(0.0));
    let slope = (e(s) - e0) / s;
    if slope == M::T::lit(0.0) || !slope.to_f64().is_finite() {
        return Err(FdiError::Unsupported {
            what: "model validation",
            reason: format!(
                "the structure's target does not depend on the output at sample {k} (slope {}), so the model predicts no output there",
                slope.to_f64()
            ),
        });
    }
    Ok(-e0 / slope)
}

/// One-step predictions and simulation of `y[start..]` by `model` at `theta` (module docs), from
/// the input `u` (as long as `y`). `scale` is a typical output magnitude (the trial step of the
/// root, e.g. the output's standard deviation; > 0); `limit` the magnitude beyond which the
/// simulation counts as diverged (> 0; `f64::INFINITY` for none). Errors: different lengths,
/// `start` not inside the data, a non-finite `u` or `y` from `start` on, a bad `scale` or `limit`,
/// or a structure whose target does not depend on the sample's output.
pub fn predict<M: ModelStructure>(
    model: &M,
    theta: &PVec<M::T, M::Np>,
    u: &[f64],
    y: &[f64],
    start: usize,
    scale: f64,
    limit: f64,
) -> Result<Predictions, FdiError>
where
    DefaultAllocator: ParamAlloc<M::Np>,
{
    if u.len() != y.len() {
        return Err(FdiError::DimensionMismatch {
            what: "input",
            expected: y.len(),
            found: u.len(),
        });
    }
    if start >= y.len() {
        return Err(FdiError::invalid(
            "start",
            format!("must lie before the end of the {} samples", y.len()),
        ));
    }
    if !(scale.is_finite() && scale > 0.0) {
        return Err(FdiError::invalid(
            "scale",
            format!("must be finite and > 0, got {scale}"),
        ));
    }
    if limit.is_nan() || limit <= 0.0 {
        return Err(FdiError::invalid(
            "limit",
            format!("must be > 0, got {limit}"),
        ));
    }
    if let Some(i) = (start..y.len()).find(|&i| !(u[i].is_finite() && y[i].is_finite())) {
        return Err(FdiError::NonFinite {
            what: "validation sample",
            step: i as u64,
        });
    }
    // The structure's scaled coordinates (`ModelStructure::sample_scale`): samples in, predictions
    // out, like the runner's ADC boundary; [1, 1] for physical coordinates (exact).
    let [us, ys] = model.sample_scale();
    let (lu, ly) = (|x: f64| M::T::lit(x / us), |x: f64| M::T::lit(x / ys));
    let mut st = model.init_state();
    for k in 0..start {
        model.regress(&mut st, k as u64, lu(u[k]), ly(y[k]));
    }
    let s = ly(scale);
    let mut sim = st.clone();
    let n = y.len() - start;
    let (mut one_step, mut simulated) = (Vec::with_capacity(n), Vec::with_capacity(n));
    let mut diverged = false;
    for k in start..y.len() {
        let (kk, uk) = (k as u64, lu(u[k]));
        one_step.push(root(model, &st, kk, uk, theta, s)?.to_f64() * ys);
        model.regress(&mut st, kk, uk, ly(y[k]));
        if diverged {
            simulated.push(f64::NAN);
            continue;
        }
        let yk = root(model, &sim, kk, uk, theta, s)?;
        let y_phys = yk.to_f64() * ys;
        if y_phys.is_finite() && y_phys.abs() <= limit {
            simulated.push(y_phys);
            model.regress(&mut sim, kk, uk, yk);
        } else {
            diverged = true;
            simulated.push(f64::NAN);
        }
    }
    Ok(Predictions {
        one_step,
        simulated,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::structure::{SecondOrder, SecondOrderConfig};
    use fdi_traits::Delta;
    use nalgebra::Vector3;

    #[test]
    fn fit_by_hand() {
        // numpy 2.4.6: y = [0, 1, 0, −1, 0], ŷ = [0.1, 0.8, 0, −1.2, 0.1]:
        // 100*(1 - norm(y - ŷ)/norm(y - y.mean())) = 77.63932022500211.
        let y = [0.0, 1.0, 0.0, -1.0, 0.0];
        let yh = [0.1, 0.8, 0.0, -1.2, 0.1];
        let fit = nrmse_fit(&y, &yh).unwrap();
        assert!((fit - 77.639_320_225_002_11).abs() < 1e-10, "{fit}");
        assert_eq!(nrmse_fit(&y, &y).unwrap(), 100.0);
        // The mean predicts a fit of 0.
        assert!(nrmse_fit(&y, &[0.0; 5]).unwrap().abs() < 1e-12);
        assert!(matches!(
            nrmse_fit(&[1.0, 1.0], &[1.0, 1.0]),
            Err(FdiError::InvalidConfig { field: "y", .. })
        ));
        assert!(matches!(
            nrmse_fit(&y, &y[..4]),
            Err(FdiError::DimensionMismatch { .. })
        ));
        assert!(matches!(
            nrmse_fit(&y, &[0.0, 0.0, f64::NAN, 0.0, 0.0]),
            Err(FdiError::NonFinite { step: 2, .. })
        ));
    }

    /// Data from the δ model itself (the crate docs' `paper2` example): the simulation of the true
    /// θ reproduces the output, and so does the one-step prediction; a wrong θ fits worse.
    #[test]
    fn the_true_model_fits_its_own_data() {
        let tm = 0.033 / 7.0;
        let cfg = SecondOrderConfig {
            tm: Some(tm),
            ..Default::default()
        };
        let p2 = SecondOrder::<f64, Delta>::new(cfg).unwrap();
        let (a1, a0, b0) = (92.19, 6666.7, -444.4);
        let theta = Vector3::new(600.0 - a1, 90_000.0 - a0, b0);
        let dt = cfg.dt;
        let n = 20_000;
        let (mut dy, mut yk, mut v1) = (0.0_f64, 0.0_f64, 0.0_f64);
        let (mut u, mut y) = (Vec::with_capacity(n), Vec::with_capacity(n));
        for k in 0..n {
            let uk = if (k / 500) % 2 == 0 { 1.0 } else { -1.0 };
            u.push(uk);
            y.push(yk);
            let ddy = -a1 * dy - a0 * yk + b0 * v1;
            yk += dt * dy;
            dy += dt * ddy;
            v1 += dt * (uk - v1 / tm);
        }
        let start = 12_000;
        let seg = &y[start..];
        let mean = seg.iter().sum::<f64>() / seg.len() as f64;
        let sd = (seg.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / seg.len() as f64).sqrt();
        let p = predict(&p2, &theta, &u, &y, start, sd, f64::INFINITY).unwrap();
        for (name, yh) in [("one-step", &p.one_step), ("simulated", &p.simulated)] {
            let worst = seg
                .iter()
                .zip(yh.iter())
                .map(|(a, b)| (a - b).abs())
                .fold(0.0, f64::max);
            assert!(worst <= 1e-9 * sd, "{name}: worst error {worst} (sd {sd})");
            assert!(nrmse_fit(seg, yh).unwrap() > 99.999_999);
        }
        // 10 % off in b0: the simulation's fit drops to about 90 % (the output is linear in b0).
        let wrong = Vector3::new(600.0 - a1, 90_000.0 - a0, 1.1 * b0);
        let p = predict(&p2, &wrong, &u, &y, start, sd, f64::INFINITY).unwrap();
        let fit = nrmse_fit(seg, &p.simulated).unwrap();
        assert!((fit - 90.0).abs() < 1.0, "{fit}");
        // The one-step prediction corrects with the measured past: a better fit than simulation.
        assert!(nrmse_fit(seg, &p.one_step).unwrap() > fit);
    }

    #[test]
    fn an_unstable_model_is_cut_at_the_limit() {
        // a0 < 0: an unstable δ model; its simulation grows past the limit and is cut to NaN.
        let p2 = SecondOrder::<f64, Delta>::new(SecondOrderConfig::default()).unwrap();
        let (a1, a0, b0) = (10.0, -2000.0, 1.0);
        let theta = Vector3::new(600.0 - a1, 90_000.0 - a0, b0);
        let u: Vec<f64> = (0..20_000).map(|k| ((k / 300) % 2) as f64).collect();
        let y = vec![0.0; u.len()];
        let p = predict(&p2, &theta, &u, &y, 1000, 1.0, 1e3).unwrap();
        let cut = p.simulated.iter().position(|v| v.is_nan()).expect("cut");
        assert!(p.simulated[..cut].iter().all(|v| v.abs() <= 1e3));
        assert!(p.simulated[cut..].iter().all(|v| v.is_nan()));
        assert!(p.one_step.iter().all(|v| v.is_finite()));
    }

    #[test]
    fn bad_arguments_are_errors() {
        let p2 = SecondOrder::<f64, Delta>::new(SecondOrderConfig::default()).unwrap();
        let th = Vector3::new(1.0, 1.0, 1.0);
        let u = [0.0; 10];
        assert!(matches!(
            predict(&p2, &th, &u, &[0.0; 9], 0, 1.0, 1.0),
            Err(FdiError::DimensionMismatch { .. })
        ));
        assert!(matches!(
            predict(&p2, &th, &u, &u, 10, 1.0, 1.0),
            Err(FdiError::InvalidConfig { field: "start", .. })
        ));
        assert!(matches!(
            predict(&p2, &th, &u, &u, 0, 0.0, 1.0),
            Err(FdiError::InvalidConfig { field: "scale", .. })
        ));
        let mut y = [0.0; 10];
        y[7] = f64::NAN;
        assert!(matches!(
            predict(&p2, &th, &u, &y, 5, 1.0, 1.0),
            Err(FdiError::NonFinite { step: 7, .. })
        ));
        assert!(matches!(
            predict(&p2, &th, &u, &u, 0, 1.0, 0.0),
            Err(FdiError::InvalidConfig { field: "limit", .. })
        ));
        // Before `start`, a NaN only holds the filters.
        assert!(predict(&p2, &th, &u, &y, 8, 1.0, 1.0).is_ok());
    }
}
