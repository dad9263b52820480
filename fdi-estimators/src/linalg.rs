//! Small dense kernels on column-major slices (`n × n`, element (i, j) at `j·n + i`).
//!
//! They work on the contiguous storage of `PMat<T, Np>` for both `Const` and `Dyn` sizes, allocate
//! nothing, and are the only place the hot loops are written.

use fdi_traits::Real;

/// True when every element is finite ([`fdi_traits::arith::finite_mask_of`] as a `bool`).
#[inline]
pub(crate) fn all_finite<T: Real>(xs: &[T]) -> bool {
    fdi_traits::arith::finite_mask_of(xs) != 0
}

/// Copies the upper triangle onto the lower one, making the matrix exactly symmetric.
#[inline]
pub(crate) fn symmetrise_from_upper<T: Real>(a: &mut [T], n: usize) {
    debug_assert_eq!(a.len(), n * n);
    for j in 0..n {
        for i in (j + 1)..n {
            a[j * n + i] = a[i * n + j];
        }
    }
}

/// Replaces the matrix by its symmetric part (A + Aᵀ)/2 (used to test the naive form's P).
pub(crate) fn symmetric_part<T: Real>(a: &mut [T], n: usize) {
    let half = T::lit(0.5);
    for j in 0..n {
        for i in (j + 1)..n {
            let v = (a[j * n + i] + a[i * n + j]) * half;
            a[j * n + i] = v;
            a[i * n + j] = v;
        }
    }
}

/// max |A_ij − A_ji| / max |A_ij| in f64 (0 for the zero matrix).
pub(crate) fn relative_asymmetry<T: Real>(a: &[T], n: usize) -> f64 {
    let mut amax = 0.0f64;
    let mut dmax = 0.0f64;
    for j in 0..n {
        for i in 0..n {
            let x = a[j * n + i].to_f64();
            amax = amax.max(x.abs());
            if i > j {
                dmax = dmax.max((x - a[i * n + j].to_f64()).abs());
            }
        }
    }
    if amax > 0.0 { dmax / amax } else { 0.0 }
}

/// In-place Cholesky `A = L·Lᵀ` reading the lower triangle. On failure returns the first
/// non-positive (or NaN) pivot. Used as a positive-definiteness test.
pub(crate) fn cholesky_in_place<T: Real>(a: &mut [T], n: usize) -> Result<(), T> {
    debug_assert_eq!(a.len(), n * n);
    for j in 0..n {
        let mut d = a[j * n + j];
        for k in 0..j {
            let l = a[k * n + j];
            d -= l * l;
        }
        if !(d > T::zero() && d.is_finite()) {
            return Err(d);
        }
        let ljj = d.sqrt();
        a[j * n + j] = ljj;
        for i in (j + 1)..n {
            let mut s = a[j * n + i];
            for k in 0..j {
                s -= a[k * n + i] * a[k * n + j];
            }
            a[j * n + i] = s / ljj;
        }
    }
    Ok(())
}

/// Trace of an `n × n` matrix.
#[inline]
pub(crate) fn trace<T: Real>(a: &[T], n: usize) -> T {
    let mut t = T::zero();
    for i in 0..n {
        t += a[i * n + i];
    }
    t
}

/// The smallest diagonal element (first NaN wins, so NaN is reported).
#[inline]
pub(crate) fn min_diag<T: Real>(a: &[T], n: usize) -> T {
    let mut m = a[0];
    for i in 1..n {
        let d = a[i * n + i];
        if !(d >= m) {
            m = d;
        }
    }
    m
}

/// True when the matrix is finite and every diagonal element is > 0: cheap necessary conditions
/// ("certificates") for positive definiteness.
#[inline]
pub(crate) fn finite_with_positive_diag<T: Real>(a: &[T], n: usize) -> bool {
    all_finite(a) && positive_diag(a, n)
}

/// True when every diagonal element is > 0 (false for NaN; finiteness is the caller's test).
#[inline]
pub(crate) fn positive_diag<T: Real>(a: &[T], n: usize) -> bool {
    let mut ok = true;
    for i in 0..n {
        ok &= a[i * n + i] > T::zero();
    }
    ok
}

