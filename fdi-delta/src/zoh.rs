//! Zero-order-hold discretisation in z form (Φ, Γ) and δ form (A_δ, B_δ) via Ω (SPEC 1).
//!
//! For ẋ = A x + B u held constant over each period `dt`:
//!
//! * Ω = (1/dt)∫₀^dt e^{Aτ} dτ = Σ_{k≥0} (A·dt)^k/(k+1)!
//! * A_δ = A·Ω, B_δ = Ω·B (δ form: δx = A_δ x + B_δ u)
//! * Φ = I + dt·A_δ, Γ = dt·B_δ (z form: x(k+1) = Φ x(k) + Γ u(k))
//!
//! Ω is computed directly — a truncated Taylor series at `dt/2^s` with ‖A·dt‖/2^s ≤ 1/2, then `s`
//! doublings that never subtract nearly equal numbers:
//! with E = Φ − I = A·dt·Ω, `Ω(2h) = Ω(h) + E(h)Ω(h)/2` and `E(2h) = 2E(h) + E(h)²`.
//! The series and the doublings run in double-double arithmetic ([`omega`]); Φ, Γ, A_δ and B_δ are
//! formed from the double-double Ω and rounded once.
//! (Φ − I)/dt is never formed: at small `dt` that subtraction cancels most digits, which is the
//! defect the delta operator exists to avoid. [`naive_delta_from_phi`] does exactly that, for
//! comparison in tests and studies.
//!
//! ```
//! use fdi_delta::zoh::Zoh;
//! use nalgebra::dmatrix;
//! // ẋ = −2x + u: Φ = e^{−2dt}, Γ = (1 − e^{−2dt})/2, A_δ = (e^{−2dt} − 1)/dt.
//! let dt = 1e-3;
//! let z = Zoh::new(&dmatrix![-2.0], &dmatrix![1.0], dt).unwrap();
//! assert!((z.phi[(0, 0)] - (-2.0 * dt).exp()).abs() < 1e-15);
//! assert!((z.a_delta[(0, 0)] - (-2.0 * dt).exp_m1() / dt).abs() < 1e-13);
//! assert!((z.b_delta[(0, 0)] - (-(-2.0 * dt).exp_m1()) / (2.0 * dt)).abs() < 1e-13);
//! ```

#![allow(non_snake_case)]

use alloc::format;
use nalgebra::DMatrix;

use fdi_traits::FdiError;

use crate::dd::DdMat;

/// Cap on the Taylor terms of Ω at the scaled step (‖A·h‖ ≤ 1/2 needs about 25 for 2⁻¹⁰⁶).
const SERIES_CAP: usize = 60;

/// A ZOH discretisation, both forms.
#[derive(Clone, Debug, PartialEq)]
pub struct Zoh {
    /// Sampling period, s.
    pub dt: f64,
    /// Ω = (1/dt)∫₀^dt e^{Aτ}dτ.
    pub omega: DMatrix<f64>,
    /// A_δ = AΩ.
    pub a_delta: DMatrix<f64>,
    /// B_δ = ΩB.
    pub b_delta: DMatrix<f64>,
    /// Φ = e^{A·dt} = I + dt·A_δ.
    pub phi: DMatrix<f64>,
    /// Γ = dt·B_δ.
    pub gamma: DMatrix<f64>,
}

impl Zoh {
    /// Discretises (A, B) with period `dt`. Errors: non-square A, row mismatch of B, non-finite
    /// entries, `dt` not finite and positive.
    pub fn new(A: &DMatrix<f64>, B: &DMatrix<f64>, dt: f64) -> Result<Self, FdiError> {
        if !(dt.is_finite() && dt > 0.0) {
            return Err(FdiError::invalid(
                "dt",
                format!("sampling period must be finite and > 0, got {dt}"),
            ));
        }
        let n = A.nrows();
        if A.ncols() != n {
            return Err(FdiError::DimensionMismatch {
                what: "A (columns)",
                expected: n,
                found: A.ncols(),
            });
        }
        if B.nrows() != n {
            return Err(FdiError::DimensionMismatch {
                what: "B (rows)",
                expected: n,
                found: B.nrows(),
            });
        }
        if A.iter().chain(B.iter()).any(|x| !x.is_finite()) {
            return Err(FdiError::NonFinite {
                what: "state-space matrix entry",
                step: 0,
            });
        }
        // Ω in double-double, every derived matrix formed from it in double-double and rounded
        // once: the entries then carry the last f64 bit even where the f64 computation's normwise
        // errors would swamp the small entries (stiff systems at large ‖A·dt‖).
        let om = omega_dd(A, dt)?;
        let Add = DdMat::from_f64(A);
        let ad = Add.mul(&om);
        let bd = om.mul(&DdMat::from_f64(B));
        let omega = om.to_f64();
        let a_delta = ad.to_f64();
        let b_delta = bd.to_f64();
        let phi = DdMat::identity(n).add(&ad.map(|x| x.mul_f64(dt))).to_f64();
        let gamma = bd.map(|x| x.mul_f64(dt)).to_f64();
        Ok(Zoh {
            dt,
            omega,
            a_delta,
            b_delta,
            phi,
            gamma,
        })
    }
}

