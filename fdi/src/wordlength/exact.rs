//! Rounding-only pole errors for the word-length study ((a) of the module docs).
//!
//! The question (a) asks is how far the continuous poles move when the exact coefficients of a
//! realisation are rounded to a scalar — not how well fdi's own f64 arithmetic discretises and
//! finds roots. Everything but the rounding itself is therefore done in double-double arithmetic
//! ([`twofloat`], about 106 bits, relative error ≲ 1e-31 per operation), so the reported error
//! is that of the rounding to within a relative 1e-6 even for f64:
//!
//! 1. the exact poles p_i: the roots of the continuous model as given (its f64 coefficients, or
//!    the f64 entries of its physical A), polished by Newton in double-double from f64 starts;
//! 2. the exact coefficients: Π(x − r_i) with r_i = e^{p_i T} (z), (e^{p_i T} − 1)/T (δ), or
//!    Φ = e^{AT} by Taylor series with scaling and squaring (shift), all in double-double;
//! 3. rounded to the scalar (to nearest: the high word is the f64 nearest the double-double
//!    value; f32 then rounds that f64 once more, which differs from a direct rounding only on
//!    exact ties of the dropped 29 bits);
//! 4. the roots of the rounded coefficients: f64 starts polished by Newton in double-double;
//! 5. the pole error ln(r̂/r)/T = log1p((r̂ − r)/r)/T from the double-double difference r̂ − r,
//!    relative to |p_i|.
//!
//! Newton stops when the step stops shrinking (the attainable accuracy, about the root's
//! condition number × 1e-32) or after [`MAX_NEWTON`] steps; a root whose last step is not below
//! 1e-6 of the distance it measures is a typed error, never a silently poor number.

use nalgebra::{Complex, DMatrix};
use twofloat::TwoFloat;

use fdi_delta::poly::Poly;
use fdi_traits::{FdiError, Real};

/// Double-double real.
type D = TwoFloat;
/// Double-double complex.
type C = Complex<D>;

/// Newton steps per root at most.
pub const MAX_NEWTON: usize = 100;
/// Taylor terms at most (expm1, expm).
const MAX_TAYLOR: usize = 200;

fn d(x: f64) -> D {
    D::from(x)
}

fn c(z: Complex<f64>) -> C {
    C::new(d(z.re), d(z.im))
}

fn to_c64(z: C) -> Complex<f64> {
    Complex::new(z.re.hi() + z.re.lo(), z.im.hi() + z.im.lo())
}

fn abs(z: C) -> f64 {
    let z = to_c64(z);
    z.re.hypot(z.im)
}

/// z / x for an f64 x. Every division in this module is by an f64 (Joldes et al. 2017, Algorithm
/// 15, exact to double-double precision): twofloat 0.8.4's `TwoFloat / TwoFloat` forms
/// 1 − b·(1/b) without a fused multiply-add, so its quotient is only f64-accurate. (Newton's
/// complex step p/p' and the final relative difference use it; neither needs more than f64.)
fn div(z: C, x: f64) -> C {
    C::new(z.re / x, z.im / x)
}

fn failure(reason: String) -> FdiError {
    FdiError::numerical("wordlength::exact", reason)
}

/// p(x) and p'(x) by Horner, coefficients descending.
fn horner(coeffs: &[D], x: C) -> (C, C) {
    let zero = C::new(d(0.0), d(0.0));
    let mut p = zero;
    let mut dp = zero;
    for &a in coeffs {
        dp = dp * x + p;
        p = p * x + C::new(a, d(0.0));
    }
    (p, dp)
}

