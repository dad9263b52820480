//! The built-in model structures (SPEC 3): `paper2`, `full3`, `second_order`. Each may carry the
//! offset regressor; the choice is a type (the parameter count stays a compile-time constant), made
//! here once per experiment.

use serde::{Deserialize, Serialize};

use fdi_delta::structure::{
    Full3, Full3Config, NoOffset, P0Scaling, Scaled, SecondOrder, SecondOrderConfig, TimeScale,
    WithOffset,
};
use fdi_traits::{Form, Real};

use crate::error::AppError;
use crate::registry::{ConfigIssue, Signals, StructureContext, StructurePlugin, StructureVisitor};

/// The keys every built-in structure has: the SVF pole, the offset regressor and the P(0) scaling.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SvfTable {
    /// SVF pole η, 1/s (E = (δ + η)ⁿ); needs 0 < η·dt < 2.
    pub eta: f64,
    /// Add the offset regressor (the constant 1 through the input's filter chain).
    pub offset: bool,
    /// P(0) = p0·diag(1/sᵢ²) (SPEC 3.5).
    pub p0: f64,
    /// Typical output magnitude y_s for the P(0) scaling (output units).
    pub y_scale: f64,
    /// Typical input magnitude u_s for the P(0) scaling (input units).
    pub u_scale: f64,
    /// Coordinates: physical (`none`), or scaled for fixed point — samples divided by
    /// y_scale/u_scale, filters in ρ = δ/σ with σ = the filter rate (`rate`) or the nearest power
    /// of two (`pow2`); fdi-delta's `structure` docs.
    pub scaling: ScalingName,
}

/// The `scaling` key of the built-in structures.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ScalingName {
    /// Physical coordinates.
    #[default]
    None,
    /// ρ = δ/η (prefilter: δ·tm), samples in units of y_scale, u_scale.
    Rate,
    /// ρ = δ/2^k, 2^k the power of two nearest η (and 1/tm).
    Pow2,
}

impl ScalingName {
    fn scaled(self, y_s: f64, u_s: f64) -> Option<Scaled> {
        let time = match self {
            ScalingName::None => return None,
            ScalingName::Rate => TimeScale::Rate,
            ScalingName::Pow2 => TimeScale::Pow2,
        };
        Some(Scaled { time, y_s, u_s })
    }
}

impl Default for SvfTable {
    fn default() -> Self {
        SvfTable {
            eta: 300.0,
            offset: false,
            p0: 1e6,
            y_scale: 1e-5,
            u_scale: 1.0,
            scaling: ScalingName::None,
        }
    }
}

impl SvfTable {
    fn validate(&self, dt: f64) -> Result<(), ConfigIssue> {
        ConfigIssue::positive("eta", self.eta)?;
        let eta_dt = self.eta * dt;
        if !(eta_dt > 0.0 && eta_dt < 2.0) {
            return Err(ConfigIssue::new(
                "eta",
                format!(
                    "η·dt = {eta_dt} must lie in (0, 2) for a stable state-variable filter; with dt = {dt} this needs η < {}",
                    2.0 / dt
                ),
            ));
        }
        ConfigIssue::positive("p0", self.p0)?;
        ConfigIssue::positive("y_scale", self.y_scale)?;
        ConfigIssue::positive("u_scale", self.u_scale)
    }

