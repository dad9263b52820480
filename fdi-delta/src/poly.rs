//! Polynomials with real coefficients in **descending** powers, generic over the scalar.
//!
//! `Poly { c }` means c[0]·xⁿ + c[1]·xⁿ⁻¹ + … + c[n]. Leading zeros are allowed (a numerator padded
//! to its denominator's length keeps them); [`Poly::degree`] ignores them, [`Poly::len`] does not.
//!
//! The two primitives behind the exact z↔δ conversions (SPEC 1) are [`Poly::taylor_shift`],
//! p(x) ↦ p(x + a), and [`Poly::scale_arg`], p(x) ↦ p(s·x).
//!
//! ```
//! use fdi_delta::poly::Poly;
//! // (x + 1)² = x² + 2x + 1, shifted by −1 gives x².
//! let p = Poly::new(vec![1.0, 2.0, 1.0]);
//! assert_eq!(p.taylor_shift(-1.0).coeffs(), &[1.0, 0.0, 0.0]);
//! assert_eq!(Poly::linear_power(1.0_f64, 3).coeffs(), &[1.0, 3.0, 3.0, 1.0]);
//! assert_eq!(p.eval(2.0), 9.0);
//! ```

use alloc::vec;
use alloc::vec::Vec;

use fdi_traits::{FdiError, Real};
use nalgebra::{Complex, DMatrix};

/// A polynomial in descending powers.
#[derive(Clone, Debug, PartialEq)]
pub struct Poly<T> {
    c: Vec<T>,
}

impl<T: Real> Poly<T> {
    /// A polynomial from its coefficients in descending powers. An empty vector is the zero
    /// polynomial `[0]`.
    pub fn new(coeffs: Vec<T>) -> Self {
        if coeffs.is_empty() {
            Poly { c: vec![T::zero()] }
        } else {
            Poly { c: coeffs }
        }
    }

    /// A polynomial from `f64` coefficients (rounded to `T`).
    pub fn from_f64(coeffs: &[f64]) -> Self {
        Self::new(coeffs.iter().map(|&x| T::lit(x)).collect())
    }

    /// The constant polynomial `a`.
    pub fn constant(a: T) -> Self {
        Poly { c: vec![a] }
    }

    /// (x + r)ⁿ by the binomial theorem, coefficient of x^{n−k} = C(n, k)·rᵏ (each computed in `T`
    /// from the exact integer binomial). For n = 0 this is 1.
    pub fn linear_power(r: T, n: usize) -> Self {
        let mut c = Vec::with_capacity(n + 1);
        let mut binom = 1.0_f64; // C(n, k), exact for n ≤ 56
        let mut rk = T::one();
        for k in 0..=n {
            c.push(T::lit(binom) * rk);
            binom = binom * (n - k) as f64 / (k + 1) as f64;
            rk *= r;
        }
        Poly { c }
    }

    /// Coefficients, descending.
    pub fn coeffs(&self) -> &[T] {
        &self.c
    }

    /// Consumes the polynomial, returning the coefficients (descending).
    pub fn into_coeffs(self) -> Vec<T> {
        self.c
    }

    /// Number of stored coefficients (formal degree + 1, leading zeros included).
    pub fn len(&self) -> usize {
        self.c.len()
    }

    /// True when no coefficient is stored (never: the zero polynomial stores `[0]`).
    pub fn is_empty(&self) -> bool {
        self.c.is_empty()
    }

    /// Degree, ignoring leading zeros (0 for the zero polynomial).
    pub fn degree(&self) -> usize {
        match self.c.iter().position(|x| *x != T::zero()) {
            Some(i) => self.c.len() - 1 - i,
            None => 0,
        }
    }

    /// True when every coefficient is zero.
    pub fn is_zero(&self) -> bool {
        self.c.iter().all(|x| *x == T::zero())
    }

    /// The same polynomial without leading zeros (the zero polynomial becomes `[0]`).
    pub fn trimmed(&self) -> Self {
        let d = self.degree();
        Poly::new(self.c[self.c.len() - 1 - d..].to_vec())
    }

    /// The same polynomial with leading zeros added to `len` coefficients (no-op if already longer).
    pub fn padded(&self, len: usize) -> Self {
        if self.c.len() >= len {
            return self.clone();
        }
        let mut c = vec![T::zero(); len - self.c.len()];
        c.extend_from_slice(&self.c);
        Poly { c }
    }

    /// Leading (highest-power, nonzero) coefficient; 0 for the zero polynomial.
    pub fn leading(&self) -> T {
        self.c
            .iter()
            .copied()
            .find(|x| *x != T::zero())
            .unwrap_or_else(T::zero)
    }

    /// Value at `x` (Horner).
    pub fn eval(&self, x: T) -> T {
        let mut acc = T::zero();
        for &c in &self.c {
            acc = acc * x + c;
        }
        acc
    }

    /// Every coefficient times `s`.
    pub fn scale(&self, s: T) -> Self {
        Poly {
            c: self.c.iter().map(|&x| x * s).collect(),
        }
    }

    /// The product with `other` (convolution).
    pub fn mul(&self, other: &Self) -> Self {
        let mut c = vec![T::zero(); self.c.len() + other.c.len() - 1];
        for (i, &a) in self.c.iter().enumerate() {
            for (j, &b) in other.c.iter().enumerate() {
                c[i + j] += a * b;
            }
        }
        Poly { c }
    }

    /// The sum with `other` (aligned at the constant term).
    pub fn add(&self, other: &Self) -> Self {
        let n = self.c.len().max(other.c.len());
        let a = self.padded(n);
        let b = other.padded(n);
        Poly {
            c: a.c.iter().zip(b.c.iter()).map(|(&x, &y)| x + y).collect(),
        }
    }