/// The root of `coeffs` (descending, double-double) that Newton reaches from `start`.
fn polish(coeffs: &[D], start: Complex<f64>) -> Result<(C, f64), FdiError> {
    let mut x = c(start);
    let mut last = f64::INFINITY;
    for _ in 0..MAX_NEWTON {
        let (p, dp) = horner(coeffs, x);
        if abs(p) == 0.0 {
            // An exact root (fixed-point coefficients can make a multiple root exact, e.g. z = 1).
            return Ok((x, 0.0));
        }
        if abs(dp) == 0.0 {
            return Err(failure(format!("p'(x) = 0 at {start} (a multiple root)")));
        }
        let step = p / dp;
        let s = abs(step);
        if !s.is_finite() {
            return Err(failure(format!("Newton diverged from {start}")));
        }
        if s >= last {
            // No longer shrinking: the attainable accuracy; `last` bounds the error.
            return Ok((x, last));
        }
        x -= step;
        last = s;
        if s <= 1e-33 * abs(x) {
            return Ok((x, s));
        }
    }
    Err(failure(format!(
        "Newton from {start} did not settle in {MAX_NEWTON} steps (last step {last:e})"
    )))
}

/// The roots of `coeffs` (descending, double-double): f64 starts from the rounded coefficients,
/// each polished in double-double; with each root the size of its last Newton step.
///
/// Newton from each start can land twice on one root when the roots are closer than the f64
/// starts are accurate (clusters near a multiple root, as coarse fixed-point rounding of a z
/// polynomial produces); then, or if a polish fails, the roots are found together by
/// Aberth–Ehrlich iteration ([`aberth`]), which keeps them apart.
fn roots(coeffs: &[D]) -> Result<Vec<(C, f64)>, FdiError> {
    let starts = match Poly::new(coeffs.iter().map(|a| a.hi()).collect()).roots() {
        Ok(s) => s,
        // The f64 QR iteration can fail on an exactly defective companion matrix (a multiple
        // root on the grid, e.g. (z − 1)³ from coarse rounding): start Aberth from a circle of
        // the Cauchy radius instead.
        Err(_) => return aberth(coeffs, &circle_starts(coeffs)),
    };
    let polished: Result<Vec<(C, f64)>, FdiError> =
        starts.iter().map(|&s| polish(coeffs, s)).collect();
    if let Ok(r) = &polished {
        let distinct = r.iter().enumerate().all(|(i, (x, ex))| {
            r[i + 1..]
                .iter()
                .all(|(y, ey)| abs(*x - *y) > 1e3 * (ex + ey) && abs(*x - *y) > 0.0)
        });
        if distinct {
            return polished;
        }
    }
    aberth(coeffs, &starts)
}

/// n starts on the circle of the Cauchy bound of the roots of `coeffs` (descending, monic or not).
fn circle_starts(coeffs: &[D]) -> Vec<Complex<f64>> {
    let lead = coeffs.first().map_or(1.0, |a| a.hi());
    let radius = 1.0
        + coeffs[1..]
            .iter()
            .map(|a| (a.hi() / lead).abs())
            .fold(0.0, f64::max);
    let n = coeffs.len().saturating_sub(1);
    (0..n)
        .map(|k| Complex::from_polar(radius, 0.3 + core::f64::consts::TAU * k as f64 / n as f64))
        .collect()
}

/// Aberth–Ehrlich iterations at most.
pub const MAX_ABERTH: usize = 500;

