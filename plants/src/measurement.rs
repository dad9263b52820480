//! The measurement path shared by the loop wrappers: Gaussian noise (white, or coloured with a
//! drifting variance, [`crate::noise`]) plus the sensor faults of the plant's schedule, then the ADC,
//! applied to output 0.
//!
//! Per sample k: y_raw = truth + σ·s(kT)·n(k) with n(k) ~ N(0, 1) drawn from the `rng` handed to
//! [`Plant::step`](fdi_traits::Plant::step) (rand_distr's `StandardNormal`; **one draw per sample
//! whenever σ > 0**, also while a sensor fault is active, so a run with and without sensor faults sees
//! the same noise sequence; nothing is drawn when σ = 0, which makes the path deterministic). With
//! `ar`/`ma` set, that draw is the ARMA filter's innovation and n(k) its unit-variance output (plus
//! the filter's stationary initial state, drawn at the first sample); s is the variance drift (1
//! without one). Then the sensor faults ([`FaultSchedule::apply_sensor`]): bias and drift add,
//! stuck-at freezes the output at the last finite measured value before the stuck episode began,
//! dropout gives NaN (a missing sample). Last, the ADC quantises and saturates (NaN passes).

use alloc::format;

use fdi_traits::{FaultKind, FaultSchedule, FdiError};
use rand_distr::{Distribution, StandardNormal};

use crate::noise::{Adc, ArmaNoise, NoiseModel, VarianceDrift};

#[derive(Clone, Debug)]
pub(crate) struct Measurement {
    std: f64,
    dt: f64,
    sensor: FaultSchedule,
    arma: Option<ArmaNoise>,
    drift: Option<VarianceDrift>,
    adc: Option<Adc>,
    /// Last finite measured value (None before the first sample).
    last_finite: Option<f64>,
    stuck_value: f64,
    was_stuck: bool,
}

impl Measurement {
    pub(crate) fn new(
        std: f64,
        noise: &NoiseModel,
        dt: f64,
        schedule: &FaultSchedule,
    ) -> Result<Self, FdiError> {
        if !(std.is_finite() && std >= 0.0) {
            return Err(FdiError::invalid(
                "noise_std",
                format!("measurement noise σ must be finite and ≥ 0, got {std}"),
            ));
        }
        noise.validate()?;
        let arma = if noise.ar.is_empty() && noise.ma.is_empty() {
            None
        } else {
            Some(ArmaNoise::new(&noise.ar, &noise.ma)?)
        };
        let sensor = FaultSchedule::new(
            schedule
                .events
                .iter()
                .filter(|e| !matches!(e.kind, FaultKind::Parameter { .. }))
                .cloned()
                .collect(),
        );
        Ok(Measurement {
            std,
            dt,
            sensor,
            arma,
            drift: noise.variance_drift,
            adc: noise.adc,
            last_finite: None,
            stuck_value: 0.0,
            was_stuck: false,
        })
    }

    /// Inlined into the loops' steps: a call per lane and sample cost more than its common path
    /// (one draw, one multiply-add).
    #[inline(always)]
    pub(crate) fn measure(&mut self, k: u64, truth: f64, rng: &mut dyn rand::Rng) -> f64 {
        let raw = if self.std > 0.0 {
            let e: f64 = StandardNormal.sample(rng);
            let n = match &mut self.arma {
                None => e,
                Some(arma) => arma.next(e, &mut || StandardNormal.sample(rng)),
            };
            match &self.drift {
                // Exactly the expression of the white path before the options existed.
                None => truth + self.std * n,
                Some(d) => truth + self.std * d.scale(k as f64 * self.dt) * n,
            }
        } else {
            truth
        };
        let y = if self.sensor.is_empty() {
            raw
        } else {
            let stuck = self.sensor.sensor_stuck(k, self.dt);
            if stuck && !self.was_stuck {
                self.stuck_value = self.last_finite.unwrap_or(raw);
            }
            self.was_stuck = stuck;
            let y = self.sensor.apply_sensor(raw, k, self.dt, self.stuck_value);
            if y.is_finite() {
                self.last_finite = Some(y);
            }
            y
        };
        match &self.adc {
            None => y,
            Some(adc) => adc.quantise(y),
        }
    }