/// Ω(dt) = Σ_{k≥0} (A·dt)^k/(k+1)! by scaling and squaring without cancellation (module docs),
/// rounded to f64 from a double-double computation ([`Zoh::new`] keeps the double-double Ω for
/// A_δ and B_δ).
///
/// A is first balanced by an exact diagonal similarity D⁻¹AD with powers of two (Parlett–Reinsch,
/// [`balance`]); Ω is computed for the balanced matrix and mapped back, Ω = D Ω_b D⁻¹, which is exact.
/// Balancing makes the normwise rounding errors of the series and the doublings small relative to the
/// individual entries too, which matters for companion matrices with entries spanning many decades
/// (the MLV's has 1 … 4·10⁶): their small entries of Ω carry the ZOH sampling zeros. The series and
/// the doublings run in double-double (≈ 106 bits, [`crate::dd`]): the doublings of a stiff system
/// (‖A·dt‖ up to 10⁴ and more) accumulate normwise errors that in f64 reach 10⁻¹⁰ of the small
/// entries which carry the numerator; in double-double they stay below the final rounding.
///
/// Errors ([`FdiError::Numerical`]): ‖A·dt‖ too large to scale (more than 1100 halvings), or the
/// Taylor series not converged in [`SERIES_CAP`] terms (impossible for finite input at ‖A·h‖ ≤ 1/2;
/// the check guards against non-finite intermediate values).
pub fn omega(A: &DMatrix<f64>, dt: f64) -> Result<DMatrix<f64>, FdiError> {
    Ok(omega_dd(A, dt)?.to_f64())
}

fn omega_dd(A: &DMatrix<f64>, dt: f64) -> Result<DdMat, FdiError> {
    let d = balance(A);
    let Ab = DMatrix::from_fn(A.nrows(), A.ncols(), |i, j| A[(i, j)] * d[j] / d[i]);
    let mut ob = omega_unbalanced(&Ab, dt)?;
    let n = ob.rows;
    for i in 0..n {
        for j in 0..n {
            let x = ob.get(i, j).scale_pow2(d[i] / d[j]);
            ob.set(i, j, x);
        }
    }
    Ok(ob)
}

/// Diagonal balancing with powers of two (Parlett & Reinsch 1969, as in LAPACK `dgebal` without
/// permutations): returns d with D⁻¹AD (entries `A[i][j]·d[j]/d[i]`) having comparable row and column
/// norms. Powers of two make the similarity exact in binary floating point.
pub fn balance(A: &DMatrix<f64>) -> alloc::vec::Vec<f64> {
    let n = A.nrows();
    let mut d = alloc::vec![1.0_f64; n];
    if n < 2 {
        return d;
    }
    let radix = 2.0_f64;
    let mut converged = false;
    let mut sweeps = 0;
    while !converged && sweeps < 100 {
        converged = true;
        sweeps += 1;
        for i in 0..n {
            let mut c = 0.0;
            let mut r = 0.0;
            for j in 0..n {
                if j != i {
                    c += (A[(j, i)] * d[i] / d[j]).abs();
                    r += (A[(i, j)] * d[j] / d[i]).abs();
                }
            }
            if c == 0.0 || r == 0.0 || !c.is_finite() || !r.is_finite() {
                continue;
            }
            let s = c + r;
            let mut f = 1.0;
            let mut cc = c;
            let mut rr = r;
            while cc < rr / radix {
                cc *= radix;
                rr /= radix;
                f *= radix;
            }
            while cc >= rr * radix {
                cc /= radix;
                rr *= radix;
                f /= radix;
            }
            if (cc + rr) < 0.95 * s {
                converged = false;
                d[i] *= f;
            }
        }
    }
    d
}

