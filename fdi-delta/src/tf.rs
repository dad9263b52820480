//! SISO transfer functions in s, z and δ, and the exact z↔δ conversion (SPEC 1).
//!
//! # Conventions
//! * Coefficients in **descending** powers of the domain's variable (s, z or δ).
//! * The denominator is **monic** (den[0] = 1), degree n.
//! * The numerator is **padded with leading zeros to n + 1 coefficients** (the denominator's length);
//!   leading zeros of a given numerator are trimmed first, so `num.len() == den.len()` always and
//!   num[0] is the direct feed-through D. A numerator of higher degree than the denominator is
//!   improper and refused.
//!
//! # z ↔ δ
//! With z = 1 + dt·δ and a monic n-th order denominator:
//! A_δ(δ) = A_z(1 + dt·δ)/dtⁿ and B_δ(δ) = B_z(1 + dt·δ)/dtⁿ (the same factor keeps A_δ monic and the
//! ratio unchanged); back: A_z(z) = dtⁿ·A_δ((z − 1)/dt) (SPEC 1). Both are exact algebra: a Taylor
//! shift by ±1 and a scaling of the argument by dt^{±1}.
//!
//! ```
//! use fdi_delta::tf::{Domain, Tf};
//! // ZOH of 1/(s + 2) at dt = 0.1: (1 − p)/2 / (z − p), p = e^{−0.2}.
//! let dt = 0.1;
//! let p = (-0.2_f64).exp();
//! let hz = Tf::<f64>::new(&[(1.0 - p) / 2.0], &[1.0, -p], Domain::Z { dt }).unwrap();
//! let hd = hz.to_delta().unwrap();
//! // δ form: ((1 − p)/(2dt)) / (δ + (1 − p)/dt)
//! assert!((hd.den()[1] - (1.0 - p) / dt).abs() < 1e-14);
//! assert!((hd.num()[1] - (1.0 - p) / (2.0 * dt)).abs() < 1e-14);
//! let back = hd.to_z().unwrap();
//! assert!((back.den()[1] + p).abs() < 1e-15);
//! // Both forms give the same step response.
//! let u = vec![1.0; 20];
//! let (yz, yd) = (hz.simulate(&u).unwrap(), hd.simulate(&u).unwrap());
//! assert!(yz.iter().zip(&yd).all(|(a, b)| (a - b).abs() < 1e-14));
//! ```

use alloc::format;
use alloc::vec;
use alloc::vec::Vec;

use fdi_traits::{FdiError, Real};

use crate::poly::Poly;

/// The variable of a transfer function.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Domain {
    /// Laplace variable s (continuous time).
    S,
    /// Forward shift z with sampling period `dt`.
    Z {
        /// Sampling period, s.
        dt: f64,
    },
    /// Delta operator δ = (z − 1)/dt with sampling period `dt`.
    Delta {
        /// Sampling period, s.
        dt: f64,
    },
}

impl Domain {
    /// The sampling period of a discrete domain, `None` for s.
    pub fn dt(&self) -> Option<f64> {
        match *self {
            Domain::S => None,
            Domain::Z { dt } | Domain::Delta { dt } => Some(dt),
        }
    }

    /// Short name: `"s"`, `"z"` or `"delta"`.
    pub fn name(&self) -> &'static str {
        match self {
            Domain::S => "s",
            Domain::Z { .. } => "z",
            Domain::Delta { .. } => "delta",
        }
    }

    fn validate(&self) -> Result<(), FdiError> {
        if let Some(dt) = self.dt()
            && !(dt.is_finite() && dt > 0.0)
        {
            return Err(FdiError::invalid(
                "dt",
                format!("sampling period must be finite and > 0, got {dt}"),
            ));
        }
        Ok(())
    }
}

/// A SISO transfer function num/den in one [`Domain`] (conventions in the module docs).
#[derive(Clone, Debug, PartialEq)]
pub struct Tf<T> {
    num: Poly<T>,
    den: Poly<T>,
    domain: Domain,
}

fn check_coeffs(field: &'static str, c: &[f64]) -> Result<(), FdiError> {
    if c.is_empty() {
        return Err(FdiError::invalid(
            field,
            "coefficient list is empty; give at least one coefficient (descending powers)",
        ));
    }
    if let Some((i, x)) = c.iter().enumerate().find(|(_, x)| !x.is_finite()) {
        return Err(FdiError::invalid(
            field,
            format!("coefficient {i} is {x}; all coefficients must be finite numbers"),
        ));
    }
    Ok(())
}