    /// p(x + a): repeated synthetic division (Horner's Taylor shift), O(n²), same length.
    pub fn taylor_shift(&self, a: T) -> Self {
        let mut c = self.c.clone();
        let n = c.len();
        // After pass i, c[n-1-i..] ... classic algorithm on descending coefficients.
        for i in 0..n {
            for j in 1..n - i {
                let prev = c[j - 1];
                c[j] += a * prev;
            }
        }
        Poly { c }
    }

    /// p(s·x): the coefficient of x^k is multiplied by s^k. Same length.
    pub fn scale_arg(&self, s: T) -> Self {
        let n = self.c.len();
        let mut c = self.c.clone();
        let mut sk = T::one();
        for k in 0..n {
            c[n - 1 - k] *= sk;
            sk *= s;
        }
        Poly { c }
    }

    /// The monic polynomial p / leading(p), trimmed; the leading coefficient is exactly 1. Errors
    /// for the zero polynomial or a non-finite result.
    pub fn monic(&self) -> Result<Self, FdiError> {
        let t = self.trimmed();
        let lead = t.c[0];
        if lead == T::zero() {
            return Err(FdiError::numerical(
                "Poly::monic",
                "the zero polynomial has no monic form",
            ));
        }
        let mut m = Poly {
            c: t.c.iter().map(|&x| x / lead).collect(),
        };
        m.c[0] = T::one();
        if m.c.iter().any(|x| !x.is_finite()) {
            return Err(FdiError::numerical(
                "Poly::monic",
                "dividing by the leading coefficient overflowed",
            ));
        }
        Ok(m)
    }

    /// Rounds every coefficient to another scalar type (e.g. f64 → f32 for word-length studies).
    pub fn cast<U: Real>(&self) -> Poly<U> {
        Poly {
            c: self.c.iter().map(|x| U::lit(x.to_f64())).collect(),
        }
    }
}

impl Poly<f64> {
    /// The monic polynomial with the given real roots, Π(x − rᵢ).
    pub fn from_real_roots(roots: &[f64]) -> Self {
        let mut p = Poly::constant(1.0);
        for &r in roots {
            p = p.mul(&Poly::new(vec![1.0, -r]));
        }
        p
    }

    /// The complex roots: eigenvalues of the (balanced) companion matrix by nalgebra's real Schur
    /// decomposition. Leading zeros are ignored. Errors for the zero polynomial, non-finite
    /// coefficients, or when the QR iteration does not converge.
    pub fn roots(&self) -> Result<Vec<Complex<f64>>, FdiError> {
        if self.c.iter().any(|x| !x.is_finite()) {
            return Err(FdiError::numerical(
                "Poly::roots",
                "coefficients must be finite",
            ));
        }
        let m = self.monic()?;
        let n = m.degree();
        if n == 0 {
            return Ok(Vec::new());
        }
        let mut a = DMatrix::<f64>::zeros(n, n);
        for j in 0..n {
            a[(0, j)] = -m.c[j + 1];
        }
        for i in 1..n {
            a[(i, i - 1)] = 1.0;
        }
        let d = crate::zoh::balance(&a);
        let ab = DMatrix::from_fn(n, n, |i, j| a[(i, j)] * d[j] / d[i]);
        let schur = nalgebra::Schur::try_new(ab, f64::EPSILON, 10_000).ok_or_else(|| {
            FdiError::numerical("Poly::roots", "Schur (QR) iteration did not converge")
        })?;
        Ok(schur.complex_eigenvalues().iter().copied().collect())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shift_and_scale_by_hand() {
        // p(x) = 2x² − 3x + 5; p(x + 2) = 2x² + 5x + 7; p(3x) = 18x² − 9x + 5.
        let p = Poly::new(vec![2.0, -3.0, 5.0]);
        assert_eq!(p.taylor_shift(2.0).coeffs(), &[2.0, 5.0, 7.0]);
        assert_eq!(p.scale_arg(3.0).coeffs(), &[18.0, -9.0, 5.0]);
        assert_eq!(p.eval(2.0), 7.0);
        assert_eq!(
            p.mul(&Poly::new(vec![1.0, 1.0])).coeffs(),
            &[2.0, -1.0, 2.0, 5.0]
        );
        assert_eq!(p.add(&Poly::new(vec![1.0])).coeffs(), &[2.0, -3.0, 6.0]);
    }

    #[test]
    fn degree_trim_pad_monic() {
        let p = Poly::new(vec![0.0, 0.0, 4.0, 2.0]);
        assert_eq!(p.degree(), 1);
        assert_eq!(p.len(), 4);
        assert_eq!(p.trimmed().coeffs(), &[4.0, 2.0]);
        assert_eq!(p.monic().unwrap().coeffs(), &[1.0, 0.5]);
        assert_eq!(p.trimmed().padded(3).coeffs(), &[0.0, 4.0, 2.0]);
        assert!(Poly::<f64>::new(vec![]).is_zero());
        assert!(Poly::new(vec![0.0, 0.0]).monic().is_err());
    }

    #[test]
    fn roots_of_known_polynomial() {
        // (x − 1)(x + 2)(x² + 1)
        let p = Poly::from_real_roots(&[1.0, -2.0]).mul(&Poly::new(vec![1.0, 0.0, 1.0]));
        let mut r = p.roots().unwrap();
        r.sort_by(|a, b| (a.re, a.im).partial_cmp(&(b.re, b.im)).unwrap());
        let want = [(-2.0, 0.0), (0.0, -1.0), (0.0, 1.0), (1.0, 0.0)];
        for (z, w) in r.iter().zip(want) {
            assert!(
                (z.re - w.0).abs() < 1e-12 && (z.im - w.1).abs() < 1e-12,
                "{z}"
            );
        }
    }
}