fn omega_unbalanced(A: &DMatrix<f64>, dt: f64) -> Result<DdMat, FdiError> {
    let n = A.nrows();
    let norm = A.iter().map(|x| x.abs()).fold(0.0, f64::max) * n as f64 * dt; // ≥ ‖A dt‖∞
    if !norm.is_finite() {
        return Err(FdiError::numerical("ZOH Ω", "‖A·dt‖ is not finite"));
    }
    let mut s = 0u32;
    let mut h = dt;
    let mut scaled = norm;
    while scaled > 0.5 {
        scaled *= 0.5;
        h *= 0.5;
        s += 1;
        if s > 1100 {
            return Err(FdiError::numerical("ZOH Ω", "‖A·dt‖ is too large to scale"));
        }
    }
    // A·h exactly as a double-double (h = dt/2^s; the product is split error-free).
    let Ah = DdMat::from_f64(A).map(|x| x.mul_f64(h));
    // Taylor series Ω(h) = Σ (Ah)^k/(k+1)!, terms shrink at least by 1/2 per order.
    let mut om = DdMat::identity(n);
    let mut term = DdMat::identity(n);
    let tol = 1e-2 * f64::EPSILON * f64::EPSILON; // below the double-double unit roundoff
    let mut converged = n == 0;
    for k in 1..=SERIES_CAP {
        term = term.mul(&Ah).map(|x| x.div_f64(k as f64 + 1.0));
        om = om.add(&term);
        let t = term.amax();
        if !t.is_finite() {
            break;
        }
        if t <= tol * om.amax() {
            converged = true;
            break;
        }
    }
    if !converged {
        return Err(FdiError::numerical(
            "ZOH Ω",
            format!("Taylor series of Ω did not converge in {SERIES_CAP} terms at ‖A·h‖ ≤ 1/2"),
        ));
    }
    let mut E = Ah.mul(&om);
    for _ in 0..s {
        // Ω(2h) = Ω(h) + E(h)Ω(h)/2, E(2h) = 2E(h) + E(h)²
        om = om.add(&E.mul(&om).map(|x| x.scale_pow2(0.5)));
        E = E.map(|x| x.scale_pow2(2.0)).add(&E.mul(&E));
    }
    Ok(om)
}

#[cfg(feature = "std")]
/// The naive δ matrices (Φ − I)/dt and Γ/dt from Φ = e^{A·dt} (nalgebra's `exp`), for comparison
/// only: this loses about log10(1/(‖A‖dt)) digits. Needs the `std` feature (nalgebra's `exp`).
pub fn naive_delta_from_phi(
    A: &DMatrix<f64>,
    B: &DMatrix<f64>,
    dt: f64,
) -> (DMatrix<f64>, DMatrix<f64>) {
    let n = A.nrows();
    let m = B.ncols();
    // Augmented exponential exp([[A, B], [0, 0]] dt) = [[Φ, Γ], [0, I]].
    let mut M = DMatrix::<f64>::zeros(n + m, n + m);
    M.view_mut((0, 0), (n, n)).copy_from(&(A * dt));
    M.view_mut((0, n), (n, m)).copy_from(&(B * dt));
    let e = M.exp();
    let phi = e.view((0, 0), (n, n)).into_owned();
    let gamma = e.view((0, n), (n, m)).into_owned();
    ((phi - DMatrix::identity(n, n)) / dt, gamma / dt)
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::dmatrix;

    #[test]
    fn double_integrator_is_exact() {
        // A = [[0,1],[0,0]]: Ω = I + A dt/2, Φ = [[1, dt],[0,1]], Γ = [dt²/2, dt].
        let dt = 0.01;
        let z = Zoh::new(&dmatrix![0.0, 1.0; 0.0, 0.0], &dmatrix![0.0; 1.0], dt).unwrap();
        assert_eq!(z.omega, dmatrix![1.0, dt / 2.0; 0.0, 1.0]);
        assert!((z.gamma[(0, 0)] - dt * dt / 2.0).abs() < 1e-18);
        assert!((z.gamma[(1, 0)] - dt).abs() < 1e-18);
    }

    #[test]
    fn large_dt_uses_doubling_and_matches_exp() {
        let A = dmatrix![-3.0, 2.0; -1.0, -0.5];
        let B = dmatrix![1.0; 0.5];
        let dt = 2.0;
        let z = Zoh::new(&A, &B, dt).unwrap();
        let phi = (&A * dt).exp();
        assert!((&z.phi - &phi).amax() < 1e-13);
        // Γ = A⁻¹(Φ − I)B for invertible A.
        let g = A.clone().try_inverse().unwrap() * (&phi - DMatrix::identity(2, 2)) * &B;
        assert!((&z.gamma - g).amax() < 1e-13);
    }

    #[test]
    fn rejects_bad_input() {
        let A = dmatrix![1.0];
        assert!(matches!(
            Zoh::new(&A, &dmatrix![1.0], 0.0),
            Err(FdiError::InvalidConfig { field: "dt", .. })
        ));
        assert!(matches!(
            Zoh::new(&A, &dmatrix![1.0; 1.0], 0.1),
            Err(FdiError::DimensionMismatch { .. })
        ));
        assert!(matches!(
            Zoh::new(&dmatrix![f64::NAN], &dmatrix![1.0], 0.1),
            Err(FdiError::NonFinite { .. })
        ));
    }
}