/// All roots of `coeffs` (descending, double-double) at once by Aberth–Ehrlich iteration from
/// (slightly separated) f64 starts, each with the size of its last correction: the correction
/// w_i = p(z_i)/(p'(z_i) − p(z_i)·Σ_{j≠i} 1/(z_i − z_j)) repels the approximations from each other,
/// so a cluster resolves into distinct roots. Stops when every correction is below 1e-30 of its
/// root or after [`MAX_ABERTH`] sweeps (multiple roots converge only linearly); the accuracy check
/// of the caller ([`worst`]) decides whether the last corrections are small enough.
fn aberth(coeffs: &[D], starts: &[Complex<f64>]) -> Result<Vec<(C, f64)>, FdiError> {
    let n = starts.len();
    let scale = 1.0 + starts.iter().map(|s| s.norm()).fold(0.0, f64::max);
    let mut z: Vec<C> = starts
        .iter()
        .enumerate()
        .map(|(k, s)| {
            // Equal starts would never separate: offset each by 1e-7·scale in its own direction.
            let ang = 0.4 + core::f64::consts::TAU * k as f64 / n.max(1) as f64;
            c(*s + Complex::from_polar(1e-7 * scale, ang))
        })
        .collect();
    let mut last = vec![f64::INFINITY; n];
    let one = C::new(d(1.0), d(0.0));
    for _ in 0..MAX_ABERTH {
        for i in 0..n {
            let (p, dp) = horner(coeffs, z[i]);
            if abs(p) == 0.0 {
                last[i] = 0.0;
                continue;
            }
            let mut s = C::new(d(0.0), d(0.0));
            for j in 0..n {
                if j != i {
                    s += one / (z[i] - z[j]);
                }
            }
            let w = p / (dp - p * s);
            let size = abs(w);
            if !size.is_finite() {
                return Err(failure("Aberth iteration diverged".into()));
            }
            z[i] -= w;
            last[i] = size;
        }
        if (0..n).all(|i| last[i] <= 1e-30 * abs(z[i])) {
            break;
        }
    }
    Ok(z.into_iter().zip(last).collect())
}

/// e^x − 1 by its Taylor series (double-double complex; |x| up to a few).
fn expm1(x: C) -> Result<C, FdiError> {
    let mut term = x;
    let mut sum = x;
    for k in 2..MAX_TAYLOR {
        term = div(term * x, k as f64);
        sum += term;
        if abs(term) <= 1e-34 * abs(sum) {
            return Ok(sum);
        }
    }
    Err(failure(format!(
        "expm1 series of {} did not converge",
        to_c64(x)
    )))
}

/// Π (x − r_i), descending, real parts (the roots come in conjugate pairs).
fn expand(roots: &[C]) -> Result<Vec<D>, FdiError> {
    let zero = C::new(d(0.0), d(0.0));
    let mut p = vec![C::new(d(1.0), d(0.0))];
    for &r in roots {
        let mut q = vec![zero; p.len() + 1];
        for (k, &a) in p.iter().enumerate() {
            q[k] += a;
            q[k + 1] -= a * r;
        }
        p = q;
    }
    let scale = p.iter().map(|a| abs(*a)).fold(0.0, f64::max);
    if let Some(a) = p.iter().find(|a| to_c64(**a).im.abs() > 1e-28 * scale) {
        return Err(failure(format!(
            "the roots are not closed under conjugation (imaginary coefficient {})",
            to_c64(*a).im
        )));
    }
    Ok(p.into_iter().map(|a| a.re).collect())
}

/// Rounds a double-double to `U` (to nearest, through f64) and back, exactly.
fn round<U: Real>(x: D) -> D {
    d(U::lit(x.hi()).to_f64())
}

/// det(xI − M) of a double-double matrix (Faddeev–LeVerrier; n is 3 here), descending.
fn charpoly(m: &[Vec<D>]) -> Vec<D> {
    let n = m.len();
    let zero = d(0.0);
    let mut coeffs = vec![d(1.0)];
    let mut mk = vec![vec![zero; n]; n];
    for k in 1..=n {
        // M_k = M·M_{k−1} + c_{n−k+1} I, c_{n−k} = −tr(M·M_k)/k.
        let prev = *coeffs.last().unwrap_or(&d(1.0));
        let mut next = matmul(m, &mk);
        for i in 0..n {
            next[i][i] += prev;
        }
        mk = next;
        let am = matmul(m, &mk);
        let tr = (0..n).fold(zero, |acc, i| acc + am[i][i]);
        coeffs.push(-(tr / k as f64));
    }
    coeffs
}

