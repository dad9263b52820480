//! Excitation signals, sample-indexed and deterministic: `value(k)` depends only on the
//! configuration and k (random access; calling out of order gives the same values).
//!
//! * [`Prbs`] — SPEC 2.3's 10-bit Fibonacci LFSR, polynomial x¹⁰ + x⁷ + 1, initial state 1, period
//!   1023 chips, each held round(chip_period/dt) samples;
//! * [`Step`], [`Sine`];
//! * [`WhiteNoise`] — Gaussian, seeded explicitly, counter-based (value(k) is a pure function of
//!   (seed, k)), so it needs no generator state and no `rng` argument;
//! * [`Excitation`] — any of these (or a sum) built from an [`ExcitationConfig`] (scenario data).
//!
//! ```
//! use fdi_plants::excitation::{Prbs, PrbsConfig, Signal};
//! let mut p = Prbs::new(&PrbsConfig { amplitude: 1.0, chip_period: 2e-3 }, 1e-4).unwrap();
//! assert_eq!(p.hold(), 20);
//! // The first chip (state 1) is +1, the second (state 512) is −1.
//! assert_eq!(p.value(0), 1.0);
//! assert_eq!(p.value(19), 1.0);
//! assert_eq!(p.value(20), -1.0);
//! ```

use alloc::boxed::Box;
use alloc::format;
use alloc::vec::Vec;

use fdi_traits::FdiError;

/// A sample-indexed signal.
pub trait Signal: Send {
    /// The value at sample k.
    fn value(&mut self, k: u64) -> f64;
}

fn check_dt(dt: f64) -> Result<(), FdiError> {
    if dt.is_finite() && dt > 0.0 {
        Ok(())
    } else {
        Err(FdiError::invalid(
            "dt",
            format!("sampling period must be finite and > 0 s, got {dt}"),
        ))
    }
}

fn check_finite(field: &'static str, v: f64) -> Result<(), FdiError> {
    if v.is_finite() {
        Ok(())
    } else {
        Err(FdiError::invalid(field, format!("must be finite, got {v}")))
    }
}

/// Round half away from zero (as the fault schedule's onset sample).
fn round(x: f64) -> f64 {
    let t = x as i64 as f64;
    let d = x - t;
    if d >= 0.5 {
        t + 1.0
    } else if d <= -0.5 {
        t - 1.0
    } else {
        t
    }
}

/// PRBS parameters (SPEC 2.3 / 7: ±1 V, 2 ms chips).
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(
    feature = "serde",
    derive(serde::Serialize, serde::Deserialize),
    serde(default, deny_unknown_fields)
)]
pub struct PrbsConfig {
    /// Amplitude: the signal is ±amplitude.
    pub amplitude: f64,
    /// Chip (bit) period, s; held for round(chip_period/dt) ≥ 1 samples.
    pub chip_period: f64,
}

impl Default for PrbsConfig {
    fn default() -> Self {
        PrbsConfig {
            amplitude: 1.0,
            chip_period: 2e-3,
        }
    }
}

/// The maximal-length PRBS of SPEC 2.3.
#[derive(Clone, Debug)]
pub struct Prbs {
    amplitude: f64,
    hold: u64,
    chips: Box<[i8; Prbs::PERIOD]>,
    /// Where sample `next` falls: its chip (mod the period) and its sample within the chip — so
    /// that the usual in-order calls need no division (any other `k` recomputes it).
    cursor: PrbsCursor,
}

#[derive(Clone, Copy, Debug, Default)]
struct PrbsCursor {
    next: u64,
    chip: u64,
    within: u64,
}

/// Two PRBS are equal when they give the same signal (the read position does not count).
impl PartialEq for Prbs {
    fn eq(&self, other: &Self) -> bool {
        self.amplitude.to_bits() == other.amplitude.to_bits()
            && self.hold == other.hold
            && self.chips == other.chips
    }
}

impl Prbs {
    /// Chips per period: 2¹⁰ − 1.
    pub const PERIOD: usize = 1023;

    /// The chip sequence of one period, ±1, from the LFSR: state s = 1; per chip, output +1 if
    /// s & 1 else −1, feedback = (s ^ (s >> 3)) & 1, s = (s >> 1) | (feedback << 9).
    pub fn chips() -> [i8; Prbs::PERIOD] {
        let mut out = [0i8; Prbs::PERIOD];
        let mut s: u16 = 1;
        for c in out.iter_mut() {
            *c = if s & 1 == 1 { 1 } else { -1 };
            let fb = (s ^ (s >> 3)) & 1;
            s = (s >> 1) | (fb << 9);
        }
        out
    }

