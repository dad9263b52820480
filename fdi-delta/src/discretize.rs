//! Continuous transfer function → ZOH transfer functions in z and δ (what `fdi discretize` prints).
//!
//! Algorithm (SPEC 1):
//! 1. validate and normalise b(s)/a(s) ([`Tf::new`]: monic den, num padded to the den's length);
//! 2. controllable canonical realisation (A, B, C, D) ([`StateSpace::from_tf`]);
//! 3. Ω by balanced scaling and squaring, A_δ = AΩ, B_δ = ΩB ([`crate::zoh::Zoh`]);
//! 4. the **δ** transfer function from (A_δ, B_δ, C, D) directly ([`StateSpace::to_tf`]: Hessenberg
//!    characteristic polynomial, controller-Hessenberg numerator), so it keeps its accuracy at small
//!    dt and for stiff systems;
//!
//!    4b. the δ constant coefficients from the exact ZOH identity: A_δ = AΩ with Ω a function of A
//!    (so AΩ = ΩA), hence det(−A_δ) = det(Ω)·det(−A) and C adj(−A_δ) B_δ = det(Ω)·C adj(−A) B, i.e.
//!    num_δ[n] = det(Ω)·b_n and den_δ[n] = det(Ω)·a_n. With a_n ≠ 0 we set
//!    num_δ[n] = den_δ[n]·(b_n/a_n): the δ DC gain num_δ[n]/den_δ[n] is the continuous b_n/a_n to a
//!    few roundings, and num_δ[n] is as accurate as den_δ[n] (a few eps), where any formula working
//!    from (A_δ, B_δ, C) alone cancels (its terms sum to a numerator 10⁵…10⁹ times smaller for poles
//!    spread over 4–6 decades). With a_n = 0 (a pole at the origin) den_δ[n] = 0 exactly and
//!    num_δ[n] = det(Ω)·b_n (LU determinant of Ω, whose eigenvalues (e^{λdt} − 1)/(λdt) are in (0, 1]
//!    for stable real poles);
//! 5. the **z** transfer function by the exact substitution δ = (z − 1)/dt of step 4
//!    ([`Tf::to_z`]): A_z(z) = dtⁿ·A_δ((z − 1)/dt). This direction is benign (a Taylor shift of
//!    well-scaled numbers), whereas forming Φ = I + dt·A_δ first would round away the low digits that
//!    carry the plant.
//!
//! Output conventions: descending powers, denominators monic, numerators of the same length as the
//! denominator (n + 1) with leading zeros where the numerator degree is lower; num[0] is D.
//! Agreement with 120-digit reference values (tools/reference/zoh_reference.py): see
//! `tests/scipy_reference.rs`; stiff systems with a finite zero: `tests/stiff_reference.rs`.
//!
//! ```
//! use fdi_delta::discretize_zoh;
//! // 1/(s + 2) at dt = 0.1: z: (1 − e^{−0.2})/2 / (z − e^{−0.2}).
//! let d = discretize_zoh(&[1.0], &[1.0, 2.0], 0.1).unwrap();
//! let p = (-0.2_f64).exp();
//! assert!((d.z.den()[1] + p).abs() < 1e-15);
//! assert!((d.z.num()[1] - (1.0 - p) / 2.0).abs() < 1e-15);
//! assert_eq!(d.z.num()[0], 0.0);
//! // δ: den δ + (1 − p)/dt → 2 as dt → 0.
//! assert!((d.delta.den()[1] - (1.0 - p) / 0.1).abs() < 1e-13);
//! // Errors are typed and name the field.
//! assert!(matches!(discretize_zoh(&[1.0], &[1.0, 2.0], 0.0),
//!     Err(fdi_traits::FdiError::InvalidConfig { field: "dt", .. })));
//! ```

use alloc::format;
use alloc::vec::Vec;

use fdi_traits::FdiError;

use nalgebra::DMatrix;

use crate::poly::Poly;
use crate::ss::StateSpace;
use crate::tf::{Domain, Tf, delta_to_z_poly};

/// The ZOH model of a continuous transfer function in both discrete forms.
#[derive(Clone, Debug, PartialEq)]
pub struct Discretized {
    /// Sampling period, s.
    pub dt: f64,
    /// z transfer function (descending in z, monic den, num padded to den's length).
    pub z: Tf<f64>,
    /// δ transfer function (descending in δ, monic den, num padded to den's length).
    pub delta: Tf<f64>,
}