fn matmul(a: &[Vec<D>], b: &[Vec<D>]) -> Vec<Vec<D>> {
    let n = a.len();
    (0..n)
        .map(|i| {
            (0..n)
                .map(|j| (0..n).fold(d(0.0), |acc, k| acc + a[i][k] * b[k][j]))
                .collect()
        })
        .collect()
}

/// e^{M} by Taylor series of M/2^s (‖M/2^s‖₁ ≤ 1/2) and s squarings, double-double.
fn expm(m: &[Vec<D>]) -> Result<Vec<Vec<D>>, FdiError> {
    let n = m.len();
    let norm = (0..n)
        .map(|j| (0..n).map(|i| m[i][j].hi().abs()).sum::<f64>())
        .fold(0.0, f64::max);
    let s = if norm > 0.5 {
        (norm / 0.5).log2().ceil() as i32
    } else {
        0
    };
    let scale = d(2f64.powi(-s));
    let x: Vec<Vec<D>> = m
        .iter()
        .map(|r| r.iter().map(|&v| v * scale).collect())
        .collect();
    let ident = |i: usize, j: usize| if i == j { d(1.0) } else { d(0.0) };
    let mut sum: Vec<Vec<D>> = (0..n)
        .map(|i| (0..n).map(|j| ident(i, j)).collect())
        .collect();
    let mut term = sum.clone();
    let mut converged = false;
    for k in 1..MAX_TAYLOR {
        term = matmul(&term, &x)
            .into_iter()
            .map(|r| r.into_iter().map(|v| v / k as f64).collect())
            .collect();
        let t = term
            .iter()
            .flatten()
            .map(|v| v.hi().abs())
            .fold(0.0, f64::max);
        for i in 0..n {
            for j in 0..n {
                sum[i][j] += term[i][j];
            }
        }
        if t <= 1e-34 {
            converged = true;
            break;
        }
    }
    if !converged {
        return Err(failure("expm Taylor series did not converge".into()));
    }
    for _ in 0..s {
        sum = matmul(&sum, &sum);
    }
    Ok(sum)
}

/// Pairs each exact root with the nearest unused rounded one and returns the worst relative pole
/// error, `pole_shift(exact, rounded, p)` giving p̂ − p for a pair.
fn worst(
    exact: &[(C, C)],
    rounded: &[(C, f64)],
    pole_shift: impl Fn(C, C) -> Complex<f64>,
) -> Result<f64, FdiError> {
    if exact.len() != rounded.len() {
        return Err(failure(format!(
            "{} rounded roots for {} poles",
            rounded.len(),
            exact.len()
        )));
    }
    let mut used = vec![false; rounded.len()];
    let mut out: f64 = 0.0;
    for &(r, p) in exact {
        let (j, _) = rounded
            .iter()
            .enumerate()
            .filter(|(j, _)| !used[*j])
            .map(|(j, (x, _))| (j, abs(*x - r)))
            .fold(
                (usize::MAX, f64::INFINITY),
                |b, x| if x.1 < b.1 { x } else { b },
            );
        if j == usize::MAX {
            return Err(failure("no rounded root left to pair".into()));
        }
        used[j] = true;
        let (x, last_step) = rounded[j];
        let distance = abs(x - r);
        if distance > 0.0 && last_step > 1e-6 * distance {
            return Err(failure(format!(
                "a root of the rounded coefficients is known to {last_step:e}, not well below its shift {distance:e}"
            )));
        }
        let dp = pole_shift(r, x);
        out = out.max(dp.re.hypot(dp.im) / abs(p));
    }
    Ok(out)
}

fn ln1p(w: Complex<f64>) -> Complex<f64> {
    let re = 0.5 * (2.0 * w.re + w.re * w.re + w.im * w.im).ln_1p();
    let im = w.im.atan2(1.0 + w.re);
    Complex::new(re, im)
}

