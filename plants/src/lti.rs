//! Exact ZOH discretisations in fixed-size storage, for the per-sample path of linear plants.

use fdi_delta::zoh::Zoh;
use fdi_traits::{Arith, FdiError};
use nalgebra::{DMatrix, SMatrix, SVector};

/// x(k+1) = Φ x(k) + Γ u(k), the exact ZOH discretisation of ẋ = A x + B u (SPEC 1), stored in
/// stack matrices so that a step does not allocate.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct DiscreteLti<const N: usize, const M: usize> {
    /// Φ = e^{A·dt}.
    pub phi: SMatrix<f64, N, N>,
    /// Γ = ∫₀^dt e^{Aτ}dτ · B.
    pub gamma: SMatrix<f64, N, M>,
}

impl<const N: usize, const M: usize> DiscreteLti<N, M> {
    /// Discretises (A, B) with period `dt` through [`fdi_delta::zoh::Zoh`] (Ω computed directly).
    /// Allocates (construction time, or when a fault changes the parameters).
    pub fn from_continuous(
        a: &SMatrix<f64, N, N>,
        b: &SMatrix<f64, N, M>,
        dt: f64,
    ) -> Result<Self, FdiError> {
        let z = Zoh::new(
            &DMatrix::from_column_slice(N, N, a.as_slice()),
            &DMatrix::from_column_slice(N, M, b.as_slice()),
            dt,
        )?;
        Ok(DiscreteLti {
            phi: SMatrix::from_column_slice(z.phi.as_slice()),
            gamma: SMatrix::from_column_slice(z.gamma.as_slice()),
        })
    }

    /// One step: Φ x + Γ u (through [`lti_step`], the one implementation).
    #[inline]
    pub fn step(&self, x: &SVector<f64, N>, u: &SVector<f64, M>) -> SVector<f64, N> {
        let (x, u) = (x.data.0[0], u.data.0[0]);
        SVector::from(lti_step(
            |i, j| self.phi[(i, j)],
            |i, j| self.gamma[(i, j)],
            &x,
            &u,
        ))
    }
}

/// x(k+1) = Φ x + Γ u over any [`Arith`] scalar — one step of one system (`f64`) or of several in
/// lock-step ([`fdi_traits::Lanes`], each lane its own Φ and Γ) — with nalgebra's summation order
/// for `phi * x + gamma * u`: row i is `((Φᵢ₀x₀ + Φᵢ₁x₁) + …) + ((Γᵢ₀u₀ + Γᵢ₁u₁) + …)`, left to
/// right, so [`DiscreteLti::step`] is bit for bit what it was when it called nalgebra.
#[inline(always)]
pub fn lti_step<A: Arith, const N: usize, const M: usize>(
    phi: impl Fn(usize, usize) -> A,
    gamma: impl Fn(usize, usize) -> A,
    x: &[A; N],
    u: &[A; M],
) -> [A; N] {
    // A plain loop, not `array::from_fn`: its closure is not always inlined, and this runs per
    // sample.
    let mut out = [A::splat_lit(0.0); N];
    for (i, o) in out.iter_mut().enumerate() {
        let mut a = phi(i, 0) * x[0];
        for (j, xj) in x.iter().enumerate().skip(1) {
            a += phi(i, j) * *xj;
        }
        if M == 0 {
            // nalgebra's Γu of an N × 0 matrix is +0.
            *o = a + A::splat_lit(0.0);
            continue;
        }
        let mut b = gamma(i, 0) * u[0];
        for (j, uj) in u.iter().enumerate().skip(1) {
            b += gamma(i, j) * *uj;
        }
        *o = a + b;
    }
    out
}