/// Cyclic Jacobi eigendecomposition of the symmetric matrix `a` (destroyed: its diagonal holds the
/// eigenvalues on return), accumulating the eigenvectors in `v` (columns). Returns the number of
/// sweeps, or `None` if `max_sweeps` did not reduce the off-diagonal norm to `eps·‖A‖`.
///
/// Golub & Van Loan, *Matrix Computations*, 4th ed., Algorithm 8.5.3 (cyclic Jacobi) with the
/// symmetric Schur 2×2 rotation of Algorithm 8.5.1.
pub(crate) fn jacobi_eigen<T: Real>(
    a: &mut [T],
    v: &mut [T],
    n: usize,
    max_sweeps: usize,
) -> Option<usize> {
    for j in 0..n {
        for i in 0..n {
            v[j * n + i] = if i == j { T::one() } else { T::zero() };
        }
    }
    let frob = {
        let mut s = T::zero();
        for &x in a.iter() {
            s += x * x;
        }
        s.sqrt()
    };
    let tol = T::eps() * frob;
    for sweep in 0..max_sweeps {
        let mut off = T::zero();
        for j in 0..n {
            for i in 0..j {
                off += a[j * n + i] * a[j * n + i];
            }
        }
        if off.sqrt() <= tol {
            return Some(sweep);
        }
        for p in 0..n {
            for q in (p + 1)..n {
                let apq = a[q * n + p];
                if apq == T::zero() {
                    continue;
                }
                let app = a[p * n + p];
                let aqq = a[q * n + q];
                let tau = (aqq - app) / (T::lit(2.0) * apq);
                let t = if tau >= T::zero() {
                    T::one() / (tau + (T::one() + tau * tau).sqrt())
                } else {
                    -T::one() / (-tau + (T::one() + tau * tau).sqrt())
                };
                let c = T::one() / (T::one() + t * t).sqrt();
                let s = t * c;
                // A ← Jᵀ A J on rows/columns p and q.
                for k in 0..n {
                    let akp = a[p * n + k];
                    let akq = a[q * n + k];
                    a[p * n + k] = c * akp - s * akq;
                    a[q * n + k] = s * akp + c * akq;
                }
                for k in 0..n {
                    let apk = a[k * n + p];
                    let aqk = a[k * n + q];
                    a[k * n + p] = c * apk - s * aqk;
                    a[k * n + q] = s * apk + c * aqk;
                }
                for k in 0..n {
                    let vkp = v[p * n + k];
                    let vkq = v[q * n + k];
                    v[p * n + k] = c * vkp - s * vkq;
                    v[q * n + k] = s * vkp + c * vkq;
                }
            }
        }
    }
    None
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn finite_check_catches_nan_and_inf() {
        assert!(all_finite(&[1.0f64, -2.0, 0.0, -0.0]));
        assert!(!all_finite(&[1.0f64, f64::NAN]));
        assert!(!all_finite(&[f64::INFINITY, 1.0]));
        assert!(!all_finite(&[1.0f32, f32::NEG_INFINITY]));
    }

    #[test]
    fn cholesky_accepts_pd_and_rejects_indefinite() {
        // [[4, 2], [2, 3]]: L = [[2, 0], [1, √2]] by hand.
        let mut a = [4.0f64, 2.0, 2.0, 3.0];
        cholesky_in_place(&mut a, 2).unwrap();
        assert_eq!(a[0], 2.0);
        assert_eq!(a[1], 1.0);
        assert!((a[3] - 2f64.sqrt()).abs() < 1e-15);
        // [[1, 2], [2, 1]] has eigenvalues 3 and −1: second pivot 1 − 4 = −3.
        let mut b = [1.0f64, 2.0, 2.0, 1.0];
        assert_eq!(cholesky_in_place(&mut b, 2), Err(-3.0));
    }

    #[test]
    fn jacobi_finds_hand_eigenvalues() {
        // [[2, 1], [1, 2]] has eigenvalues 1 and 3.
        let mut a = [2.0f64, 1.0, 1.0, 2.0];
        let mut v = [0.0f64; 4];
        jacobi_eigen(&mut a, &mut v, 2, 30).unwrap();
        let mut ev = [a[0], a[3]];
        ev.sort_by(|x, y| x.partial_cmp(y).unwrap());
        assert!((ev[0] - 1.0).abs() < 1e-14 && (ev[1] - 3.0).abs() < 1e-14);
        // Eigenvectors are orthonormal.
        let dot = v[0] * v[2] + v[1] * v[3];
        assert!(dot.abs() < 1e-14);
    }

    #[test]
    fn mirror_and_asymmetry() {
        let mut a = [1.0f64, 9.0, 2.0, 3.0]; // (1,0) = 9 is stale, upper (0,1) = 2
        assert!((relative_asymmetry(&a, 2) - 7.0 / 9.0).abs() < 1e-15);
        symmetrise_from_upper(&mut a, 2);
        assert_eq!(a, [1.0, 2.0, 2.0, 3.0]);
        assert_eq!(relative_asymmetry(&a, 2), 0.0);
    }
}
