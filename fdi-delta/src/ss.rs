//! SISO state space ↔ transfer function, and ZOH discretisation to z and δ form.
//!
//! * [`StateSpace::from_tf`]: controllable canonical form of a monic-normalised transfer function
//!   (A companion with first row −a_{n−1} … −a_0, B = e₁, C = [b_{n−1} − a_{n−1}D, …, b_0 − a_0 D],
//!   D = b_n).
//! * [`StateSpace::to_tf`]: the characteristic polynomial by orthogonal Hessenberg reduction and the
//!   Hessenberg recurrence (no eigenvalues, no Faddeev–LeVerrier), and the numerator from the
//!   controller-Hessenberg form: orthogonal (Q, β) with QᵀB = β·e₁ and H = QᵀAQ upper Hessenberg
//!   give C adj(xI − A) B = β·Σ_k (CQ)_k·(Π_{j<k} h_{j+1,j})·det(xI − H_{k+1:n,k+1:n}).
//!   Unlike scipy's `poly(A − BC) − poly(A)` this never subtracts two denominators, so tiny
//!   numerator coefficients (sampling zeros, z form at small dt) keep their relative accuracy; and
//!   unlike the Markov-parameter formula num = (D + Σⱼ CAʲB·x^{−j−1})·den (truncated), which this
//!   crate used before, no powers of A appear: for stiff systems those terms grow like |λ_max|ʲ and
//!   cancelled by up to 10⁹ in the constant coefficient.
//! * [`StateSpace::zoh`]: ZOH in both forms via [`Zoh`] (Ω computed directly, SPEC 1).
//!
//! ```
//! use fdi_delta::ss::StateSpace;
//! use fdi_delta::tf::{Domain, Tf};
//! let h = Tf::<f64>::new(&[1.0, 3.0], &[1.0, 2.0, 10.0], Domain::S).unwrap();
//! let ss = StateSpace::from_tf(&h).unwrap();
//! let back = ss.to_tf().unwrap();
//! for (a, b) in back.den().iter().zip(h.den()) { assert!((a - b).abs() < 1e-13); }
//! for (a, b) in back.num().iter().zip(h.num()) { assert!((a - b).abs() < 1e-13); }
//! let pair = ss.zoh(0.05).unwrap();
//! assert_eq!(pair.delta.domain, Domain::Delta { dt: 0.05 });
//! ```

#![allow(non_snake_case)]

use alloc::format;
use alloc::vec;
use alloc::vec::Vec;

use fdi_traits::FdiError;
use nalgebra::DMatrix;

use crate::tf::{Domain, Tf};
use crate::zoh::Zoh;

/// A SISO state-space model x' = A x + B u (s), x(k+1) = A x + B u (z) or δx = A x + B u (δ),
/// y = C x + D u.
#[derive(Clone, Debug, PartialEq)]
pub struct StateSpace {
    /// n × n.
    pub a: DMatrix<f64>,
    /// n × 1.
    pub b: DMatrix<f64>,
    /// 1 × n.
    pub c: DMatrix<f64>,
    /// Feed-through.
    pub d: f64,
    /// The operator the model is written in.
    pub domain: Domain,
}

/// The two ZOH forms of one continuous model.
#[derive(Clone, Debug, PartialEq)]
pub struct ZohPair {
    /// z form (Φ, Γ, C, D).
    pub z: StateSpace,
    /// δ form (A_δ, B_δ, C, D).
    pub delta: StateSpace,
    /// The underlying discretisation (Ω and friends).
    pub zoh: Zoh,
}

impl StateSpace {
    /// Checks dimensions and finiteness.
    pub fn new(
        a: DMatrix<f64>,
        b: DMatrix<f64>,
        c: DMatrix<f64>,
        d: f64,
        domain: Domain,
    ) -> Result<Self, FdiError> {
        let n = a.nrows();
        if a.ncols() != n {
            return Err(FdiError::DimensionMismatch {
                what: "A (columns)",
                expected: n,
                found: a.ncols(),
            });
        }
        if b.nrows() != n || b.ncols() != 1 {
            return Err(FdiError::DimensionMismatch {
                what: "B (n × 1, rows)",
                expected: n,
                found: if b.ncols() != 1 { b.ncols() } else { b.nrows() },
            });
        }
        if c.ncols() != n || c.nrows() != 1 {
            return Err(FdiError::DimensionMismatch {
                what: "C (1 × n, columns)",
                expected: n,
                found: if c.nrows() != 1 { c.nrows() } else { c.ncols() },
            });
        }
        if a.iter()
            .chain(b.iter())
            .chain(c.iter())
            .any(|x| !x.is_finite())
            || !d.is_finite()
        {
            return Err(FdiError::NonFinite {
                what: "state-space matrix entry",
                step: 0,
            });
        }
        Ok(StateSpace { a, b, c, d, domain })
    }

