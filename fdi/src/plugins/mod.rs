//! The built-in plug-ins, registered in one place ([`builtin`]), one line each.
//!
//! Each module implements one registration trait of [`crate::registry`] for the library types:
//!
//! | kind | names |
//! |---|---|
//! | plants | `mlv` ([`mlv::MlvPlant`]), `dc_motor` ([`dc_motor::DcMotorPlant`]) |
//! | structures | `paper2`, `full3`, `second_order` ([`structures`]) |
//! | estimators | `rls` (every covariance modification, chains, every update form), `ud` ([`estimators`]); `els`, `iv` (noise models, [`noise_estimators`]) |
//! | residual tests | `chi2`, `fisher`, `student`, `cusum`, `cusum_var`, `glr`, `page_hinkley`, `param_change` ([`tests`]) |

pub mod dc_motor;
pub mod estimators;
pub mod mlv;
pub mod noise_estimators;
pub mod structures;
pub mod tests;

use crate::registry::Registry;

/// The built-in structures, as a type-level list (extend it with [`crate::commands::Cli::structure`]).
pub type BuiltinStructures = (
    structures::SecondOrderStructure,
    (
        structures::Full3Structure,
        (structures::Paper2Structure, ()),
    ),
);

/// The built-in estimators, as a type-level list (extend it with [`crate::commands::Cli::estimator`]).
pub type BuiltinEstimators = (
    noise_estimators::ElsEstimator,
    (
        noise_estimators::IvEstimator,
        (estimators::UdEstimator, (estimators::RlsEstimator, ())),
    ),
);

/// Every built-in plug-in.
pub fn builtin() -> Registry {
    let mut r = Registry::with_lists::<BuiltinStructures, BuiltinEstimators>();
    r.add_plant::<mlv::MlvPlant>();
    r.add_plant::<dc_motor::DcMotorPlant>();
    r.add_test::<tests::ChiSquareTest>();
    r.add_test::<tests::FisherTest>();
    r.add_test::<tests::StudentTest>();
    r.add_test::<tests::CusumTest>();
    r.add_test::<tests::CusumVarianceTest>();
    r.add_test::<tests::GlrTest>();
    r.add_test::<tests::PageHinkleyTest>();
    r.add_test::<tests::ParameterChangeTest>();
    r
}