/// The exact continuous poles of the monic-or-not s polynomial `den` (descending f64, exact as
/// given), in double-double.
fn exact_poles(den: &[f64]) -> Result<Vec<C>, FdiError> {
    let lead = den.first().copied().unwrap_or(0.0);
    if lead == 0.0 || den.iter().any(|x| !x.is_finite()) {
        return Err(failure(
            "the s denominator needs a finite, non-zero leading coefficient".into(),
        ));
    }
    let coeffs: Vec<D> = den.iter().map(|&a| d(a) / lead).collect();
    Ok(roots(&coeffs)?.into_iter().map(|(x, _)| x).collect())
}

/// Which polynomial realisation (a) rounds.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum PolyForm {
    /// The z polynomial, roots e^{pT}.
    Z,
    /// The δ polynomial, roots (e^{pT} − 1)/T.
    Delta,
}

/// Worst relative continuous-pole error after rounding the exact `form` polynomial of the
/// continuous denominator `den` (descending s, exact as given) at `dt` to `U`.
pub fn polynomial_pole_error<U: Real>(
    den: &[f64],
    dt: f64,
    form: PolyForm,
) -> Result<f64, FdiError> {
    polynomial_pole_error_by(den, dt, form, |c| {
        Ok(c.iter().map(|&x| round::<U>(x)).collect())
    })
}

/// The pole error of the `form` polynomial whose coefficients (descending, leading 1 included)
/// `round` rounds.
fn polynomial_pole_error_by(
    den: &[f64],
    dt: f64,
    form: PolyForm,
    mut round: impl FnMut(&[D]) -> Result<Vec<D>, FdiError>,
) -> Result<f64, FdiError> {
    let poles = exact_poles(den)?;
    let t = d(dt);
    let mut exact = Vec::with_capacity(poles.len());
    for &p in &poles {
        let e = expm1(p * t)?; // e^{pT} − 1
        let r = match form {
            PolyForm::Z => e + C::new(d(1.0), d(0.0)),
            PolyForm::Delta => div(e, dt),
        };
        exact.push((r, p));
    }
    let coeffs = round(&expand(&exact.iter().map(|&(r, _)| r).collect::<Vec<_>>())?)?;
    let rounded = roots(&coeffs)?;
    worst(&exact, &rounded, |r, x| {
        // r̂/r = 1 + (r̂ − r)/r for z; (1 + Tδ̂)/(1 + Tδ) = 1 + T(δ̂ − δ)/(1 + Tδ) for δ.
        let w = match form {
            PolyForm::Z => (x - r) / r,
            PolyForm::Delta => (x - r) * t / (C::new(d(1.0), d(0.0)) + r * t),
        };
        ln1p(to_c64(w)) / dt
    })
}

/// Worst relative error of the eigenvalues of A (exact as given) behind Φ = e^{AT} rounded entry
/// by entry to `U`, with the eigenvalues recovered from (Φ̂ − I)/T.
pub fn state_space_pole_error<U: Real>(a: &DMatrix<f64>, dt: f64) -> Result<f64, FdiError> {
    state_space_pole_error_by(a, dt, |phi| {
        Ok(phi.iter().map(|&x| round::<U>(x)).collect())
    })
}

/// The pole error of Φ = e^{AT} whose entries (row by row) `round` rounds.
fn state_space_pole_error_by(
    a: &DMatrix<f64>,
    dt: f64,
    mut round: impl FnMut(&[D]) -> Result<Vec<D>, FdiError>,
) -> Result<f64, FdiError> {
    let n = a.nrows();
    if a.ncols() != n || a.iter().any(|x| !x.is_finite()) {
        return Err(failure("A must be square and finite".into()));
    }
    let t = d(dt);
    let am: Vec<Vec<D>> = (0..n)
        .map(|i| (0..n).map(|j| d(a[(i, j)])).collect())
        .collect();
    let poles: Vec<C> = roots(&charpoly(&am))?.into_iter().map(|(x, _)| x).collect();
    let at: Vec<Vec<D>> = am
        .iter()
        .map(|r| r.iter().map(|&v| v * t).collect())
        .collect();
    let phi = expm(&at)?;
    let flat: Vec<D> = phi.iter().flatten().copied().collect();
    let phi_r = round(&flat)?;
    if phi_r.len() != n * n {
        return Err(failure("the rounding changed the size of Φ".into()));
    }
    let w: Vec<Vec<D>> = (0..n)
        .map(|i| {
            (0..n)
                .map(|j| {
                    let id = if i == j { d(1.0) } else { d(0.0) };
                    (phi_r[i * n + j] - id) / dt
                })
                .collect()
        })
        .collect();
    let rounded = roots(&charpoly(&w))?;
    let mut exact = Vec::with_capacity(n);
    for &p in &poles {
        exact.push((div(expm1(p * t)?, dt), p));
    }
    worst(&exact, &rounded, |r, x| {
        let w = (x - r) * t / (C::new(d(1.0), d(0.0)) + r * t);
        ln1p(to_c64(w)) / dt
    })
}