/// ZOH discretisation of num_s(s)/den_s(s) (descending powers of s) with period `dt` (module docs).
///
/// Errors ([`FdiError::InvalidConfig`] naming `num`, `den` or `dt`): an empty list, a non-finite
/// coefficient, a zero leading denominator coefficient, an improper transfer function (numerator
/// degree above the denominator's, after trimming leading zeros of the numerator), `dt` not finite
/// and positive; [`FdiError::Numerical`] if ‖A·dt‖ is too large to scale.
///
/// Accuracy: the δ coefficients are accurate to a few eps times their condition number with respect
/// to the s coefficients (measured ≤ 1.8e-15 relative, coefficient by coefficient, for stiff systems
/// with poles over 6 decades and dt = 1e-6 … 1e-2, `tests/stiff_reference.rs`), and the δ DC gain
/// equals b_n/a_n. The z form is exact algebra of the δ form but its f64 coefficients cannot hold
/// what is below the rounding of the (z − 1)ⁿ-like terms they are summed from — e.g. the double
/// pole at −10⁶ with dt = 10⁻⁴ has the exact z denominator [1, −7.4e-44, 1.4e-87], which comes out
/// as noise of ~1e-16. [`Discretized::z_den_unreliable`], [`Discretized::z_num_unreliable`] and
/// [`Discretized::z_tiny_coefficients_unreliable`] say where; the δ form is accurate there. The z
/// denominator is exactly monic (z.den()[0] == 1.0).
pub fn discretize_zoh(num_s: &[f64], den_s: &[f64], dt: f64) -> Result<Discretized, FdiError> {
    if !(dt.is_finite() && dt > 0.0) {
        return Err(FdiError::invalid(
            "dt",
            format!("sampling period must be finite and > 0, got {dt}"),
        ));
    }
    let h = Tf::<f64>::new(num_s, den_s, Domain::S)?;
    if h.order() == 0 {
        // A static gain: the same in every domain.
        let g = [h.num()[0]];
        return Ok(Discretized {
            dt,
            z: Tf::new(&g, &[1.0], Domain::Z { dt })?,
            delta: Tf::new(&g, &[1.0], Domain::Delta { dt })?,
        });
    }
    let pair = StateSpace::from_tf(&h)?.zoh(dt)?;
    let delta = pair.delta.to_tf()?;
    let delta = with_exact_dc_gain(&h, delta, &pair.zoh.omega)?;
    let z = delta.to_z()?;
    Ok(Discretized { dt, z, delta })
}

/// The δ constant coefficients from the ZOH identity (module docs, step 4b): with a_n ≠ 0,
/// num_δ[n] = den_δ[n]·(b_n/a_n); with a_n = 0 (a pole at s = 0), den_δ[n] = 0 and
/// num_δ[n] = det(Ω)·b_n.
fn with_exact_dc_gain(
    h: &Tf<f64>,
    delta: Tf<f64>,
    omega: &DMatrix<f64>,
) -> Result<Tf<f64>, FdiError> {
    let n = h.order();
    let (a_n, b_n) = (h.den()[n], h.num()[n]);
    let mut num = delta.num().to_vec();
    let mut den = delta.den().to_vec();
    if a_n != 0.0 {
        num[n] = den[n] * (b_n / a_n);
    } else {
        den[n] = 0.0;
        num[n] = if b_n == 0.0 {
            0.0
        } else {
            omega.clone().lu().determinant() * b_n
        };
    }
    Tf::new(&num, &den, delta.domain())
}

impl Discretized {
    /// Per coefficient of the z denominator: `true` where the double z form cannot carry the
    /// coefficient (it is rounding noise), by the rule in
    /// [`Discretized::z_tiny_coefficients_unreliable`].
    pub fn z_den_unreliable(&self) -> Vec<bool> {
        z_unreliable(self.delta.den(), self.dt)
    }

    /// Per coefficient of the z numerator, the same rule as [`Discretized::z_den_unreliable`].
    pub fn z_num_unreliable(&self) -> Vec<bool> {
        z_unreliable(self.delta.num(), self.dt)
    }