    /// A PRBS for sampling period `dt`. Errors: amplitude not finite, chip period not finite or
    /// shorter than half a sample, dt not finite and > 0.
    pub fn new(cfg: &PrbsConfig, dt: f64) -> Result<Self, FdiError> {
        check_dt(dt)?;
        check_finite("prbs.amplitude", cfg.amplitude)?;
        let hold = round(cfg.chip_period / dt);
        if !(cfg.chip_period.is_finite() && (1.0..1e15).contains(&hold)) {
            return Err(FdiError::invalid(
                "prbs.chip_period",
                format!(
                    "chip period must be finite and hold ≥ 1 sample (round(chip_period/dt) ≥ 1), got {} s at dt = {dt} s",
                    cfg.chip_period
                ),
            ));
        }
        Ok(Prbs {
            amplitude: cfg.amplitude,
            hold: hold as u64,
            chips: Box::new(Prbs::chips()),
            cursor: PrbsCursor::default(),
        })
    }

    /// Samples per chip.
    pub fn hold(&self) -> u64 {
        self.hold
    }

    /// Chip n (±1) of the infinite periodic sequence.
    pub fn chip(&self, n: u64) -> f64 {
        self.chips[(n % Prbs::PERIOD as u64) as usize] as f64
    }
}

impl Signal for Prbs {
    /// `amplitude · chip(k / hold)`; in-order calls step a cursor instead of dividing.
    #[inline]
    fn value(&mut self, k: u64) -> f64 {
        let c = &mut self.cursor;
        if k != c.next {
            (c.chip, c.within) = ((k / self.hold) % Prbs::PERIOD as u64, k % self.hold);
        }
        let v = self.amplitude * self.chips[c.chip as usize] as f64;
        c.next = k.wrapping_add(1);
        c.within += 1;
        if c.within == self.hold {
            c.within = 0;
            c.chip += 1;
            if c.chip == Prbs::PERIOD as u64 {
                c.chip = 0;
            }
        }
        v
    }
}

/// Step parameters.
#[derive(Clone, Copy, Debug, PartialEq, Default)]
#[cfg_attr(
    feature = "serde",
    derive(serde::Serialize, serde::Deserialize),
    serde(default, deny_unknown_fields)
)]
pub struct StepConfig {
    /// Height after the onset.
    pub amplitude: f64,
    /// Onset time, s (≥ 0): the step is on from sample round(onset/dt).
    pub onset: f64,
}

/// A step: 0 before sample round(onset/dt), `amplitude` from it on.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Step {
    amplitude: f64,
    onset: u64,
}

impl Step {
    /// A step for sampling period `dt`.
    pub fn new(cfg: &StepConfig, dt: f64) -> Result<Self, FdiError> {
        check_dt(dt)?;
        check_finite("step.amplitude", cfg.amplitude)?;
        if !(cfg.onset.is_finite() && cfg.onset >= 0.0) {
            return Err(FdiError::invalid(
                "step.onset",
                format!("onset must be finite and ≥ 0 s, got {}", cfg.onset),
            ));
        }
        Ok(Step {
            amplitude: cfg.amplitude,
            onset: round(cfg.onset / dt) as u64,
        })
    }

    /// The onset sample.
    pub fn onset_sample(&self) -> u64 {
        self.onset
    }
}

impl Signal for Step {
    #[inline]
    fn value(&mut self, k: u64) -> f64 {
        if k >= self.onset { self.amplitude } else { 0.0 }
    }
}

/// Sine parameters.
#[derive(Clone, Copy, Debug, PartialEq, Default)]
#[cfg_attr(
    feature = "serde",
    derive(serde::Serialize, serde::Deserialize),
    serde(default, deny_unknown_fields)
)]
pub struct SineConfig {
    /// Amplitude.
    pub amplitude: f64,
    /// Frequency, Hz (finite, ≥ 0).
    pub frequency: f64,
    /// Phase at k = 0, rad.
    pub phase: f64,
}

/// amplitude·sin(2π·f·k·dt + phase).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Sine {
    amplitude: f64,
    omega_dt: f64,
    phase: f64,
}