    pub(crate) fn reset(&mut self) {
        self.last_finite = None;
        self.stuck_value = 0.0;
        self.was_stuck = false;
        if let Some(a) = &mut self.arma {
            a.reset();
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::noise::DriftShape;
    use rand::SeedableRng;

    fn white(std: f64) -> Measurement {
        Measurement::new(std, &NoiseModel::default(), 1e-3, &FaultSchedule::none()).unwrap()
    }

    /// With no option set the path is the old one, bit for bit: truth + σ·n with one draw per sample.
    #[test]
    fn white_path_is_unchanged() {
        let mut m = white(0.5);
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(9);
        let mut rng2 = rng.clone();
        for k in 0..1000 {
            let n: f64 = StandardNormal.sample(&mut rng2);
            assert_eq!(
                m.measure(k, 2.0, &mut rng).to_bits(),
                (2.0 + 0.5 * n).to_bits()
            );
        }
    }

    /// Drift and ADC are deterministic: with σ = 0 nothing is drawn and the ADC of the truth is exact;
    /// with a drift the value is truth + σ·s(t)·n for the same draws.
    #[test]
    fn drift_and_adc_by_hand() {
        let adc = Adc {
            bits: 4,
            range: [-1.0, 1.0],
        };
        let model = NoiseModel {
            adc: Some(adc),
            ..Default::default()
        };
        let mut m = Measurement::new(0.0, &model, 1e-3, &FaultSchedule::none()).unwrap();
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
        // q = 0.125: 0.3 → 0.25, 0.32 → 0.375, 5 → 0.875.
        assert_eq!(m.measure(0, 0.3, &mut rng), 0.25);
        assert_eq!(m.measure(1, 0.32, &mut rng), 0.375);
        assert_eq!(m.measure(2, 5.0, &mut rng), 0.875);
        let drift = VarianceDrift {
            shape: DriftShape::Linear,
            amount: 0.3,
            period: 1.0,
        };
        let model = NoiseModel {
            variance_drift: Some(drift),
            ..Default::default()
        };
        let mut m = Measurement::new(0.1, &model, 0.25, &FaultSchedule::none()).unwrap();
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(4);
        let mut rng2 = rng.clone();
        // t = 0, 0.25, 0.5, 0.75, 1: w = −1, −0.5, 0, 0.5, 1.
        for (k, w) in [-1.0, -0.5, 0.0, 0.5, 1.0f64].iter().enumerate() {
            let n: f64 = StandardNormal.sample(&mut rng2);
            let want = 0.1 * (1.0 + 0.3 * w).sqrt() * n;
            let got = m.measure(k as u64, 0.0, &mut rng);
            assert!((got - want).abs() <= 1e-16, "k = {k}: {got} vs {want}");
        }
    }

    /// A sensor dropout still gives NaN through the ADC; a stuck value is a level already.
    #[test]
    fn adc_after_sensor_faults() {
        use fdi_traits::{FaultEvent, FaultShape};
        let sched = FaultSchedule::new(vec![FaultEvent {
            kind: FaultKind::SensorDropout,
            onset: 0.002,
            shape: FaultShape::Step,
        }]);
        let model = NoiseModel {
            adc: Some(Adc {
                bits: 8,
                range: [-1.0, 1.0],
            }),
            ..Default::default()
        };
        let mut m = Measurement::new(0.0, &model, 1e-3, &sched).unwrap();
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
        assert_eq!(m.measure(0, 0.5, &mut rng), 0.5);
        assert!(m.measure(2, 0.5, &mut rng).is_nan());
    }

    #[test]
    fn arma_path_has_the_stationary_std() {
        let model = NoiseModel {
            ar: alloc::vec![0.8],
            ..Default::default()
        };
        let mut m = Measurement::new(2.0, &model, 1e-3, &FaultSchedule::none()).unwrap();
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(8);
        let n = 100_000;
        let s2 = (0..n)
            .map(|k| m.measure(k, 0.0, &mut rng).powi(2))
            .sum::<f64>()
            / n as f64;
        // σ² = 4; standard error ≈ 4·√(2·1.64/0.36/N) ≈ 0.038.
        assert!((s2 - 4.0).abs() < 0.2, "variance {s2}");
    }
}