    /// `true` when some z coefficient (denominator or numerator) is rounding noise: the z form then
    /// does not represent the model to f64 accuracy, and the δ form (which is accurate there) should
    /// be used.
    ///
    /// # The rule
    /// Coefficient k of dtⁿ·p((z − 1)/dt) = Σ_j p_j·dt^j·(z − 1)^{n−j} is a sum of terms whose
    /// absolute values add up to S_k = Σ_j C(n−j, k−j)·|p_j|·dt^j (the same conversion applied to
    /// |p_j| with the shift +1). Its rounding error in the conversion is at most (n + 1)·eps·S_k
    /// (at most n + 1 additions per term, the multiplications by ±1 exact), and the δ coefficients
    /// themselves carry a relative error of a few (n + 1)·eps, which the same S_k bounds. A
    /// coefficient is **unreliable** when S_k > 0 and |z_k| ≤ 4·(n + 1)·eps·S_k — then not even its
    /// leading digit is known (S_k = 0 means an exact zero, e.g. the padding of a numerator). Relative to the largest coefficient: S_k ≥ max over the terms, and at small
    /// dt (|p|·dt ≪ 1) S_k ≈ C(n, k) because the z form tends to (z − 1)ⁿ, so the rule flags
    /// coefficients below about 4·(n + 1)·C(n, k)·eps ≈ 10⁻¹⁵…10⁻¹³ of the largest (= 1, monic).
    /// Example: a double pole at −10⁶ with dt = 10⁻⁴ has the exact z denominator
    /// [1, −7.4·10⁻⁴⁴, 1.4·10⁻⁸⁷] while S = [1, 4, 4]: both small coefficients are flagged, the δ
    /// denominator [1, 2·10⁴, 10⁸] is accurate to a few eps.
    pub fn z_tiny_coefficients_unreliable(&self) -> bool {
        self.z_den_unreliable()
            .into_iter()
            .chain(self.z_num_unreliable())
            .any(|f| f)
    }
}

/// The flags for dtⁿ·p((z − 1)/dt) computed from the δ coefficients `p` (rule in
/// [`Discretized::z_tiny_coefficients_unreliable`]).
fn z_unreliable(p: &[f64], dt: f64) -> Vec<bool> {
    let n = p.len() - 1;
    let z = delta_to_z_poly(&Poly::new(p.to_vec()), dt, n);
    // S_k: the same scaling |p_j|·dt^j, then the shift by +1 of non-negative numbers (no
    // cancellation, so S_k itself is accurate to a few eps).
    let mut q = Vec::with_capacity(n + 1);
    let mut dtj = 1.0;
    for (j, &x) in p.iter().enumerate() {
        if j > 0 {
            dtj *= dt;
        }
        q.push(x.abs() * dtj);
    }
    let s = Poly::new(q).taylor_shift(1.0).into_coeffs();
    let floor = 4.0 * (n + 1) as f64 * f64::EPSILON;
    z.coeffs()
        .iter()
        .zip(&s)
        .map(|(zk, &sk)| sk > 0.0 && zk.abs() <= floor * sk)
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn field(r: Result<Discretized, FdiError>) -> &'static str {
        match r {
            Err(FdiError::InvalidConfig { field, .. }) => field,
            other => panic!("expected InvalidConfig, got {other:?}"),
        }
    }

    #[test]
    fn each_validation_branch() {
        assert_eq!(field(discretize_zoh(&[], &[1.0, 1.0], 0.1)), "num");
        assert_eq!(field(discretize_zoh(&[1.0], &[], 0.1)), "den");
        assert_eq!(field(discretize_zoh(&[f64::NAN], &[1.0, 1.0], 0.1)), "num");
        assert_eq!(
            field(discretize_zoh(&[1.0], &[1.0, f64::NEG_INFINITY], 0.1)),
            "den"
        );
        assert_eq!(field(discretize_zoh(&[1.0], &[0.0, 1.0], 0.1)), "den");
        assert_eq!(
            field(discretize_zoh(&[1.0, 2.0, 3.0], &[1.0, 1.0], 0.1)),
            "num"
        );
        assert_eq!(field(discretize_zoh(&[1.0], &[1.0, 1.0], 0.0)), "dt");
        assert_eq!(field(discretize_zoh(&[1.0], &[1.0, 1.0], -1e-3)), "dt");
        assert_eq!(field(discretize_zoh(&[1.0], &[1.0, 1.0], f64::NAN)), "dt");
        // Leading zeros of the numerator are trimmed, not an error.
        let d = discretize_zoh(&[0.0, 0.0, 1.0], &[1.0, 1.0], 0.1).unwrap();
        assert_eq!(d.z.num().len(), 2);
    }

    #[test]
    fn static_gain_and_biproper() {
        let d = discretize_zoh(&[6.0], &[2.0], 0.1).unwrap();
        assert_eq!(d.z.num(), &[3.0]);
        assert_eq!(d.delta.den(), &[1.0]);
        // (s + 1)/(s + 5) = 1 − 4/(s + 5): D = 1, z-den z − e^{−0.5}, z-num z − 1 + 4(1 − e^{−0.5})/5 ... D·den + Γ-part.
        let d = discretize_zoh(&[1.0, 1.0], &[1.0, 5.0], 0.1).unwrap();
        let p = (-0.5_f64).exp();
        assert!((d.z.num()[0] - 1.0).abs() < 1e-15);
        assert!((d.z.num()[1] - (-p - 4.0 * (1.0 - p) / 5.0)).abs() < 1e-15);
    }
}