    /// Number of states.
    pub fn order(&self) -> usize {
        self.a.nrows()
    }

    /// Controllable canonical realisation of `tf` (same domain).
    pub fn from_tf(tf: &Tf<f64>) -> Result<Self, FdiError> {
        let n = tf.order();
        let a_c = tf.den();
        let b_c = tf.num();
        let d = b_c[0];
        let mut a = DMatrix::zeros(n, n);
        for j in 0..n {
            a[(0, j)] = -a_c[j + 1];
        }
        for i in 1..n {
            a[(i, i - 1)] = 1.0;
        }
        let mut b = DMatrix::zeros(n, 1);
        if n > 0 {
            b[(0, 0)] = 1.0;
        }
        let c = DMatrix::from_fn(1, n, |_, j| b_c[j + 1] - a_c[j + 1] * d);
        StateSpace::new(a, b, c, d, tf.domain())
    }

    /// The transfer function (same domain), conventions of [`crate::tf`].
    ///
    /// Denominator: [`charpoly`] of A. Numerator: D·den + C adj(xI − A) B from the
    /// controller-Hessenberg form (module docs), never from Markov parameters or a difference of
    /// two characteristic polynomials.
    pub fn to_tf(&self) -> Result<Tf<f64>, FdiError> {
        let den = charpoly(&self.a)?;
        let num = numerator(&self.a, &self.b, &self.c, self.d, &den)?;
        Tf::new(&num, &den, self.domain)
    }

    /// ZOH discretisation of a continuous (s) model with period `dt`: z form (Φ, Γ) and δ form
    /// (A_δ = AΩ, B_δ = ΩB), C and D unchanged. Errors: not an s model, `dt` not finite and positive,
    /// Ω failing.
    pub fn zoh(&self, dt: f64) -> Result<ZohPair, FdiError> {
        if self.domain != Domain::S {
            return Err(FdiError::Unsupported {
                what: "ZOH discretisation",
                reason: format!("needs an s model, this one is in {}", self.domain.name()),
            });
        }
        let zoh = Zoh::new(&self.a, &self.b, dt)?;
        let z = StateSpace {
            a: zoh.phi.clone(),
            b: zoh.gamma.clone(),
            c: self.c.clone(),
            d: self.d,
            domain: Domain::Z { dt },
        };
        let delta = StateSpace {
            a: zoh.a_delta.clone(),
            b: zoh.b_delta.clone(),
            c: self.c.clone(),
            d: self.d,
            domain: Domain::Delta { dt },
        };
        Ok(ZohPair { z, delta, zoh })
    }
}

/// D·den(x) + C adj(xI − A) B (descending, length n + 1) via the controller-Hessenberg form.
///
/// An orthogonal Householder reflection P₀ maps B to β·e₁; Householder reflections P₁ … P_{n−2}
/// acting on coordinates 2 … n (so they keep e₁) reduce P₀AP₀ to upper Hessenberg H; C̃ = C·P₀P₁⋯.
/// For upper Hessenberg H, cofactor expansion gives [adj(xI − H)]_{k,1} = (Π_{j<k} h_{j+1,j})·
/// det(xI − H_{k+1:n,k+1:n}), so
/// C adj(xI − A) B = β·Σ_k c̃_k·(Π_{j<k} h_{j+1,j})·p_{k+1:n}(x),
/// with p_{k+1:n} the characteristic polynomial of the trailing block (Hessenberg recurrence). Each
/// term is a product of entries of H and C̃ — no powers of A appear. The Markov-parameter formula
/// num = (G·den) truncated, used before, adds den_{k−j}·CA^jB, whose terms grow like |λ_max|^j and
/// cancel to the small numerator of a stiff system (1.8·10⁵ for a pole spread of 10⁶: five digits
/// of the δ constant coefficient); here the coefficient of a companion-like H has essentially one
/// term.
fn numerator(
    A: &DMatrix<f64>,
    B: &DMatrix<f64>,
    C: &DMatrix<f64>,
    d: f64,
    den: &[f64],
) -> Result<Vec<f64>, FdiError> {
    let n = A.nrows();
    let mut num: Vec<f64> = den.iter().map(|&a| d * a).collect();
    if n == 0 {
        return Ok(num);
    }
    let mut H = A.clone();
    let mut c: Vec<f64> = (0..n).map(|j| C[(0, j)]).collect();
    // P₀: B → β e₁.
    let b: Vec<f64> = (0..n).map(|i| B[(i, 0)]).collect();
    let beta = match householder(&b) {
        Some((v, beta)) => {
            reflect_both(&mut H, &mut c, &v, 0);
            beta
        }
        None => b[0],
    };
    if beta == 0.0 {
        return Ok(num);
    }
    // Hessenberg reduction with reflections on coordinates k+1 … n.
    for k in 0..n.saturating_sub(2) {
        let x: Vec<f64> = (k + 1..n).map(|i| H[(i, k)]).collect();
        if let Some((v, _)) = householder(&x) {
            reflect_both(&mut H, &mut c, &v, k + 1);
            for i in k + 2..n {
                H[(i, k)] = 0.0;
            }
        }
    }
    let mut prod = beta;
    for k in 0..n {
        if k > 0 {
            prod *= H[(k, k - 1)];
        }
        let coef = prod * c[k];
        if coef != 0.0 {
            let tail = hessenberg_charpoly(&H, k + 1);
            let off = (n + 1) - tail.len();
            for (t, &p) in tail.iter().enumerate() {
                num[off + t] += coef * p;
            }
        }
        if prod == 0.0 {
            break;
        }
    }
    if num.iter().any(|x| !x.is_finite()) {
        return Err(FdiError::NonFinite {
            what: "transfer-function numerator",
            step: 0,
        });
    }
    Ok(num)
}

