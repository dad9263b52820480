//! Simulated signal sources built from a resolved experiment: the plant plug-in's plant (a closed
//! loop, an open loop, …) with the excitation w(k) on its input 0, noise and the fault schedule.
//!
//! Seeds: every run's generator is ChaCha8 seeded with the master seed and put on a stream that
//! depends only on (run index, kind), so a run's noise never depends on which worker ran it or how
//! many runs there are (SPEC 8).

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

use fdi_plants::excitation::{
    Excitation, ExcitationConfig, PrbsConfig, Signal, SineConfig, StepConfig, WhiteNoiseConfig,
};
use fdi_traits::{LanePlant, Plant};

use crate::detector::{Sample, Source};
use crate::error::AppError;
use crate::experiment::Experiment;
use crate::lanes::{EachLane, LaneSource};
use crate::registry::PlantContext;
use crate::scenario::{ExcitationKind, ExcitationSection};

/// Whether a run has the scenario's fault or is fault-free.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum RunKind {
    /// With the scenario's fault.
    Fault,
    /// Fault-free (false-alarm runs of a study).
    Null,
    /// Fault-free runs used only to calibrate thresholds (their own seed stream).
    Calibration,
}

impl RunKind {
    /// `fault` or `null`, as written in `runs.csv`.
    pub fn name(self) -> &'static str {
        match self {
            RunKind::Fault => "fault",
            RunKind::Null => "null",
            RunKind::Calibration => "calibration",
        }
    }
}

/// Stream number of run `index` of `kind`: 3·index + (0 fault, 1 null, 2 calibration).
pub fn stream(index: u64, kind: RunKind) -> u64 {
    3 * index
        + match kind {
            RunKind::Fault => 0,
            RunKind::Null => 1,
            RunKind::Calibration => 2,
        }
}

/// The generator of run `index` of `kind` under `master` seed: ChaCha8 seeded with the master seed,
/// on stream [`stream`]`(index, kind)`.
pub fn run_rng(master: u64, index: u64, kind: RunKind) -> ChaCha8Rng {
    let mut rng = ChaCha8Rng::seed_from_u64(master);
    rng.set_stream(stream(index, kind));
    rng
}

/// The experiment's excitation configuration (`seed` feeds a noise excitation).
pub fn excitation_config(x: &ExcitationSection, seed: u64) -> ExcitationConfig {
    match x.kind {
        ExcitationKind::Prbs => ExcitationConfig::Prbs(PrbsConfig {
            amplitude: x.amplitude,
            chip_period: x.chip_period,
        }),
        ExcitationKind::Sine => ExcitationConfig::Sine(SineConfig {
            amplitude: x.amplitude,
            frequency: x.frequency,
            phase: 0.0,
        }),
        ExcitationKind::Step => ExcitationConfig::Step(StepConfig {
            amplitude: x.amplitude,
            onset: 0.0,
        }),
        ExcitationKind::Noise => ExcitationConfig::WhiteNoise(WhiteNoiseConfig {
            std: x.amplitude,
            seed,
        }),
    }
}

/// A simulated source: plant (closed or open loop), excitation, generator.
pub struct SimSource {
    plant: Box<dyn Plant>,
    input: Vec<f64>,
    excitation: Excitation,
    rng: ChaCha8Rng,
    out: Vec<f64>,
    /// Index of the measured output and of the applied input in the plant's outputs.
    y_index: usize,
    u_index: Option<usize>,
}

impl SimSource {
    /// Builds run `index` of `kind` of the experiment: its plant (from the plant plug-in), the
    /// excitation and the run's generator.
    pub fn new(exp: &Experiment, index: u64, kind: RunKind) -> Result<SimSource, AppError> {
        let dt = exp.dt;
        let rng = run_rng(exp.seed, index, kind);
        // The excitation noise (if any) gets its own seed, derived from the run's stream.
        let exc_seed = exp
            .seed
            .wrapping_mul(0x9e37_79b9_7f4a_7c15)
            .wrapping_add(stream(index, kind));
        let excitation = Excitation::new(&excitation_config(&exp.excitation, exc_seed), dt)?;
        let sim = exp.plant.build(&PlantContext {
            dt,
            faults: exp.faults_of(kind),
            noise_std: exp.noise_std,
            noise: exp.noise.clone(),
        })?;
        let n = sim.plant.n_outputs();
        if sim.measured >= n || sim.applied.is_some_and(|u| u >= n) || sim.plant.n_inputs() == 0 {
            return Err(AppError::Internal(format!(
                "plant `{}` names output {} / {:?} of {n} outputs and takes {} inputs",
                exp.plant.name(),
                sim.measured,
                sim.applied,
                sim.plant.n_inputs()
            )));
        }
        Ok(SimSource {
            input: vec![0.0; sim.plant.n_inputs()],
            plant: sim.plant,
            excitation,
            rng,
            out: vec![0.0; n],
            y_index: sim.measured,
            u_index: sim.applied,
        })
    }
}