impl Sine {
    /// A sine for sampling period `dt`.
    pub fn new(cfg: &SineConfig, dt: f64) -> Result<Self, FdiError> {
        check_dt(dt)?;
        check_finite("sine.amplitude", cfg.amplitude)?;
        check_finite("sine.phase", cfg.phase)?;
        if !(cfg.frequency.is_finite() && cfg.frequency >= 0.0) {
            return Err(FdiError::invalid(
                "sine.frequency",
                format!("frequency must be finite and ≥ 0 Hz, got {}", cfg.frequency),
            ));
        }
        Ok(Sine {
            amplitude: cfg.amplitude,
            omega_dt: 2.0 * core::f64::consts::PI * cfg.frequency * dt,
            phase: cfg.phase,
        })
    }
}

impl Signal for Sine {
    #[inline]
    fn value(&mut self, k: u64) -> f64 {
        self.amplitude * (self.omega_dt * k as f64 + self.phase).sin()
    }
}

/// White Gaussian noise parameters.
#[derive(Clone, Copy, Debug, PartialEq, Default)]
#[cfg_attr(
    feature = "serde",
    derive(serde::Serialize, serde::Deserialize),
    serde(default, deny_unknown_fields)
)]
pub struct WhiteNoiseConfig {
    /// Standard deviation (finite, ≥ 0).
    pub std: f64,
    /// Seed: the same seed gives the same sequence on every platform.
    pub seed: u64,
}

/// White Gaussian noise, counter-based: value(k) = σ·√(−2 ln u₁)·cos(2π u₂) (Box–Muller) with
/// u₁ ∈ (0, 1], u₂ ∈ [0, 1) from the SplitMix64 finaliser of (seed, 2k) and (seed, 2k + 1).
/// A pure function of (seed, k): reproducible, random access, no generator state.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct WhiteNoise {
    std: f64,
    seed: u64,
}

const GOLDEN: u64 = 0x9E37_79B9_7F4A_7C15;

#[inline]
fn splitmix(mut z: u64) -> u64 {
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

impl WhiteNoise {
    /// Noise with standard deviation `cfg.std` and seed `cfg.seed`.
    pub fn new(cfg: &WhiteNoiseConfig) -> Result<Self, FdiError> {
        if !(cfg.std.is_finite() && cfg.std >= 0.0) {
            return Err(FdiError::invalid(
                "white_noise.std",
                format!("standard deviation must be finite and ≥ 0, got {}", cfg.std),
            ));
        }
        Ok(WhiteNoise {
            std: cfg.std,
            seed: splitmix(cfg.seed),
        })
    }

    #[inline]
    fn uniform(&self, n: u64) -> u64 {
        splitmix(self.seed ^ n.wrapping_add(1).wrapping_mul(GOLDEN))
    }

    /// The standard normal draw n(k) (value(k) = σ·n(k)).
    pub fn standard(&self, k: u64) -> f64 {
        let a = self.uniform(k.wrapping_mul(2));
        let b = self.uniform(k.wrapping_mul(2).wrapping_add(1));
        let scale = 1.0 / (1u64 << 53) as f64;
        let u1 = ((a >> 11) + 1) as f64 * scale; // (0, 1]
        let u2 = (b >> 11) as f64 * scale; // [0, 1)
        (-2.0 * u1.ln()).sqrt() * (2.0 * core::f64::consts::PI * u2).cos()
    }
}

impl Signal for WhiteNoise {
    #[inline]
    fn value(&mut self, k: u64) -> f64 {
        self.std * self.standard(k)
    }
}

/// An excitation as data (scenario files map onto it).
#[derive(Clone, Debug, PartialEq, Default)]
#[cfg_attr(
    feature = "serde",
    derive(serde::Serialize, serde::Deserialize),
    serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)
)]
pub enum ExcitationConfig {
    /// w = 0.
    #[default]
    None,
    /// [`Prbs`].
    Prbs(PrbsConfig),
    /// [`Step`].
    Step(StepConfig),
    /// [`Sine`].
    Sine(SineConfig),
    /// [`WhiteNoise`].
    WhiteNoise(WhiteNoiseConfig),
    /// The sum of several.
    Sum {
        /// The terms.
        terms: Vec<ExcitationConfig>,
    },
}

/// A built excitation (any [`ExcitationConfig`]).
#[derive(Clone, Debug, PartialEq)]
pub enum Excitation {
    /// w = 0.
    None,
    /// PRBS.
    Prbs(Prbs),
    /// Step.
    Step(Step),
    /// Sine.
    Sine(Sine),
    /// White noise.
    WhiteNoise(WhiteNoise),
    /// Sum.
    Sum(Vec<Excitation>),
}