impl<T: Real> Tf<T> {
    /// A transfer function from `f64` coefficients in descending powers (rounded to `T` after
    /// normalisation in f64). Errors ([`FdiError::InvalidConfig`] naming `num`, `den` or `dt`): empty
    /// lists, non-finite numbers, a zero leading denominator coefficient, an improper ratio
    /// (deg num > deg den), a discrete domain with dt not finite and positive.
    pub fn new(num: &[f64], den: &[f64], domain: Domain) -> Result<Self, FdiError> {
        domain.validate()?;
        check_coeffs("num", num)?;
        check_coeffs("den", den)?;
        if den[0] == 0.0 {
            return Err(FdiError::invalid(
                "den",
                format!(
                    "leading coefficient is 0 (den = {den:?}); give the denominator without leading zeros"
                ),
            ));
        }
        let n = den.len() - 1;
        let numt = Poly::new(num.to_vec()).trimmed();
        if numt.degree() > n {
            return Err(FdiError::invalid(
                "num",
                format!(
                    "improper transfer function: numerator degree {} > denominator degree {n}",
                    numt.degree()
                ),
            ));
        }
        let lead = den[0];
        let d: Vec<f64> = den.iter().map(|x| x / lead).collect();
        let nn: Vec<f64> = numt
            .padded(n + 1)
            .coeffs()
            .iter()
            .map(|x| x / lead)
            .collect();
        if d.iter().chain(nn.iter()).any(|x| !x.is_finite()) {
            return Err(FdiError::invalid(
                "den",
                format!("dividing by the leading coefficient {lead:e} overflowed"),
            ));
        }
        Ok(Tf {
            num: Poly::from_f64(&nn),
            den: Poly::from_f64(&d),
            domain,
        })
    }

    /// A transfer function from polynomials already in `T` (normalised like [`Tf::new`]).
    pub fn from_polys(num: Poly<T>, den: Poly<T>, domain: Domain) -> Result<Self, FdiError> {
        let nf: Vec<f64> = num.coeffs().iter().map(|x| x.to_f64()).collect();
        let df: Vec<f64> = den.trimmed().coeffs().iter().map(|x| x.to_f64()).collect();
        // Validate in f64, then normalise in T (keeps T's own rounding).
        let _ = Tf::<f64>::new(&nf, &df, domain)?;
        let den = den.trimmed();
        let n = den.len() - 1;
        let lead = den.coeffs()[0];
        // Divide (not multiply by 1/lead, which can leave den[0] = 1 ± 1 ulp) and set the leading
        // coefficient to exactly 1.
        let mut d: Vec<T> = den.coeffs().iter().map(|&x| x / lead).collect();
        d[0] = T::one();
        let nn: Vec<T> = num
            .trimmed()
            .padded(n + 1)
            .coeffs()
            .iter()
            .map(|&x| x / lead)
            .collect();
        Ok(Tf {
            num: Poly::new(nn),
            den: Poly::new(d),
            domain,
        })
    }

    /// Numerator, descending, padded to the denominator's length.
    pub fn num(&self) -> &[T] {
        self.num.coeffs()
    }

    /// Monic denominator, descending.
    pub fn den(&self) -> &[T] {
        self.den.coeffs()
    }

    /// Numerator polynomial.
    pub fn num_poly(&self) -> &Poly<T> {
        &self.num
    }

    /// Denominator polynomial.
    pub fn den_poly(&self) -> &Poly<T> {
        &self.den
    }

    /// Order n (denominator degree).
    pub fn order(&self) -> usize {
        self.den.len() - 1
    }

    /// The domain.
    pub fn domain(&self) -> Domain {
        self.domain
    }

    /// Rounds all coefficients to another scalar type.
    pub fn cast<U: Real>(&self) -> Tf<U> {
        Tf {
            num: self.num.cast(),
            den: self.den.cast(),
            domain: self.domain,
        }
    }