// ---------------------------------------------------------------------------------------------
// Fixed-point coefficients
// ---------------------------------------------------------------------------------------------

/// Where the binary point of fixed-point coefficients sits.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum BinaryPoint {
    /// One Q format for all the coefficients of a realisation: the fewest integer bits at which
    /// every rounded coefficient fits (the largest coefficient sets the range, the smallest loses
    /// relative accuracy).
    Shared,
    /// One binary point per coefficient: each stored with the fewest integer bits it needs (a
    /// block-floating or per-coefficient-shift implementation; a zero stays zero).
    PerCoefficient,
}

impl BinaryPoint {
    /// `shared` | `per_coefficient` (CSV column `binary_point`).
    pub const fn name(self) -> &'static str {
        match self {
            BinaryPoint::Shared => "shared",
            BinaryPoint::PerCoefficient => "per_coefficient",
        }
    }
}

/// A coefficient word: `w` bits two's complement (sign included), I integer bits and
/// F = w − 1 − I fraction bits, representing [−2^I, 2^I − 2^−F]; rounded to nearest (ties away
/// from zero), I chosen by `point`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct FixedFormat {
    /// Total word length, bits (2 ≤ w ≤ 64).
    pub w: u32,
    /// The binary point rule.
    pub point: BinaryPoint,
}

/// A fixed-point pole error and the integer bits each stored coefficient got.
#[derive(Clone, Debug, PartialEq)]
pub struct FixedPoleError {
    /// Worst relative continuous-pole error.
    pub error: f64,
    /// Integer bits I of each stored coefficient (descending powers without the leading 1; Φ row
    /// by row). Negative I: the word holds only fraction bits below 2^I.
    pub int_bits: Vec<i32>,
}

/// `x` rounded to a `w`-bit word with `i` integer bits, or `None` if it does not fit.
fn quantize(x: D, w: u32, i: i32) -> Option<D> {
    let f = w as i32 - 1 - i;
    let n = (x * d(2f64.powi(f))).round();
    let lim = 2f64.powi(w as i32 - 1);
    if n < d(-lim) || n > D::new_add(lim, -1.0) {
        return None;
    }
    Some(n * d(2f64.powi(-f)))
}

/// The fewest integer bits at which every value of `values` rounds into `w` bits.
fn smallest_int_bits(values: &[D], w: u32) -> Result<i32, FdiError> {
    let top = values.iter().map(|x| x.hi().abs()).fold(0.0, f64::max);
    if top == 0.0 {
        return Ok(0);
    }
    if !top.is_finite() {
        return Err(failure("a coefficient is not finite".into()));
    }
    // 2^(i0+1) ≤ top < 2^(i0+2): I = i0 + 1 fits unless rounding carries over; a few tries at most.
    let i0 = top.log2().floor() as i32 - 1;
    (i0..i0 + 4)
        .find(|&i| values.iter().all(|&x| quantize(x, w, i).is_some()))
        .ok_or_else(|| failure(format!("no binary point fits {top:e} in {w} bits")))
}