/// Householder vector v (v[0] adjusted, no normalisation) with (I − 2vvᵀ/vᵀv)·x = β·e₁, or `None`
/// when x is already a multiple of e₁.
fn householder(x: &[f64]) -> Option<(Vec<f64>, f64)> {
    let tail = x[1..].iter().fold(0.0_f64, |m, t| m.max(t.abs()));
    if tail == 0.0 {
        return None;
    }
    let scale = x.iter().fold(0.0_f64, |m, t| m.max(t.abs()));
    let norm = scale * libm::sqrt(x.iter().map(|t| (t / scale) * (t / scale)).sum::<f64>());
    let beta = if x[0] >= 0.0 { -norm } else { norm };
    let mut v = x.to_vec();
    v[0] -= beta; // no cancellation: sign(β) = −sign(x₀)
    Some((v, beta))
}

/// H ← P H P and c ← c P for P = I − 2vvᵀ/vᵀv acting on coordinates `off` … `off + v.len() − 1`.
fn reflect_both(H: &mut DMatrix<f64>, c: &mut [f64], v: &[f64], off: usize) {
    let n = H.nrows();
    let vv: f64 = v.iter().map(|t| t * t).sum();
    let tau = 2.0 / vv;
    // rows: H ← P H
    for j in 0..n {
        let s: f64 = v
            .iter()
            .enumerate()
            .map(|(i, vi)| vi * H[(off + i, j)])
            .sum();
        let f = tau * s;
        for (i, vi) in v.iter().enumerate() {
            H[(off + i, j)] -= f * vi;
        }
    }
    // columns: H ← H P
    for i in 0..n {
        let s: f64 = v
            .iter()
            .enumerate()
            .map(|(j, vj)| vj * H[(i, off + j)])
            .sum();
        let f = tau * s;
        for (j, vj) in v.iter().enumerate() {
            H[(i, off + j)] -= f * vj;
        }
    }
    let s: f64 = v.iter().enumerate().map(|(j, vj)| vj * c[off + j]).sum();
    let f = tau * s;
    for (j, vj) in v.iter().enumerate() {
        c[off + j] -= f * vj;
    }
}

/// det(xI − H_{s:n,s:n}) of the trailing block of an upper Hessenberg H (descending, monic, length
/// n − s + 1), by the recurrence of [`charpoly`].
fn hessenberg_charpoly(H: &DMatrix<f64>, start: usize) -> Vec<f64> {
    let n = H.nrows();
    let m = n - start;
    let h = |i: usize, j: usize| H[(start + i, start + j)];
    let mut p: Vec<Vec<f64>> = Vec::with_capacity(m + 1);
    p.push(vec![1.0]);
    for k in 1..=m {
        let kk = k - 1;
        let prev = &p[k - 1];
        let mut cur = vec![0.0; k + 1];
        for (i, &c) in prev.iter().enumerate() {
            cur[i] += c;
            cur[i + 1] -= h(kk, kk) * c;
        }
        let mut prod = 1.0;
        for i in (1..k).rev() {
            prod *= h(i, i - 1);
            let coef = h(i - 1, kk) * prod;
            if coef != 0.0 {
                let q = &p[i - 1];
                let off = (k + 1) - q.len();
                for (t, &c) in q.iter().enumerate() {
                    cur[off + t] -= coef * c;
                }
            }
        }
        p.push(cur);
    }
    p.pop().unwrap_or_else(|| vec![1.0])
}