impl Excitation {
    /// Builds `cfg` for sampling period `dt`; errors name the bad field.
    pub fn new(cfg: &ExcitationConfig, dt: f64) -> Result<Self, FdiError> {
        check_dt(dt)?;
        Ok(match cfg {
            ExcitationConfig::None => Excitation::None,
            ExcitationConfig::Prbs(c) => Excitation::Prbs(Prbs::new(c, dt)?),
            ExcitationConfig::Step(c) => Excitation::Step(Step::new(c, dt)?),
            ExcitationConfig::Sine(c) => Excitation::Sine(Sine::new(c, dt)?),
            ExcitationConfig::WhiteNoise(c) => Excitation::WhiteNoise(WhiteNoise::new(c)?),
            ExcitationConfig::Sum { terms } => Excitation::Sum(
                terms
                    .iter()
                    .map(|t| Excitation::new(t, dt))
                    .collect::<Result<_, _>>()?,
            ),
        })
    }

    /// True when `self` and `other` give the same value, bit for bit, at every sample: the same
    /// kind with bit-identical parameters (every excitation's value at k is a function of its
    /// parameters and k alone; a PRBS's read position is only a cache). Stricter than `==`, which
    /// takes 0.0 and −0.0 as equal.
    pub fn same_signal(&self, other: &Excitation) -> bool {
        let bits = |a: f64, b: f64| a.to_bits() == b.to_bits();
        match (self, other) {
            (Excitation::None, Excitation::None) => true,
            (Excitation::Prbs(a), Excitation::Prbs(b)) => a == b,
            (Excitation::Step(a), Excitation::Step(b)) => {
                bits(a.amplitude, b.amplitude) && a.onset == b.onset
            }
            (Excitation::Sine(a), Excitation::Sine(b)) => {
                bits(a.amplitude, b.amplitude)
                    && bits(a.omega_dt, b.omega_dt)
                    && bits(a.phase, b.phase)
            }
            (Excitation::WhiteNoise(a), Excitation::WhiteNoise(b)) => {
                bits(a.std, b.std) && a.seed == b.seed
            }
            (Excitation::Sum(a), Excitation::Sum(b)) => {
                a.len() == b.len() && a.iter().zip(b).all(|(x, y)| x.same_signal(y))
            }
            _ => false,
        }
    }
}

