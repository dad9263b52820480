//! Double-double arithmetic (a value is hi + lo with |lo| ≤ ulp(hi)/2, about 106 bits), just enough
//! for the ZOH matrices Ω, A_δ = AΩ, B_δ = ΩB ([`crate::zoh`]).
//!
//! Error-free transformations: `two_sum` (Knuth), `two_prod` with a fused multiply-add
//! (`libm::fma`, correctly rounded also without `std`). The operations below are the standard
//! "sloppy" double-double ones (Dekker 1971; Hida, Li & Bailey 2001): relative error a few 2⁻¹⁰⁶
//! per operation, which is all that is needed here — their purpose is that a scaling-and-squaring
//! computation of Ω, whose normwise rounding errors in f64 reach the small entries that carry the
//! numerator of a stiff system, becomes correct to the last f64 bit after rounding.

/// hi + lo.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub(crate) struct Dd {
    pub hi: f64,
    pub lo: f64,
}

#[inline]
fn two_sum(a: f64, b: f64) -> (f64, f64) {
    let s = a + b;
    let bb = s - a;
    (s, (a - (s - bb)) + (b - bb))
}

#[inline]
fn quick_two_sum(a: f64, b: f64) -> (f64, f64) {
    let s = a + b;
    (s, b - (s - a))
}

#[inline]
fn two_prod(a: f64, b: f64) -> (f64, f64) {
    let p = a * b;
    (p, libm::fma(a, b, -p))
}

impl Dd {
    pub const ZERO: Dd = Dd { hi: 0.0, lo: 0.0 };
    pub const ONE: Dd = Dd { hi: 1.0, lo: 0.0 };

    #[inline]
    pub fn from_f64(x: f64) -> Dd {
        Dd { hi: x, lo: 0.0 }
    }

    /// The nearest f64 (hi is already the rounded sum for a normalised pair).
    #[inline]
    pub fn to_f64(self) -> f64 {
        self.hi + self.lo
    }

    #[inline]
    pub fn add(self, o: Dd) -> Dd {
        let (s, e) = two_sum(self.hi, o.hi);
        let (t, f) = two_sum(self.lo, o.lo);
        let (s, e) = quick_two_sum(s, e + t);
        let (hi, lo) = quick_two_sum(s, e + f);
        Dd { hi, lo }
    }

    #[inline]
    pub fn mul(self, o: Dd) -> Dd {
        let (p, e) = two_prod(self.hi, o.hi);
        let (hi, lo) = quick_two_sum(p, e + (self.hi * o.lo + self.lo * o.hi));
        Dd { hi, lo }
    }

    #[inline]
    pub fn mul_f64(self, b: f64) -> Dd {
        let (p, e) = two_prod(self.hi, b);
        let (hi, lo) = quick_two_sum(p, e + self.lo * b);
        Dd { hi, lo }
    }

    /// Multiplication by a power of two (exact, barring over- and underflow).
    #[inline]
    pub fn scale_pow2(self, s: f64) -> Dd {
        Dd {
            hi: self.hi * s,
            lo: self.lo * s,
        }
    }

    #[inline]
    pub fn div_f64(self, b: f64) -> Dd {
        let q1 = self.hi / b;
        let (p, e) = two_prod(q1, b);
        let r = self.add(Dd { hi: -p, lo: -e });
        let q2 = r.hi / b;
        let (hi, lo) = quick_two_sum(q1, q2);
        Dd { hi, lo }
    }

    #[inline]
    pub fn abs_hi(self) -> f64 {
        self.hi.abs()
    }
}

/// A dense row-major matrix of [`Dd`].
#[derive(Clone, Debug, PartialEq)]
pub(crate) struct DdMat {
    pub rows: usize,
    pub cols: usize,
    pub v: alloc::vec::Vec<Dd>,
}

impl DdMat {
    pub fn zeros(rows: usize, cols: usize) -> DdMat {
        DdMat {
            rows,
            cols,
            v: alloc::vec![Dd::ZERO; rows * cols],
        }
    }

    pub fn identity(n: usize) -> DdMat {
        let mut m = DdMat::zeros(n, n);
        for i in 0..n {
            m.v[i * n + i] = Dd::ONE;
        }
        m
    }

    pub fn from_f64(a: &nalgebra::DMatrix<f64>) -> DdMat {
        let mut m = DdMat::zeros(a.nrows(), a.ncols());
        for i in 0..a.nrows() {
            for j in 0..a.ncols() {
                m.v[i * a.ncols() + j] = Dd::from_f64(a[(i, j)]);
            }
        }
        m
    }

    #[inline]
    pub fn get(&self, i: usize, j: usize) -> Dd {
        self.v[i * self.cols + j]
    }

    #[inline]
    pub fn set(&mut self, i: usize, j: usize, x: Dd) {
        self.v[i * self.cols + j] = x;
    }

    pub fn mul(&self, o: &DdMat) -> DdMat {
        debug_assert_eq!(self.cols, o.rows);
        let mut m = DdMat::zeros(self.rows, o.cols);
        for i in 0..self.rows {
            for j in 0..o.cols {
                let mut acc = Dd::ZERO;
                for k in 0..self.cols {
                    acc = acc.add(self.get(i, k).mul(o.get(k, j)));
                }
                m.set(i, j, acc);
            }
        }
        m
    }

    pub fn add(&self, o: &DdMat) -> DdMat {
        DdMat {
            rows: self.rows,
            cols: self.cols,
            v: self.v.iter().zip(&o.v).map(|(a, b)| a.add(*b)).collect(),
        }
    }

    pub fn map(&self, f: impl Fn(Dd) -> Dd) -> DdMat {
        DdMat {
            rows: self.rows,
            cols: self.cols,
            v: self.v.iter().map(|&x| f(x)).collect(),
        }
    }

    /// max |entry| (of the high parts).
    pub fn amax(&self) -> f64 {
        self.v.iter().fold(0.0, |m, x| f64::max(m, x.abs_hi()))
    }

    pub fn to_f64(&self) -> nalgebra::DMatrix<f64> {
        nalgebra::DMatrix::from_fn(self.rows, self.cols, |i, j| self.get(i, j).to_f64())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn carries_the_low_part() {
        // (1 + 2⁻⁶⁰)·3 = 3 + 3·2⁻⁶⁰: invisible in f64, kept in the low part.
        let x = Dd::ONE.add(Dd::from_f64(2f64.powi(-60)));
        assert_eq!(x.hi, 1.0);
        assert_eq!(x.lo, 2f64.powi(-60));
        let y = x.mul_f64(3.0);
        assert_eq!((y.hi, y.lo), (3.0, 3.0 * 2f64.powi(-60)));
        // 1/3 in double-double: 3·(1/3) − 1 is ~1e-32, not ~1e-16.
        let t = Dd::ONE.div_f64(3.0);
        let r = t.mul_f64(3.0).add(Dd::from_f64(-1.0));
        assert!(r.to_f64().abs() < 1e-31, "{r:?}");
        let p = t.mul(Dd::from_f64(3.0)).add(Dd::from_f64(-1.0));
        assert!(p.to_f64().abs() < 1e-31, "{p:?}");
    }
}