    /// Refuses a P(0) diagonal with an entry that is not a finite, normal, positive number of the
    /// detector's scalar (`p0`·1/sᵢ² overflows for p0 = 1e300, underflows to 0 for a huge
    /// y_scale), blaming the key farthest from its default and listing all three. For fixed point
    /// an entry must lie in [2¹⁰·LSB, MAX/2¹⁶] (ten significant bits; headroom for P·φ sums).
    fn check_p0<T: Real>(
        &self,
        diag: impl IntoIterator<Item = T>,
        keys: [&'static str; 3],
    ) -> Result<(), AppError> {
        let d: Vec<f64> = diag.into_iter().map(|x| x.to_f64()).collect();
        // Smallest normal number of the detector's scalar (fixed point: see above).
        let fixed = T::NAME.starts_with('q');
        let (lo, hi) = if T::NAME == "f32" {
            (f32::MIN_POSITIVE as f64, f64::INFINITY)
        } else if fixed {
            let max = T::max_value().map_or(f64::INFINITY, |m| m.to_f64());
            (1024.0 * T::eps().to_f64(), max / 65536.0)
        } else {
            (f64::MIN_POSITIVE, f64::INFINITY)
        };
        if d.iter().all(|&x| x.is_finite() && x >= lo && x <= hi) {
            return Ok(());
        }
        if fixed && self.scaling == ScalingName::None {
            return Err(AppError::Fdi(fdi_traits::FdiError::InvalidConfig {
                field: keys[0],
                reason: format!(
                    "P(0) = {d:?} does not fit the fixed-point scalar {} (entries must lie in [{lo:e}, {hi:e}]): set `scaling = \"rate\"` or `\"pow2\"` in this structure's table, which runs the chain in scaled coordinates (P(0) = p0·I)",
                    T::NAME
                ),
            }));
        }
        if fixed {
            return Err(AppError::Fdi(fdi_traits::FdiError::InvalidConfig {
                field: keys[0],
                reason: format!(
                    "P(0) = {d:?} (p0 = {}, y_scale = {}, u_scale = {}) does not fit the fixed-point scalar {}: every entry must lie in [{lo:e}, {hi:e}] (ten significant bits, and 16 bits of headroom for the products P·φ and g·gᵀ of the update); in scaled coordinates P(0) is about p0·I, so choose p0 ≤ {hi:e} (1e3 is ample: the prior then weighs as much as a millisecond of data)",
                    self.p0,
                    self.y_scale,
                    self.u_scale,
                    T::NAME
                ),
            }));
        }
        let dflt = SvfTable::default();
        let dist = |v: f64, d: f64| (v / d).ln().abs();
        let cand = [
            (keys[0], dist(self.p0, dflt.p0)),
            (keys[1], dist(self.y_scale, dflt.y_scale)),
            (keys[2], dist(self.u_scale, dflt.u_scale)),
        ];
        let key = cand
            .iter()
            .fold(cand[0], |a, b| if b.1 > a.1 { *b } else { a })
            .0;
        Err(AppError::Fdi(fdi_traits::FdiError::InvalidConfig {
            field: key,
            reason: format!(
                "P(0) = p0·diag(1/sᵢ²) from p0 = {}, y_scale = {}, u_scale = {} (η = {}) has entries {d:?}; every entry must be a finite positive {} number: y_scale and u_scale are the typical magnitudes of the output and the input, p0 about 1e6",
                self.p0,
                self.y_scale,
                self.u_scale,
                self.eta,
                T::NAME
            ),
        }))
    }

    fn scaled(&self) -> Option<Scaled> {
        self.scaling.scaled(self.y_scale, self.u_scale)
    }

    fn scaling(&self) -> P0Scaling {
        P0Scaling {
            p0: self.p0,
            y_s: self.y_scale,
            v_s: self.u_scale,
        }
    }
}

/// `[structure.paper2]`: the SVF keys and, optionally, the prefilter time constant.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Paper2Table {
    /// SVF pole η, 1/s (E = (δ + η)²); needs 0 < η·dt < 2.
    pub eta: f64,
    /// Add the offset regressor.
    pub offset: bool,
    /// P(0) = p0·diag(1/sᵢ²) (SPEC 3.5).
    pub p0: f64,
    /// Typical output magnitude y_s for the P(0) scaling (output units).
    pub y_scale: f64,
    /// Typical input magnitude u_s for the P(0) scaling (input units).
    pub u_scale: f64,
    /// Known time constant Tm of the input prefilter 1/(δ + 1/Tm), s; default: the plant's (`tm`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub tm: Option<f64>,
    /// Coordinates (see [`SvfTable::scaling`]).
    pub scaling: ScalingName,
}

impl Default for Paper2Table {
    fn default() -> Self {
        let s = SvfTable::default();
        Paper2Table {
            eta: s.eta,
            offset: s.offset,
            p0: s.p0,
            y_scale: s.y_scale,
            u_scale: s.u_scale,
            tm: None,
            scaling: s.scaling,
        }
    }
}

impl Paper2Table {
    fn svf(&self) -> SvfTable {
        SvfTable {
            eta: self.eta,
            offset: self.offset,
            p0: self.p0,
            y_scale: self.y_scale,
            u_scale: self.u_scale,
            scaling: self.scaling,
        }
    }
}

fn units(signals: &Signals, per_time: u32, offset: bool, names: &[&str]) -> Vec<String> {
    let (y, u) = (&signals.output.unit, &signals.input.unit);
    let sup = ["", "", "²", "³"][per_time as usize];
    let mut v: Vec<String> = names.iter().map(|s| s.to_string()).collect();
    v.push(format!("{y}/({u} s{sup})"));
    if offset {
        v.push(format!("{y}/s{sup}"));
    }
    v
}

macro_rules! with_offset {
    ($offset:expr, $O:ident => $body:expr) => {
        if $offset {
            type $O = WithOffset;
            $body
        } else {
            type $O = NoOffset;
            $body
        }
    };
}

/// `paper2`: (δ² + a1δ + a0)y = b0·u/(δ + 1/Tm), Tm known (SPEC 3.2).
pub struct Paper2Structure;