    /// The δ form of a z transfer function: B_z(1 + dt·δ)/dtⁿ over A_z(1 + dt·δ)/dtⁿ (exact algebra).
    /// Errors with [`FdiError::Unsupported`] unless the domain is z.
    pub fn to_delta(&self) -> Result<Tf<T>, FdiError> {
        let Domain::Z { dt } = self.domain else {
            return Err(FdiError::Unsupported {
                what: "to_delta",
                reason: format!(
                    "needs a z transfer function, this one is in {} (s → δ is a discretisation: use discretize_zoh)",
                    self.domain.name()
                ),
            });
        };
        let n = self.order();
        let conv = |p: &Poly<T>| z_to_delta_poly(p, T::lit(dt), n);
        Ok(Tf {
            num: conv(&self.num),
            den: conv(&self.den),
            domain: Domain::Delta { dt },
        })
    }

    /// The z form of a δ transfer function: dtⁿ·B_δ((z − 1)/dt) over dtⁿ·A_δ((z − 1)/dt) (exact
    /// algebra). Errors with [`FdiError::Unsupported`] unless the domain is δ.
    pub fn to_z(&self) -> Result<Tf<T>, FdiError> {
        let Domain::Delta { dt } = self.domain else {
            return Err(FdiError::Unsupported {
                what: "to_z",
                reason: format!(
                    "needs a δ transfer function, this one is in {} (s → z is a discretisation: use discretize_zoh)",
                    self.domain.name()
                ),
            });
        };
        let n = self.order();
        let conv = |p: &Poly<T>| delta_to_z_poly(p, T::lit(dt), n);
        Ok(Tf {
            num: conv(&self.num),
            den: conv(&self.den),
            domain: Domain::Z { dt },
        })
    }

    /// Output sequence for the input sequence `u` from rest (all initial conditions zero).
    ///
    /// * z: the difference equation y(k) = Σᵢ bᵢ u(k−i) − Σ_{i≥1} aᵢ y(k−i) (descending indices).
    /// * δ: the δ-controllable-canonical state space x(k+1) = x(k) + dt·(A x(k) + B u(k)),
    ///   y(k) = C x(k) + D u(k), so the δ form is simulated with δ arithmetic.
    ///
    /// Errors with [`FdiError::Unsupported`] for the s domain.
    pub fn simulate(&self, u: &[T]) -> Result<Vec<T>, FdiError> {
        let n = self.order();
        let a = self.den.coeffs();
        let b = self.num.coeffs();
        let mut y = Vec::with_capacity(u.len());
        match self.domain {
            Domain::S => {
                return Err(FdiError::Unsupported {
                    what: "simulate",
                    reason: "an s transfer function has no sample sequence; discretise it first"
                        .into(),
                });
            }
            Domain::Z { .. } => {
                for k in 0..u.len() {
                    let mut acc = T::zero();
                    for i in 0..=n.min(k) {
                        acc += b[i] * u[k - i];
                    }
                    for i in 1..=n.min(k) {
                        acc -= a[i] * y[k - i];
                    }
                    y.push(acc);
                }
            }
            Domain::Delta { dt } => {
                let dt = T::lit(dt);
                // δx1 = −Σ a_{j+1} x_j + u, δx_{i} = x_{i−1}; y = Σ (b_{j+1} − a_{j+1} b0) x_j + b0 u.
                let d = b[0];
                let c: Vec<T> = (0..n).map(|j| b[j + 1] - a[j + 1] * d).collect();
                let mut x = vec![T::zero(); n];
                for &uk in u {
                    let mut yk = d * uk;
                    for j in 0..n {
                        yk += c[j] * x[j];
                    }
                    y.push(yk);
                    if n > 0 {
                        let mut dx0 = uk;
                        for j in 0..n {
                            dx0 -= a[j + 1] * x[j];
                        }
                        for i in (1..n).rev() {
                            let inc = dt * x[i - 1];
                            x[i] += inc;
                        }
                        x[0] += dt * dx0;
                    }
                }
            }
        }
        Ok(y)
    }

    /// Impulse response (u = 1, 0, 0, …) of length `len`.
    pub fn impulse_response(&self, len: usize) -> Result<Vec<T>, FdiError> {
        let mut u = vec![T::zero(); len];
        if len > 0 {
            u[0] = T::one();
        }
        self.simulate(&u)
    }