/// Rounds `values` to `fmt`; with the integer bits of each.
fn round_fixed(values: &[D], fmt: FixedFormat) -> Result<(Vec<D>, Vec<i32>), FdiError> {
    if !(2..=64).contains(&fmt.w) {
        return Err(FdiError::invalid(
            "w",
            format!("word length must lie in 2..=64 bits, got {}", fmt.w),
        ));
    }
    let bits: Vec<i32> = match fmt.point {
        BinaryPoint::Shared => vec![smallest_int_bits(values, fmt.w)?; values.len()],
        BinaryPoint::PerCoefficient => values
            .iter()
            .map(|&x| smallest_int_bits(&[x], fmt.w))
            .collect::<Result<_, _>>()?,
    };
    let out = values
        .iter()
        .zip(&bits)
        .map(|(&x, &i)| {
            quantize(x, fmt.w, i).ok_or_else(|| failure(format!("{} does not fit", x.hi())))
        })
        .collect::<Result<_, _>>()?;
    Ok((out, bits))
}

/// `x` (exact as given) rounded to a `w`-bit word: with `int_bits` = Some(I) in that format (an
/// error if it does not fit), with `None` in the fewest integer bits it needs; the value (exact in
/// f64 for w ≤ 53) and I.
pub fn round_word(x: f64, w: u32, int_bits: Option<i32>) -> Result<(f64, i32), FdiError> {
    round_dd(d(x), w, int_bits)
}

/// 1 − a·b (the product and difference exact, in double-double) rounded to a `w`-bit fraction
/// Q0.(w−1), **saturating** at its largest value 1 − 2^−(w−1) (what a fixed-point implementation
/// stores when 1 − λT rounds to 1): the shift RLS's forgetting factor λ_z = 1 − λT. Errors: w
/// outside 2..=53, or 1 − a·b ≤ −1.
pub fn round_one_minus_product(a: f64, b: f64, w: u32) -> Result<f64, FdiError> {
    let x = d(1.0) - d(a) * d(b);
    match round_dd(x, w, Some(0)) {
        Ok((v, _)) => Ok(v),
        Err(_) if x > d(0.0) && (2..=53).contains(&w) => Ok(1.0 - 2f64.powi(-(w as i32 - 1))),
        Err(e) => Err(e),
    }
}

fn round_dd(x: D, w: u32, int_bits: Option<i32>) -> Result<(f64, i32), FdiError> {
    if !(2..=53).contains(&w) {
        return Err(FdiError::invalid(
            "w",
            format!("word length must lie in 2..=53 bits here, got {w}"),
        ));
    }
    let i = match int_bits {
        Some(i) => i,
        None => smallest_int_bits(&[x], w)?,
    };
    let r = quantize(x, w, i).ok_or_else(|| {
        FdiError::invalid(
            "w",
            format!(
                "{} does not fit a {w}-bit word with {i} integer bits",
                x.hi()
            ),
        )
    })?;
    Ok((r.hi(), i))
}

/// `values` (exact as given) rounded to `w` bits with the rule `point`; values and integer bits.
pub fn round_words(
    values: &[f64],
    w: u32,
    point: BinaryPoint,
) -> Result<(Vec<f64>, Vec<i32>), FdiError> {
    if w > 53 {
        return Err(FdiError::invalid(
            "w",
            format!("word length must be ≤ 53 bits here, got {w}"),
        ));
    }
    let dd: Vec<D> = values.iter().map(|&x| d(x)).collect();
    let (r, bits) = round_fixed(&dd, FixedFormat { w, point })?;
    Ok((r.iter().map(|x| x.hi()).collect(), bits))
}