impl StructurePlugin for Paper2Structure {
    const NAME: &'static str = "paper2";
    const ABOUT: &'static str = "second order with the known input prefilter 1/(δ + 1/Tm): θ = [e1−a1, e0−a0, b0] (SPEC 3.2)";
    type Config = Paper2Table;

    fn validate(c: &Paper2Table, dt: f64) -> Result<(), ConfigIssue> {
        c.svf().validate(dt)?;
        if let Some(tm) = c.tm {
            ConfigIssue::positive("tm", tm)?;
        }
        Ok(())
    }

    fn model_units(c: &Paper2Table, s: &Signals) -> Vec<String> {
        units(s, 3, c.offset, &["1/s²", "1/s"])
    }

    fn build<T: Real, F: Form, V: StructureVisitor<T>>(
        c: &Paper2Table,
        ctx: &StructureContext,
        v: V,
    ) -> Result<V::Output, AppError> {
        let tm = c.tm.or_else(|| ctx.known("tm")).ok_or_else(|| {
            AppError::Usage(
                "structure `paper2` needs the prefilter time constant: set `structure.paper2.tm` (the plant offers none)"
                    .into(),
            )
        })?;
        let cfg = SecondOrderConfig {
            eta: c.eta,
            dt: ctx.dt,
            tm: Some(tm),
        };
        with_offset!(c.offset, O => {
            let mut model = SecondOrder::<T, F, O>::new(cfg)?;
            if let Some(sc) = c.svf().scaled() {
                model = model.scaled(sc)?;
            }
            let p0 = model.p0_diagonal(&c.svf().scaling())?;
            c.svf().check_p0(p0.iter().copied(), [
                "structure.paper2.p0",
                "structure.paper2.y_scale",
                "structure.paper2.u_scale",
            ])?;
            v.visit(model, p0)
        })
    }
}

/// `second_order`: (δ² + a1δ + a0)y = b0·u (no prefilter).
pub struct SecondOrderStructure;

impl StructurePlugin for SecondOrderStructure {
    const NAME: &'static str = "second_order";
    const ABOUT: &'static str = "second order: (δ² + a1δ + a0)y = b0·u, θ = [e1−a1, e0−a0, b0]";
    type Config = SvfTable;

    fn validate(c: &SvfTable, dt: f64) -> Result<(), ConfigIssue> {
        c.validate(dt)
    }

    fn model_units(c: &SvfTable, s: &Signals) -> Vec<String> {
        units(s, 2, c.offset, &["1/s²", "1/s"])
    }

    fn build<T: Real, F: Form, V: StructureVisitor<T>>(
        c: &SvfTable,
        ctx: &StructureContext,
        v: V,
    ) -> Result<V::Output, AppError> {
        let cfg = SecondOrderConfig {
            eta: c.eta,
            dt: ctx.dt,
            tm: None,
        };
        with_offset!(c.offset, O => {
            let mut model = SecondOrder::<T, F, O>::new(cfg)?;
            if let Some(sc) = c.scaled() {
                model = model.scaled(sc)?;
            }
            let p0 = model.p0_diagonal(&c.scaling())?;
            c.check_p0(p0.iter().copied(), [
                "structure.second_order.p0",
                "structure.second_order.y_scale",
                "structure.second_order.u_scale",
            ])?;
            v.visit(model, p0)
        })
    }
}

/// `full3`: (δ³ + c2δ² + c1δ + c0)y = d0·u (SPEC 3.3).
pub struct Full3Structure;

impl StructurePlugin for Full3Structure {
    const NAME: &'static str = "full3";
    const ABOUT: &'static str =
        "third order: (δ³ + c2δ² + c1δ + c0)y = d0·u, θ = [e2−c2, e1−c1, e0−c0, d0] (SPEC 3.3)";
    type Config = SvfTable;

    fn validate(c: &SvfTable, dt: f64) -> Result<(), ConfigIssue> {
        c.validate(dt)
    }

    fn model_units(c: &SvfTable, s: &Signals) -> Vec<String> {
        units(s, 3, c.offset, &["1/s³", "1/s²", "1/s"])
    }

    fn build<T: Real, F: Form, V: StructureVisitor<T>>(
        c: &SvfTable,
        ctx: &StructureContext,
        v: V,
    ) -> Result<V::Output, AppError> {
        let cfg = Full3Config {
            eta: c.eta,
            dt: ctx.dt,
        };
        with_offset!(c.offset, O => {
            let mut model = Full3::<T, F, O>::new(cfg)?;
            if let Some(sc) = c.scaled() {
                model = model.scaled(sc)?;
            }
            let p0 = model.p0_diagonal(&c.scaling())?;
            c.check_p0(p0.iter().copied(), [
                "structure.full3.p0",
                "structure.full3.y_scale",
                "structure.full3.u_scale",
            ])?;
            v.visit(model, p0)
        })
    }
}