    /// Step response (u = 1, 1, …) of length `len`.
    pub fn step_response(&self, len: usize) -> Result<Vec<T>, FdiError> {
        self.simulate(&vec![T::one(); len])
    }
}

/// p(z) (length n + 1) ↦ p(1 + dt·δ)/dtⁿ, descending in δ.
///
/// With q(w) = p(1 + w) (Taylor shift) the coefficient of δ^{n−j} is q_j/dt^j: the leading
/// coefficient is carried over unchanged (a monic p gives an exactly monic result), and no 1/dt is
/// rounded.
pub fn z_to_delta_poly<T: Real>(p: &Poly<T>, dt: T, n: usize) -> Poly<T> {
    let q = p.padded(n + 1).taylor_shift(T::one()).into_coeffs();
    let mut c = Vec::with_capacity(q.len());
    let mut dtj = T::one();
    for (j, &x) in q.iter().enumerate() {
        if j > 0 {
            dtj *= dt;
        }
        c.push(x / dtj);
    }
    Poly::new(c)
}

/// p(δ) (length n + 1) ↦ dtⁿ·p((z − 1)/dt), descending in z.
///
/// dtⁿ·p((z − 1)/dt) = Σ_j p_j·dt^j·(z − 1)^{n−j}: the coefficients are scaled by dt^j and then
/// Taylor-shifted by −1. The leading coefficient is carried over unchanged (a monic p gives an
/// exactly monic result).
pub fn delta_to_z_poly<T: Real>(p: &Poly<T>, dt: T, n: usize) -> Poly<T> {
    let q = p.padded(n + 1).into_coeffs();
    let mut c = Vec::with_capacity(q.len());
    let mut dtj = T::one();
    for (j, &x) in q.iter().enumerate() {
        if j > 0 {
            dtj *= dt;
        }
        c.push(x * dtj);
    }
    Poly::new(c).taylor_shift(-T::one())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn validation_names_the_field() {
        let z = Domain::Z { dt: 0.1 };
        let f = |r: Result<Tf<f64>, FdiError>| match r {
            Err(FdiError::InvalidConfig { field, .. }) => field,
            other => panic!("expected InvalidConfig, got {other:?}"),
        };
        assert_eq!(f(Tf::new(&[], &[1.0], z)), "num");
        assert_eq!(f(Tf::new(&[1.0], &[], z)), "den");
        assert_eq!(f(Tf::new(&[f64::NAN], &[1.0, 1.0], z)), "num");
        assert_eq!(f(Tf::new(&[1.0], &[1.0, f64::INFINITY], z)), "den");
        assert_eq!(f(Tf::new(&[1.0], &[0.0, 1.0], z)), "den");
        assert_eq!(f(Tf::new(&[1.0, 0.0, 0.0], &[1.0, 1.0], z)), "num");
        assert_eq!(f(Tf::new(&[1.0], &[1.0, 1.0], Domain::Z { dt: 0.0 })), "dt");
        assert_eq!(
            f(Tf::new(&[1.0], &[1.0, 1.0], Domain::Delta { dt: -1.0 })),
            "dt"
        );
    }

    #[test]
    fn normalises_and_pads() {
        let h = Tf::<f64>::new(&[0.0, 2.0], &[2.0, 4.0, 6.0], Domain::S).unwrap();
        assert_eq!(h.num(), &[0.0, 0.0, 1.0]);
        assert_eq!(h.den(), &[1.0, 2.0, 3.0]);
        assert_eq!(h.order(), 2);
    }

    #[test]
    fn delta_of_double_pole_by_hand() {
        // A_z = (z − p)², p = 1 − a·dt: A_δ = (δ + a)² exactly (z − p = dt(δ + a)).
        let (a, dt) = (3.0, 0.125);
        let p = 1.0 - a * dt;
        let h = Tf::<f64>::new(&[1.0], &[1.0, -2.0 * p, p * p], Domain::Z { dt }).unwrap();
        let d = h.to_delta().unwrap();
        assert_eq!(d.den(), &[1.0, 2.0 * a, a * a]);
        // B_δ = 1/dt²
        assert_eq!(d.num(), &[0.0, 0.0, 64.0]);
        assert!(matches!(d.to_delta(), Err(FdiError::Unsupported { .. })));
        assert!(matches!(h.to_z(), Err(FdiError::Unsupported { .. })));
    }
}