/// The pole error after storing the monic `form` polynomial's coefficients (the leading 1 is not
/// stored) in `fmt`; with `rho_k` > 0 (δ only) the polynomial is written in ρ = δ/2^k first, i.e.
/// the coefficient of δ^{n−j} is divided by 2^{jk} (exact) before rounding and multiplied back
/// after, so that the roots are still found in δ.
pub fn fixed_polynomial_pole_error(
    den: &[f64],
    dt: f64,
    form: PolyForm,
    rho_k: u32,
    fmt: FixedFormat,
) -> Result<FixedPoleError, FdiError> {
    if rho_k > 0 && form != PolyForm::Delta {
        return Err(FdiError::invalid(
            "rho_k",
            "the ρ = δ/2^k scaling applies to the δ polynomial only",
        ));
    }
    if rho_k > 32 {
        return Err(FdiError::invalid(
            "rho_k",
            format!("ρ = δ/2^k needs k ≤ 32, got {rho_k}"),
        ));
    }
    let mut int_bits = Vec::new();
    let error = polynomial_pole_error_by(den, dt, form, |c| {
        let scale = |j: usize| 2f64.powi(-(rho_k as i32) * j as i32);
        let stored: Vec<D> = c[1..]
            .iter()
            .enumerate()
            .map(|(j, &x)| x * d(scale(j + 1)))
            .collect();
        let (r, bits) = round_fixed(&stored, fmt)?;
        int_bits = bits;
        let mut out = vec![c[0]];
        out.extend(r.iter().enumerate().map(|(j, &x)| x / scale(j + 1)));
        Ok(out)
    })?;
    Ok(FixedPoleError { error, int_bits })
}

/// The pole error after storing Φ = e^{AT} (all n² entries, row by row) in `fmt`.
pub fn fixed_state_space_pole_error(
    a: &DMatrix<f64>,
    dt: f64,
    fmt: FixedFormat,
) -> Result<FixedPoleError, FdiError> {
    let mut int_bits = Vec::new();
    let error = state_space_pole_error_by(a, dt, |phi| {
        let (r, bits) = round_fixed(phi, fmt)?;
        int_bits = bits;
        Ok(r)
    })?;
    Ok(FixedPoleError { error, int_bits })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn no_rounding_no_error() {
        // With "rounding" to double-double itself the machinery must find (almost) nothing: a
        // scalar whose rounding is the identity is not available, so check the pieces instead:
        // expm1 of a small argument against libm, and a polished root of (x − 1/3)(x + 2).
        let e = expm1(C::new(d(1e-3), d(0.0))).unwrap();
        assert!((to_c64(e).re - 1e-3f64.exp_m1()).abs() <= 2e-19);
        let third = d(1.0) / 3.0;
        let coeffs = vec![d(1.0), d(2.0) - third, -(third * d(2.0))];
        let (x, _) = polish(&coeffs, Complex::new(0.3, 0.0)).unwrap();
        assert!(to_c64(x - C::new(third, d(0.0))).re.abs() < 1e-30);
    }

    #[test]
    fn f64_rounding_of_a_simple_pole_is_half_an_ulp_at_most() {
        // s + 100, z = e^{−100 T}: rounding the one coefficient −z to f64 moves z by at most half
        // an ulp, so |Δp|/|p| ≤ (ulp(z)/2)/(z·T·100).
        let dt = 1e-4;
        let e = polynomial_pole_error::<f64>(&[1.0, 100.0], dt, PolyForm::Z).unwrap();
        let z = (-100.0 * dt).exp();
        let bound = (f64::EPSILON / 2.0) / (z * dt * 100.0) * 1.0000001;
        assert!(e > 0.0 && e <= bound, "{e} vs {bound}");
    }

    #[test]
    fn expm_matches_a_diagonal_matrix() {
        let m = vec![vec![d(-0.7), d(0.0)], vec![d(0.0), d(1.3)]];
        let e = expm(&m).unwrap();
        assert!((e[0][0].hi() - (-0.7f64).exp()).abs() < 1e-16);
        assert!((e[1][1].hi() - 1.3f64.exp()).abs() < 1e-15);
        assert_eq!(e[0][1].hi(), 0.0);
    }
}