impl Signal for Excitation {
    #[inline]
    fn value(&mut self, k: u64) -> f64 {
        match self {
            Excitation::None => 0.0,
            Excitation::Prbs(s) => s.value(k),
            Excitation::Step(s) => s.value(k),
            Excitation::Sine(s) => s.value(k),
            Excitation::WhiteNoise(s) => s.value(k),
            Excitation::Sum(v) => v.iter_mut().map(|s| s.value(k)).sum(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// `same_signal` holds for excitations built from one configuration and gives bit-identical
    /// values then; it fails for any parameter that changes a bit of the signal, ±0.0 included.
    #[test]
    fn same_signal_means_bit_identical_values() {
        let dt = 1e-4;
        let prbs = |a: f64, c: f64| {
            ExcitationConfig::Prbs(PrbsConfig {
                amplitude: a,
                chip_period: c,
            })
        };
        let step = |a: f64, o: f64| {
            ExcitationConfig::Step(StepConfig {
                amplitude: a,
                onset: o,
            })
        };
        let sine = |a: f64, f: f64, p: f64| {
            ExcitationConfig::Sine(SineConfig {
                amplitude: a,
                frequency: f,
                phase: p,
            })
        };
        let noise =
            |s: f64, seed: u64| ExcitationConfig::WhiteNoise(WhiteNoiseConfig { std: s, seed });
        let configs = [
            ExcitationConfig::None,
            prbs(1.0, 2e-3),
            prbs(-1.0, 2e-3),
            prbs(1.0, 3e-3),
            step(0.5, 0.01),
            step(-0.0, 0.01),
            step(0.0, 0.01),
            step(0.5, 0.02),
            sine(0.7, 10.0, 0.0),
            sine(0.7, 11.0, 0.0),
            sine(0.7, 10.0, 0.1),
            noise(0.5, 1),
            noise(0.5, 2),
            ExcitationConfig::Sum {
                terms: vec![prbs(1.0, 2e-3), noise(0.5, 1)],
            },
            ExcitationConfig::Sum {
                terms: vec![prbs(1.0, 2e-3), noise(0.5, 2)],
            },
        ];
        let values = |c: &ExcitationConfig| -> Vec<u64> {
            let mut x = Excitation::new(c, dt).unwrap();
            (0..400).map(|k| x.value(k).to_bits()).collect()
        };
        for (i, a) in configs.iter().enumerate() {
            for (j, b) in configs.iter().enumerate() {
                let (x, y) = (
                    Excitation::new(a, dt).unwrap(),
                    Excitation::new(b, dt).unwrap(),
                );
                assert_eq!(x.same_signal(&y), i == j, "{a:?} against {b:?}");
                if x.same_signal(&y) {
                    assert_eq!(values(a), values(b), "{a:?}");
                }
            }
            // A PRBS read elsewhere first is still the same signal.
            let mut read = Excitation::new(a, dt).unwrap();
            read.value(777);
            assert!(read.same_signal(&Excitation::new(a, dt).unwrap()));
            // … and gives the same values from the start: the read position is only a cache (what
            // a lock-step group relies on when lane 0's excitation serves every lane).
            let again: Vec<u64> = (0..400).map(|k| read.value(k).to_bits()).collect();
            assert_eq!(again, values(a), "{a:?} read at 777 first");
        }
        // −0.0 and 0.0 compare equal but are different signals after the onset.
        let (neg, pos) = (&configs[5], &configs[6]);
        let (x, y) = (
            Excitation::new(neg, dt).unwrap(),
            Excitation::new(pos, dt).unwrap(),
        );
        assert!(x == y && !x.same_signal(&y));
        assert_ne!(values(neg), values(pos));
    }

    #[test]
    fn first_chips_follow_the_definition_by_hand() {
        // s: 1 → 512 → 256 → 128 → 64 → 32 → 16 → 8 → (8^1)&1 = 1: 4|512 = 516 → 258 → 129 → …
        // outputs (s & 1): 1, 0, 0, 0, 0, 0, 0, 0, 0, 0, 1 (s = 129), …
        // s = 516: fb = (516 ^ 64) & 1 = 0 → 258; 258: fb = (258 ^ 32) & 1 = 0 → 129;
        // 129: out +1, fb = (129 ^ 16) & 1 = 1 → 64 | 512 = 576.
        let c = Prbs::chips();
        let want = [1, -1, -1, -1, -1, -1, -1, -1, -1, -1, 1, -1];
        assert_eq!(&c[..12], &want);
    }

    /// The cursor gives `amplitude · chip(k / hold)` in order (over several periods), after a jump,
    /// and when a sample is asked twice.
    #[test]
    fn cursor_equals_the_division_formula() {
        for (chip_period, dt) in [(2e-3, 1e-4), (1e-4, 1e-4), (3e-4, 1e-4)] {
            let cfg = PrbsConfig {
                amplitude: 0.7,
                chip_period,
            };
            let mut p = Prbs::new(&cfg, dt).unwrap();
            let want = |p: &Prbs, k: u64| 0.7 * p.chip(k / p.hold());
            let n = 3 * Prbs::PERIOD as u64 * p.hold() + 5;
            for k in 0..n {
                assert_eq!(p.value(k).to_bits(), want(&p, k).to_bits(), "k = {k}");
            }
            for k in [7, 7, 100_003, 2, 2, 3, 99, 98, 5_000_000_017] {
                assert_eq!(p.value(k).to_bits(), want(&p, k).to_bits(), "k = {k}");
            }
        }
    }

    #[test]
    fn period_is_1023_and_balanced() {
        let c = Prbs::chips();
        let plus = c.iter().filter(|&&x| x == 1).count();
        let minus = c.iter().filter(|&&x| x == -1).count();
        assert_eq!(plus, 512);
        assert_eq!(minus, 511);
        // maximal length: the LFSR state returns to 1 after exactly 1023 steps, not before.
        let mut s: u16 = 1;
        let mut n = 0;
        loop {
            let fb = (s ^ (s >> 3)) & 1;
            s = (s >> 1) | (fb << 9);
            n += 1;
            if s == 1 {
                break;
            }
            assert!(n < 2000);
        }
        assert_eq!(n, 1023);
        // and the sequence has no shorter period p dividing 1023 = 3·11·31.
        for p in [3usize, 11, 31, 33, 93, 341] {
            assert!((0..Prbs::PERIOD).any(|i| c[i] != c[(i + p) % Prbs::PERIOD]));
        }
        let mut prbs = Prbs::new(
            &PrbsConfig {
                amplitude: 2.5,
                chip_period: 1e-3,
            },
            1e-4,
        )
        .unwrap();
        for k in (0..30_000).step_by(7) {
            assert_eq!(prbs.value(k), prbs.value(k + 10 * 1023));
            assert_eq!(prbs.value(k).abs(), 2.5);
        }
    }

    #[test]
    fn hold_is_rounded_and_validated() {
        let p = Prbs::new(
            &PrbsConfig {
                amplitude: 1.0,
                chip_period: 2e-3,
            },
            3e-4,
        )
        .unwrap();
        assert_eq!(p.hold(), 7); // 6.67 → 7
        let e = Prbs::new(
            &PrbsConfig {
                amplitude: 1.0,
                chip_period: 1e-5,
            },
            1e-4,
        )
        .unwrap_err();
        assert!(matches!(
            e,
            FdiError::InvalidConfig {
                field: "prbs.chip_period",
                ..
            }
        ));
    }

    #[test]
    fn step_and_sine() {
        let mut s = Step::new(
            &StepConfig {
                amplitude: 3.0,
                onset: 0.00149,
            },
            1e-4,
        )
        .unwrap();
        assert_eq!(s.onset_sample(), 15);
        assert_eq!(s.value(14), 0.0);
        assert_eq!(s.value(15), 3.0);
        let mut w = Sine::new(
            &SineConfig {
                amplitude: 2.0,
                frequency: 50.0,
                phase: 0.0,
            },
            1e-4,
        )
        .unwrap();
        // quarter period of 50 Hz = 5 ms = 50 samples
        assert!((w.value(50) - 2.0).abs() < 1e-12);
        assert!(w.value(100).abs() < 1e-12);
        assert!(matches!(
            Sine::new(
                &SineConfig {
                    amplitude: 1.0,
                    frequency: -1.0,
                    phase: 0.0
                },
                1e-4
            ),
            Err(FdiError::InvalidConfig {
                field: "sine.frequency",
                ..
            })
        ));
    }

    #[test]
    fn white_noise_moments_and_determinism() {
        let mut w = WhiteNoise::new(&WhiteNoiseConfig { std: 2.0, seed: 42 }).unwrap();
        let n = 200_000u64;
        let (mut s1, mut s2) = (0.0, 0.0);
        for k in 0..n {
            let v = w.value(k);
            s1 += v;
            s2 += v * v;
        }
        let mean = s1 / n as f64;
        let var = s2 / n as f64 - mean * mean;
        // mean ~ N(0, 4/n): 5σ = 5·2/√n = 0.0224; var ~ 4 ± 5·4·√(2/n) = 0.063
        assert!(mean.abs() < 0.0224, "mean {mean}");
        assert!((var - 4.0).abs() < 0.063, "var {var}");
        // lag-1 correlation ~ N(0, 1/n): 5/√n = 0.0112
        let mut c = 0.0;
        for k in 0..n - 1 {
            c += w.value(k) * w.value(k + 1);
        }
        let rho = c / (n - 1) as f64 / var;
        assert!(rho.abs() < 0.0112, "lag-1 correlation {rho}");
        // random access and reseeding
        let mut w2 = WhiteNoise::new(&WhiteNoiseConfig { std: 2.0, seed: 42 }).unwrap();
        assert_eq!(w2.value(12345).to_bits(), w.value(12345).to_bits());
        let mut w3 = WhiteNoise::new(&WhiteNoiseConfig { std: 2.0, seed: 43 }).unwrap();
        assert_ne!(w3.value(12345), w.value(12345));
    }

    #[test]
    fn sum_of_signals() {
        let cfg = ExcitationConfig::Sum {
            terms: alloc::vec![
                ExcitationConfig::Step(StepConfig {
                    amplitude: 1.0,
                    onset: 0.0
                }),
                ExcitationConfig::Prbs(PrbsConfig::default()),
            ],
        };
        let mut e = Excitation::new(&cfg, 1e-4).unwrap();
        assert_eq!(e.value(0), 2.0);
        assert_eq!(e.value(20), 0.0);
        assert_eq!(
            Excitation::new(&ExcitationConfig::None, 1e-4)
                .unwrap()
                .value(5),
            0.0
        );
    }
}
