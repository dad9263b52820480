//! Properties (proptest, 128 cases each): the calibration sketch's guarantee on arbitrary data,
//! exact merging, and the O(1) window statistics against direct recomputation.
#![cfg(feature = "std")]

use proptest::prelude::*;

use fdi_tests::calibrate::{QuantileSketch, SketchConfig};
use fdi_tests::{
    ChiSquare, ChiSquareConfig, Fisher, FisherConfig, Reference, Student, StudentConfig, Threshold,
};
use fdi_traits::{Bounds, Observation, ResidualTest};

fn values() -> impl Strategy<Value = Vec<f64>> {
    prop::collection::vec(
        prop_oneof![
            -1e6..1e6f64,
            -10.0..10.0f64,
            (1e-9..1e-3f64).prop_map(|x| -x),
            Just(0.0),
            Just(f64::INFINITY),
        ],
        1..400,
    )
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(128))]

    #[test]
    fn sketch_threshold_is_conservative_and_tight(xs in values(), tail in 0.001..0.5f64) {
        let cfg = SketchConfig::default();
        let mut s = QuantileSketch::new(cfg).unwrap();
        xs.iter().for_each(|&x| s.push(x));
        let n = xs.len();
        let allowed = (tail * n as f64).floor() as usize;
        let u = s.upper_threshold(tail).unwrap();
        let above = xs.iter().filter(|&&x| x > u).count();
        prop_assert!(above <= allowed, "{} above {} allowed", above, allowed);
        let mut sorted = xs.clone();
        sorted.sort_by(f64::total_cmp);
        let q = sorted[n - 1 - allowed];
        prop_assert!(u >= q);
        if q.is_finite() && q.abs() >= cfg.min_magnitude && q.abs() <= cfg.max_magnitude {
            // within one bucket: a factor (1 + ρ) in magnitude
            let slack = q.abs() * cfg.relative_accuracy * (1.0 + 1e-12);
            prop_assert!(u - q <= slack, "u {} vs q {}", u, q);
        }
        let l = s.lower_threshold(tail).unwrap();
        prop_assert!(xs.iter().filter(|&&x| x < l).count() <= allowed);
        prop_assert!(l <= sorted[allowed]);
    }

    #[test]
    fn sketch_merge_equals_concatenation(xs in values(), cut in 0usize..400) {
        let cfg = SketchConfig::default();
        let cut = cut.min(xs.len());
        let mut all = QuantileSketch::new(cfg).unwrap();
        xs.iter().for_each(|&x| all.push(x));
        let mut a = QuantileSketch::new(cfg).unwrap();
        let mut b = QuantileSketch::new(cfg).unwrap();
        xs[..cut].iter().for_each(|&x| a.push(x));
        xs[cut..].iter().rev().for_each(|&x| b.push(x));
        b.merge(&a).unwrap();
        prop_assert_eq!(b, all);
    }

    #[test]
    fn window_statistics_match_direct_computation(
        xs in prop::collection::vec(-5.0..5.0f64, 10..300),
        n in 2usize..12,
    ) {
        let reference = Reference::Known { mean: 0.25, sigma: 1.5 };
        let wide = Threshold::Calibrated(Bounds::two_sided(f64::NEG_INFINITY, f64::INFINITY));
        let mut chi = ChiSquare::<f64>::new(ChiSquareConfig { window: n, reference, threshold: wide, ..Default::default() }).unwrap();
        let mut fis = Fisher::<f64>::new(FisherConfig { window: n, reference, threshold: wide, ..Default::default() }).unwrap();
        let mut stu = Student::<f64>::new(StudentConfig { window: n, reference, threshold: wide, ..Default::default() }).unwrap();
        for (k, &e) in xs.iter().enumerate() {
            let o = Observation::of_residual(k as u64, e);
            let (c, f, t) = (chi.update(&o).statistic(), fis.update(&o).statistic(), stu.update(&o).statistic());
            if k + 1 < n {
                prop_assert!(c.is_none() && f.is_none() && t.is_none());
                continue;
            }
            let w: Vec<f64> = xs[k + 1 - n..=k].iter().map(|e| (e - 0.25) / 1.5).collect();
            let nf = n as f64;
            let mean = w.iter().sum::<f64>() / nf;
            let var = w.iter().map(|x| (x - mean) * (x - mean)).sum::<f64>() / (nf - 1.0);
            let beta: f64 = w.iter().map(|x| x * x).sum();
            let tol = 1e-9 * (1.0 + beta);
            prop_assert!((c.unwrap() - beta).abs() < tol, "chi2 {} vs {}", c.unwrap(), beta);
            prop_assert!((f.unwrap() - var).abs() < tol, "fisher {} vs {}", f.unwrap(), var);
            let tt = mean * nf.sqrt() / var.sqrt();
            // t = mean·√n/s is ill-conditioned when the window is nearly constant: a running
            // variance carries an absolute error of a few eps·β, i.e. a relative error of
            // eps·β/var in s² (proptest found [−2.643925, −2.643850] at n = 2: β/var ≈ 6e9).
            let tol_t = 1e-7 * (1.0 + tt.abs()) + 16.0 * nf * f64::EPSILON * (beta / var) * tt.abs();
            prop_assert!((t.unwrap() - tt).abs() < tol_t, "student {} vs {}", t.unwrap(), tt);
        }
    }
}