impl SimSource {
    /// The sources of a lock-step group's lanes (runs of one study point, lane l = `srcs[l]`):
    /// their plants stepped together where the plant has a lock-step form ([`Plant::lanes`]),
    /// each source by itself otherwise. Either way lane l delivers exactly `srcs[l]`'s samples.
    pub fn into_lanes(srcs: Vec<SimSource>) -> Box<dyn LaneSource> {
        let plant = srcs.split_first().and_then(|(first, rest)| {
            let alike = rest.iter().all(|s| {
                s.y_index == first.y_index
                    && s.u_index == first.u_index
                    && s.input.len() == first.input.len()
                    && s.out.len() == first.out.len()
            });
            let others: Vec<&dyn Plant> = rest.iter().map(|s| &*s.plant).collect();
            alike
                .then(|| first.plant.lanes(&others))
                .flatten()
                .filter(|p| p.width() == srcs.len())
        });
        let Some(plant) = plant else {
            return Box::new(EachLane(srcs));
        };
        let (n_in, n_out) = (srcs[0].input.len(), srcs[0].out.len());
        let (y_index, u_index) = (srcs[0].y_index, srcs[0].u_index);
        let width = srcs.len();
        let (excitation, rngs): (Vec<Excitation>, _) =
            srcs.into_iter().map(|s| (s.excitation, s.rng)).unzip();
        let shared = excitation.iter().all(|x| x.same_signal(&excitation[0]));
        Box::new(SimLanes {
            plant,
            shared,
            excitation,
            rngs,
            input: vec![0.0; width * n_in],
            out: vec![0.0; width * n_out],
            n_in,
            n_out,
            y_index,
            u_index,
        })
    }
}

/// Simulated sources whose plants step in lock-step ([`LanePlant`]); each lane keeps its own
/// excitation and generator, and its samples are those of its own [`SimSource`] (the contract of
/// [`LanePlant`]).
struct SimLanes {
    plant: Box<dyn LanePlant>,
    /// Every lane's excitation gives lane 0's signal ([`Excitation::same_signal`]), so lane 0's
    /// value serves them all.
    shared: bool,
    excitation: Vec<Excitation>,
    rngs: Vec<ChaCha8Rng>,
    /// The plants' inputs and outputs, lane-major.
    input: Vec<f64>,
    out: Vec<f64>,
    n_in: usize,
    n_out: usize,
    y_index: usize,
    u_index: Option<usize>,
}

impl LaneSource for SimLanes {
    fn width(&self) -> usize {
        self.excitation.len()
    }

    fn plants_in_lock_step(&self) -> bool {
        true
    }

    #[inline]
    fn next(&mut self, k: u64, out: &mut [Sample]) -> Result<(), AppError> {
        if self.shared {
            let w = self.excitation[0].value(k);
            for l in 0..self.excitation.len() {
                self.input[l * self.n_in] = w;
            }
        } else {
            for (l, x) in self.excitation.iter_mut().enumerate() {
                self.input[l * self.n_in] = x.value(k);
            }
        }
        self.plant
            .step(k, &self.input, &mut self.out, &mut self.rngs)?;
        for (l, s) in out.iter_mut().enumerate() {
            let w = self.input[l * self.n_in];
            let y = &self.out[l * self.n_out..(l + 1) * self.n_out];
            *s = Sample {
                w,
                u: self.u_index.map_or(w, |i| y[i]),
                y: y[self.y_index],
            };
        }
        Ok(())
    }
}

impl Source for SimSource {
    fn dt(&self) -> f64 {
        self.plant.dt()
    }

    #[inline]
    fn next(&mut self, k: u64) -> Result<Sample, AppError> {
        let w = self.excitation.value(k);
        self.input[0] = w;
        self.plant
            .step(k, &self.input, &mut self.out, &mut self.rng)?;
        let u = match self.u_index {
            Some(i) => self.out[i],
            None => w,
        };
        Ok(Sample {
            w,
            u,
            y: self.out[self.y_index],
        })
    }
}
