//! False flags of the residual diagnostics on white Gaussian residuals (their size), and their power
//! on coloured and drifting ones. R independent series: the flag count is Binomial(R, size).
#![cfg(feature = "std")]

use fdi_tests::diagnostics::{Assumption, DiagnosticsConfig, diagnose};
use fdi_tests::metrics::clopper_pearson;
use fdi_traits::testing::{rng, standard_normal};

const R: u64 = 600;
const N: usize = 2000;

fn flags(make: impl Fn(&mut fdi_traits::testing::TestRng) -> Vec<f64>) -> [u64; 4] {
    let cfg = DiagnosticsConfig::default();
    let mut c = [0u64; 4];
    for run in 0..R {
        let mut r = rng(77_000 + run);
        let d = diagnose(&make(&mut r), &cfg).unwrap();
        c[0] += !d.passed() as u64;
        c[1] += d.failed.contains(&Assumption::White) as u64;
        c[2] += d.failed.contains(&Assumption::Gaussian) as u64;
        c[3] += d.failed.contains(&Assumption::ConstantVariance) as u64;
    }
    c
}

#[test]
fn white_gaussian_residuals_are_rarely_flagged() {
    let c = flags(|r| (0..N).map(|_| 3.0 + 0.01 * standard_normal(r)).collect());
    eprintln!("white: any / white / Gaussian / variance flags in {R}: {c:?}");
    // the verdict's size is at most level = 0.05, each check's at most level/3
    let any = clopper_pearson(c[0], R, 0.999).unwrap();
    assert!(any.low <= 0.05, "any flag: {} of {R}", c[0]);
    for &k in &c[1..] {
        assert!(
            clopper_pearson(k, R, 0.999).unwrap().low <= 0.05 / 3.0,
            "{c:?}"
        );
    }
    // and the flags are not all switched off: some false flags occur
    assert!(c[0] > 0, "{c:?}");
}

#[test]
fn coloured_and_drifting_residuals_are_flagged() {
    let c = flags(|r| {
        let mut x = 0.0;
        (0..N)
            .map(|_| {
                x = 0.8 * x + standard_normal(r);
                x
            })
            .collect()
    });
    eprintln!("AR(1) 0.8: {c:?}");
    assert_eq!(c[1], R);
    // ±30 % standard-deviation drift over the series, white and Gaussian otherwise
    let c = flags(|r| {
        (0..N)
            .map(|k| (0.7 + 0.6 * k as f64 / N as f64) * standard_normal(r))
            .collect()
    });
    eprintln!("drift: {c:?}");
    assert!(c[3] as f64 > 0.9 * R as f64, "{c:?}");
}