/// det(xI − A) in descending powers (monic, length n + 1), by orthogonal reduction to upper
/// Hessenberg form H and the recurrence
/// p_k(x) = (x − h_kk)·p_{k−1}(x) − Σ_{i<k} h_ik·(Π_{j=i+1..k} h_{j,j−1})·p_{i−1}(x).
pub fn charpoly(A: &DMatrix<f64>) -> Result<Vec<f64>, FdiError> {
    let n = A.nrows();
    if A.ncols() != n {
        return Err(FdiError::DimensionMismatch {
            what: "charpoly matrix (columns)",
            expected: n,
            found: A.ncols(),
        });
    }
    if A.iter().any(|x| !x.is_finite()) {
        return Err(FdiError::NonFinite {
            what: "charpoly matrix entry",
            step: 0,
        });
    }
    if n == 0 {
        return Ok(vec![1.0]);
    }
    let H = if n > 2 {
        nalgebra::Hessenberg::new(A.clone()).unpack_h()
    } else {
        A.clone()
    };
    // p[k] holds p_k ascending? Keep descending vectors of length k + 1.
    let mut p: Vec<Vec<f64>> = Vec::with_capacity(n + 1);
    p.push(vec![1.0]);
    for k in 1..=n {
        let kk = k - 1; // 0-based index of h_kk
        // (x − h_kk) p_{k−1}
        let prev = &p[k - 1];
        let mut cur = vec![0.0; k + 1];
        for (i, &c) in prev.iter().enumerate() {
            cur[i] += c;
            cur[i + 1] -= H[(kk, kk)] * c;
        }
        // − Σ_{i<k} h_ik (Π_{j=i+1..k} h_{j,j−1}) p_{i−1}   (1-based i)
        let mut prod = 1.0;
        for i in (1..k).rev() {
            prod *= H[(i, i - 1)]; // h_{i+1,i} in 1-based = H[(i, i-1)] 0-based
            let coef = H[(i - 1, kk)] * prod;
            if coef != 0.0 {
                let q = &p[i - 1];
                let off = (k + 1) - q.len();
                for (t, &c) in q.iter().enumerate() {
                    cur[off + t] -= coef * c;
                }
            }
        }
        p.push(cur);
    }
    Ok(p.pop().unwrap_or_else(|| vec![1.0]))
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::dmatrix;

    #[test]
    fn charpoly_by_hand() {
        // [[2, 1], [1, 3]]: x² − 5x + 5
        let p = charpoly(&dmatrix![2.0, 1.0; 1.0, 3.0]).unwrap();
        assert_eq!(p, vec![1.0, -5.0, 5.0]);
        // diag(1, 2, 3) rotated is still (x−1)(x−2)(x−3) = x³ − 6x² + 11x − 6
        let q = dmatrix![1.0, 2.0, 0.5; 0.0, 2.0, 4.0; 3.0, 0.0, 3.0];
        // det(xI − q) by hand: trace 6, sum of principal 2×2 minors 2 + (3 − 1.5) + 6 = 9.5,
        // det = 1(6 − 0) − 2(0 − 12) + 0.5(0 − 6) = 27
        let p = charpoly(&q).unwrap();
        for (a, b) in p.iter().zip([1.0, -6.0, 9.5, -27.0]) {
            assert!((a - b).abs() < 1e-13, "{p:?}");
        }
    }

    #[test]
    fn zoh_of_integrator_by_hand() {
        // 1/s: z form dt/(z − 1), δ form 1/δ.
        let h = Tf::<f64>::new(&[1.0], &[1.0, 0.0], Domain::S).unwrap();
        let pair = StateSpace::from_tf(&h).unwrap().zoh(0.25).unwrap();
        let z = pair.z.to_tf().unwrap();
        assert_eq!(z.den(), &[1.0, -1.0]);
        assert_eq!(z.num(), &[0.0, 0.25]);
        let d = pair.delta.to_tf().unwrap();
        assert_eq!(d.den(), &[1.0, 0.0]);
        assert_eq!(d.num(), &[0.0, 1.0]);
    }

    #[test]
    fn rejects_bad_shapes() {
        let r = StateSpace::new(
            dmatrix![1.0],
            dmatrix![1.0; 2.0],
            dmatrix![1.0],
            0.0,
            Domain::S,
        );
        assert!(matches!(r, Err(FdiError::DimensionMismatch { .. })));
        let r = StateSpace::new(
            dmatrix![f64::NAN],
            dmatrix![1.0],
            dmatrix![1.0],
            0.0,
            Domain::S,
        );
        assert!(matches!(r, Err(FdiError::NonFinite { .. })));
    }
}
