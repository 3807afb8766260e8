//! A scalar abstraction so that one implementation of the equations of motion
//! serves both plain evaluation (`f64`) and exact forward-mode derivatives
//! ([`Dual`]), which the Poincaré crate uses for the variational equations
//! and the saltation matrices.

use crate::dynamics::{Body, Model};
use std::ops::{Add, AddAssign, Div, DivAssign, Mul, MulAssign, Neg, Sub, SubAssign};

/// The operations the model's formulas need. The `Debug`, `PartialEq`,
/// `'static` and compound-assignment bounds make every `Scalar` a
/// `nalgebra::Scalar` with nalgebra's closed arithmetic, so that the
/// model's plane geometry can be written with `nalgebra::Vector2<S>`.
pub trait Scalar:
    Copy
    + std::fmt::Debug
    + PartialEq
    + 'static
    + Add<Output = Self>
    + Sub<Output = Self>
    + Mul<Output = Self>
    + Div<Output = Self>
    + Neg<Output = Self>
    + AddAssign
    + SubAssign
    + MulAssign
    + DivAssign
    + PartialOrd
{
    /// How the vector field groups its sums (`Model::field`): for a short
    /// chain of dependent operations (`f64`: each Runge–Kutta stage waits
    /// for the previous one, so latency sets the cost) or for few
    /// operations (dual numbers: each multiplication is `D + 1` of them and
    /// the work is throughput-bound).
    const SHORT_CHAIN: bool;
    /// A constant (zero derivative).
    fn cst(v: f64) -> Self;
    /// The value, without derivative parts.
    fn re(self) -> f64;
    /// Sine.
    fn sin(self) -> Self;
    /// Cosine.
    fn cos(self) -> Self;
    /// Sine and cosine together.
    #[inline]
    fn sin_cos(self) -> (Self, Self) {
        (self.sin(), self.cos())
    }
    /// Square root.
    fn sqrt(self) -> Self;
    /// `sqrt(self)` when `inv = 1 / self` is already known (a leg length
    /// from its square and `1 / l^2`): a dual number takes its derivative
    /// factor `1 / (2 sqrt(v))` as `sqrt(v) inv / 2`, so that the square
    /// root is not followed by a division (both wait for the one divider).
    #[inline]
    fn sqrt_with_inv(self, _inv: Self) -> Self {
        self.sqrt()
    }
    /// `atan2(self, x)`, the angle of the vector `(x, self)`.
    fn atan2(self, x: Self) -> Self;
    /// The hip angle `psi = atan2(self, x) - phi`, wrapped to `(-pi, pi]`,
    /// of the leg vector `(x, self)` (foot to hip) against the trunk angle
    /// `phi`, given `inv_r2 = 1 / (x^2 + self^2)` (which the vector field
    /// has computed already; derivative parts use it). See
    /// [`hip_angle_near_vertical`].
    fn hip_angle(self, x: Self, phi: Self, inv_r2: Self) -> Self;
    /// Multiplication by a constant.
    #[inline]
    fn scale(self, k: f64) -> Self {
        self * Self::cst(k)
    }
    /// The vector field of double support (feet `[A, B]`) with the two legs
    /// side by side in two lanes, where this scalar has such a form and it
    /// gives [`Model::rhs`]'s bits, with the values of the two legs'
    /// unloading guards ([`crate::Leg::unloading`], N) and of the hip
    /// height (m) for the phase's events; `None` (the default) where not,
    /// and the caller takes [`Model::rhs`].
    #[inline(always)]
    fn double_support_in_lanes(
        _model: &Model,
        _q: &Body<Self>,
        _feet: [Self; 2],
    ) -> Option<([Self; 6], [f64; 2], f64)> {
        None
    }
}

impl Scalar for f64 {
    const SHORT_CHAIN: bool = true;
    #[inline]
    fn cst(v: f64) -> Self {
        v
    }
    #[inline]
    fn re(self) -> f64 {
        self
    }
    #[inline]
    fn sin(self) -> Self {
        f64::sin(self)
    }
    #[inline]
    fn cos(self) -> Self {
        f64::cos(self)
    }
    // Always: with `#[inline]` the compiler kept this wrapper as a call
    // from the x86-64-v3 trial kernel (4.4% of a Table II step's
    // instructions).
    #[inline(always)]
    fn sin_cos(self) -> (Self, Self) {
        sin_cos_near_upright(self)
    }
    #[inline]
    fn sqrt(self) -> Self {
        f64::sqrt(self)
    }
    #[inline]
    fn atan2(self, x: Self) -> Self {
        atan2_near_vertical(self, x)
    }
    #[inline]
    fn hip_angle(self, x: Self, phi: Self, _inv_r2: Self) -> Self {
        hip_angle_near_vertical(self, x, phi)
    }
    #[inline]
    fn scale(self, k: f64) -> Self {
        self * k
    }
    #[inline(always)]
    fn double_support_in_lanes(model: &Model, q: &Body<f64>, feet: [f64; 2]) -> Option<([f64; 6], [f64; 2], f64)> {
        model.double_support_lanes(q, feet)
    }
}

/// A forward-mode dual number with `D` derivative directions:
/// `v + sum_k d_k eps_k`, `eps_j eps_k = 0`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Dual<const D: usize> {
    /// Value.
    pub v: f64,
    /// Derivatives along each direction.
    pub d: [f64; D],
}

impl<const D: usize> Dual<D> {
    /// A variable with the given derivative row.
    pub fn new(v: f64, d: [f64; D]) -> Self {
        Self { v, d }
    }
    /// Seeds direction `k`: value `v`, derivative 1 along `k`, 0 elsewhere.
    pub fn var(v: f64, k: usize) -> Self {
        let mut d = [0.0; D];
        d[k] = 1.0;
        Self { v, d }
    }
    #[inline]
    fn chain(self, fv: f64, dfdv: f64) -> Self {
        let mut d = self.d;
        for x in d.iter_mut() {
            *x *= dfdv;
        }
        Self { v: fv, d }
    }
}

impl<const D: usize> Add for Dual<D> {
    type Output = Self;
    #[inline]
    fn add(self, o: Self) -> Self {
        let mut d = self.d;
        for k in 0..D {
            d[k] += o.d[k];
        }
        Self { v: self.v + o.v, d }
    }
}
impl<const D: usize> Sub for Dual<D> {
    type Output = Self;
    #[inline]
    fn sub(self, o: Self) -> Self {
        let mut d = self.d;
        for k in 0..D {
            d[k] -= o.d[k];
        }
        Self { v: self.v - o.v, d }
    }
}
impl<const D: usize> Mul for Dual<D> {
    type Output = Self;
    #[inline]
    fn mul(self, o: Self) -> Self {
        let mut d = [0.0; D];
        for k in 0..D {
            d[k] = self.d[k] * o.v + self.v * o.d[k];
        }
        Self { v: self.v * o.v, d }
    }
}
impl<const D: usize> Div for Dual<D> {
    type Output = Self;
    #[inline]
    fn div(self, o: Self) -> Self {
        let inv = 1.0 / o.v;
        let q = self.v * inv;
        let mut d = [0.0; D];
        for k in 0..D {
            d[k] = (self.d[k] - q * o.d[k]) * inv;
        }
        Self { v: q, d }
    }
}
impl<const D: usize> Neg for Dual<D> {
    type Output = Self;
    #[inline]
    fn neg(self) -> Self {
        let mut d = self.d;
        for x in d.iter_mut() {
            *x = -*x;
        }
        Self { v: -self.v, d }
    }
}
/// `a op= b` as `a = a op b` (the same arithmetic, for nalgebra's
/// in-place vector operations).
macro_rules! assign_via_binary {
    ($($Assign:ident $assign:ident $op:tt),*) => {$(
        impl<const D: usize> $Assign for Dual<D> {
            #[inline]
            fn $assign(&mut self, o: Self) {
                *self = *self $op o;
            }
        }
    )*};
}
assign_via_binary!(AddAssign add_assign +, SubAssign sub_assign -, MulAssign mul_assign *, DivAssign div_assign /);

impl<const D: usize> PartialOrd for Dual<D> {
    fn partial_cmp(&self, o: &Self) -> Option<std::cmp::Ordering> {
        self.v.partial_cmp(&o.v)
    }
}

impl<const D: usize> Scalar for Dual<D> {
    const SHORT_CHAIN: bool = false;
    #[inline]
    fn cst(v: f64) -> Self {
        Self { v, d: [0.0; D] }
    }
    #[inline]
    fn re(self) -> f64 {
        self.v
    }
    #[inline]
    fn sin(self) -> Self {
        let (s, c) = self.v.sin_cos();
        self.chain(s, c)
    }
    #[inline]
    fn sin_cos(self) -> (Self, Self) {
        let (s, c) = sin_cos_near_upright(self.v);
        (self.chain(s, c), self.chain(c, -s))
    }
    #[inline]
    fn cos(self) -> Self {
        let (s, c) = self.v.sin_cos();
        self.chain(c, -s)
    }
    #[inline]
    fn sqrt(self) -> Self {
        let r = self.v.sqrt();
        self.chain(r, 0.5 / r)
    }
    #[inline]
    fn sqrt_with_inv(self, inv: Self) -> Self {
        let r = self.v.sqrt();
        self.chain(r, 0.5 * r * inv.v)
    }
    #[inline]
    fn atan2(self, x: Self) -> Self {
        // d atan2(y, x) = (x dy - y dx) / (x^2 + y^2)
        let inv_r2 = 1.0 / (x.v * x.v + self.v * self.v);
        let mut d = [0.0; D];
        for k in 0..D {
            d[k] = (x.v * self.d[k] - self.v * x.d[k]) * inv_r2;
        }
        Self { v: atan2_near_vertical(self.v, x.v), d }
    }
    #[inline(always)]
    fn hip_angle(self, x: Self, phi: Self, inv_r2: Self) -> Self {
        // d psi = (x dy - y dx) / (x^2 + y^2) - d phi
        let mut d = [0.0; D];
        for k in 0..D {
            d[k] = (x.v * self.d[k] - self.v * x.d[k]) * inv_r2.v - phi.d[k];
        }
        Self { v: hip_angle_near_vertical(self.v, x.v, phi.v), d }
    }
    #[inline]
    fn scale(self, k: f64) -> Self {
        let mut d = self.d;
        for x in d.iter_mut() {
            *x *= k;
        }
        Self { v: self.v * k, d }
    }
    #[inline(always)]
    fn double_support_in_lanes(model: &Model, q: &Body<Self>, feet: [Self; 2]) -> Option<([Self; 6], [f64; 2], f64)> {
        model.double_support_lanes_dual(q, feet)
    }
}

/// `phi - pi/2` with `pi/2` in two parts, so that the difference is exact
/// to well below an ulp of it.
#[inline(always)]
pub(crate) fn from_upright(phi: f64) -> f64 {
    const PI_2_HI: f64 = std::f64::consts::FRAC_PI_2;
    const PI_2_LO: f64 = 6.123_233_995_736_766e-17;
    (phi - PI_2_HI) - PI_2_LO
}

/// The Taylor coefficients of `cos u` after its leading 1: `(-1)^n /
/// (2n)!` for n = 1..7 (`u^2` to `u^14`). The near-upright series uses the
/// first six, [`sin_cos_leaning`]'s all seven.
const COS_TAYLOR: [f64; 7] = [
    -1.0 / 2.0,
    1.0 / 24.0,
    -1.0 / 720.0,
    1.0 / 40_320.0,
    -1.0 / 3_628_800.0,
    1.0 / 479_001_600.0,
    -1.0 / 87_178_291_200.0,
];
/// The Taylor coefficients of `sin u / u` after its leading 1: `(-1)^n /
/// (2n+1)!` for n = 1..7 (`u^2` to `u^14`). The near-upright series uses
/// the first five, [`sin_cos_leaning`]'s all seven.
const SIN_TAYLOR: [f64; 7] = [
    -1.0 / 6.0,
    1.0 / 120.0,
    -1.0 / 5040.0,
    1.0 / 362_880.0,
    -1.0 / 39_916_800.0,
    1.0 / 6_227_020_800.0,
    -1.0 / 1_307_674_368_000.0,
];

/// `(sin phi, cos phi)` for a trunk angle: near upright (`|phi - pi/2| <
/// 1/8`, where a walking trunk spends its time) by the Taylor series of
/// `cos u` and `sin u` in `u = phi - pi/2` (truncation below 1e-20
/// relative, so the result is as accurate as `f64::sin_cos`, to within an
/// ulp or two); from 1/8 to 1/2 by longer series (`sin_cos_leaning`);
/// beyond that by `f64::sin_cos`. The vector field needs it at every
/// evaluation, and the near-upright polynomial is about three times
/// cheaper.
#[inline(always)]
pub fn sin_cos_near_upright(phi: f64) -> (f64, f64) {
    let u = from_upright(phi);
    if u.abs() >= 0.125 {
        return sin_cos_leaning(phi, u);
    }
    // Estrin's scheme in u^2 (see `atan2_near_vertical`: latency matters).
    let u2 = u * u;
    let u4 = u2 * u2;
    let u8 = u4 * u4;
    let (c, s) = (&COS_TAYLOR, &SIN_TAYLOR);
    let sin_u = u * ((1.0 + u2 * s[0]) + u4 * ((s[1] + u2 * s[2]) + u4 * (s[3] + u2 * s[4])));
    let cos_u = ((1.0 + u2 * c[0]) + u4 * (c[1] + u2 * c[2])) + u8 * ((c[3] + u2 * c[4]) + u4 * c[5]);
    // sin(pi/2 + u) = cos u, cos(pi/2 + u) = -sin u.
    (cos_u, -sin_u)
}

/// `(sin phi, cos phi) = (cos u, -sin u)` for a trunk leaning `|u| >=
/// 1/8` rad from upright (`u = phi - pi/2`), where a failing walk's trunk
/// spends much of its time: a quarter of the calls in the paper-table2
/// sweep fell there, and `f64::sin_cos` took 4% of the sweep's time
/// (perf, one thread). The series take about half of libm's instructions
/// (callgrind) and are plain additions and multiplications, so they give
/// the same bits on every x86-64 processor, where libm picks an FMA
/// version at run time (README, Reproducibility).
///
/// Up to `|u| = 1/2` the Taylor series to `u^15` (sine) and `u^14`
/// (cosine), whose first omitted terms are below 5e-20 relative there,
/// written `cos u = 1 + x C(x)` and `sin u = u + u x S(x)` with `x = u^2`
/// and `C`, `S` by Estrin's scheme, so that the leading term is added last
/// and rounds once: within 0.71 ulp (cosine) and 0.60 ulp (sine) of the
/// exact values at 80,000 points of the range against mpmath at 40 digits
/// (the same operations in numpy, `scripts/check_sin_cos.py`), where
/// libm's `sin_cos` is within 0.51 ulp. Beyond `|u| = 1/2`,
/// `f64::sin_cos`. Out of line, one call where `f64::sin_cos` was one: the
/// near-upright path inlined into the field stays as short.
#[inline(never)]
fn sin_cos_leaning(phi: f64, u: f64) -> (f64, f64) {
    if u.abs() >= 0.5 {
        return phi.sin_cos();
    }
    let x = u * u;
    let x2 = x * x;
    let x4 = x2 * x2;
    let estrin = |c: &[f64; 7]| ((c[0] + c[1] * x) + x2 * (c[2] + c[3] * x)) + x4 * ((c[4] + c[5] * x) + x2 * c[6]);
    let cos_u = 1.0 + x * estrin(&COS_TAYLOR);
    let sin_u = u + (u * x) * estrin(&SIN_TAYLOR);
    (cos_u, -sin_u)
}

/// Coefficients of `g(u)` in `atan t = t + t u g(u)`, `u = t^2`, `|t| <=
/// 1/2`: the degree-11 polynomial interpolating `g` at the 12 Chebyshev
/// nodes of `[0, 1/4]`, computed in 50-digit arithmetic (mpmath) and
/// rounded to f64. The resulting `atan` (as `atan_correction` evaluates
/// it) is within 0.84 ulp of the exact value on `[-1/2, 1/2]` (checked at
/// 22,001 evenly spaced points against mpmath's 50-digit `atan`; libm's is
/// within 0.55 ulp there).
const ATAN_G: [f64; 12] = [
    -0.33333333333333326,
    0.199999999999916,
    -0.14285714284106285,
    0.11111110990139533,
    -0.09090904370311348,
    0.07692198451257941,
    -0.06665052856794013,
    0.058664967492257074,
    -0.05157516225552972,
    0.04283578705573422,
    -0.02895352123252625,
    0.011152908092096216,
];

/// `atan2(y, x)` for the leg angle `theta = atan2(y_h, x_h - x_foot)` from
/// the horizontal. A leg in stance is near vertical, `y > 0` and `|x| <=
/// y / 2` (within 26.6 degrees of vertical), where `theta = pi/2 - atan(x /
/// y)` with the polynomial `ATAN_G` (within 1 ulp of libm's
/// `atan2` at 600,000 test angles: the division, the polynomial and the
/// subtraction each round once); anywhere
/// else (and for NaN) it is `f64::atan2`. About four times cheaper than
/// libm's `atan2`, which took a quarter of a Poincaré step.
#[inline]
pub fn atan2_near_vertical(y: f64, x: f64) -> f64 {
    if !(y > 0.0 && x.abs() <= 0.5 * y) {
        return y.atan2(x);
    }
    let t = x / y;
    std::f64::consts::FRAC_PI_2 - (t + atan_correction(t))
}

/// `atan t - t = t u g(u)`, `u = t^2`, for `|t| <= 1/2` by the polynomial
/// `ATAN_G`.
#[inline(always)]
fn atan_correction(t: f64) -> f64 {
    atan_correction_in(t)
}

/// [`atan_correction`] on any [`Lanes`] type: the same operations in the
/// same order in each lane.
#[inline(always)]
pub(crate) fn atan_correction_in<T: Lanes>(t: T) -> T {
    let u = t * t;
    // Estrin's scheme: three dependent multiply-adds after `u^4` instead of
    // Horner's eleven. The vector field's evaluations depend on each other
    // through the Runge–Kutta stages, so its latency, not its throughput, is
    // what a step waits for.
    let g = |k: usize| T::splat(ATAN_G[k]);
    let u2 = u * u;
    let u4 = u2 * u2;
    let u8 = u4 * u4;
    let pair = |k: usize| g(k) + u * g(k + 1);
    let q0 = pair(0) + u2 * pair(2);
    let q1 = pair(4) + u2 * pair(6);
    let q2 = pair(8) + u2 * pair(10);
    let p = (q0 + u4 * q1) + u8 * q2;
    (t * u) * p
}

/// The hip angle `psi = theta - phi`, `theta = atan2(y, x)`, wrapped to
/// `(-pi, pi]`, for the leg vector `(x, y)` from foot to hip and the trunk
/// angle `phi` (eq. 2).
///
/// For a leg near vertical (`y > 0`, `|x| <= y / 2`, as in
/// [`atan2_near_vertical`]) and a trunk within 2 rad of upright, `theta =
/// pi/2 - atan t` with `t = x / y`, so `psi = -(atan t + w)` with `w = phi -
/// pi/2` (`pi/2` in two parts, as in [`sin_cos_near_upright`]): `pi/2`
/// cancels exactly instead of being rounded twice, the result needs no
/// wrapping, and its absolute error is about an ulp of `t`, smaller than
/// `theta - phi`'s (an ulp of `pi/2`). The sum `t + w`, which does not wait
/// for the polynomial, is formed first, which takes two dependent
/// additions off the vector field's critical path. Elsewhere (and for NaN)
/// it is `atan2(y, x) - phi` by libm, wrapped.
#[inline]
pub fn hip_angle_near_vertical(y: f64, x: f64, phi: f64) -> f64 {
    let w = from_upright(phi);
    if !hip_angle_is_fast(y, x, w) {
        let a = y.atan2(x) - phi;
        let two_pi = 2.0 * std::f64::consts::PI;
        return if a > std::f64::consts::PI {
            a - two_pi
        } else if a <= -std::f64::consts::PI {
            a + two_pi
        } else {
            a
        };
    }
    hip_angle_fast(x / y, w)
}

/// Whether [`hip_angle_near_vertical`] takes its fast path for the leg
/// vector `(x, y)` and the trunk `w = phi - pi/2` ([`from_upright`]): leg
/// within 26.6 degrees of vertical, trunk within 2 rad of upright (false for
/// NaN). The two-lane double-support fields take theirs exactly where both
/// legs pass.
#[inline(always)]
pub(crate) fn hip_angle_is_fast(y: f64, x: f64, w: f64) -> bool {
    y > 0.0 && x.abs() <= 0.5 * y && w.abs() < 2.0
}

/// [`hip_angle_near_vertical`]'s fast path, `psi = -(atan t + w)` with `t =
/// x / y`, in each lane.
#[inline(always)]
pub(crate) fn hip_angle_fast<T: Lanes>(t: T, w: f64) -> T {
    -((t + T::splat(w)) + atan_correction_in(t))
}

/// Element-wise arithmetic: `f64` itself, or [`F64x2`], two values side by
/// side (the two legs of double support).
pub(crate) trait Lanes:
    Copy + Add<Output = Self> + Sub<Output = Self> + Mul<Output = Self> + Div<Output = Self> + Neg<Output = Self>
{
    /// Every lane `v`.
    fn splat(v: f64) -> Self;
}

impl Lanes for f64 {
    #[inline(always)]
    fn splat(v: f64) -> Self {
        v
    }
}

/// Two `f64` lanes; each operation is the `f64` operation in each lane (so
/// the same bits: IEEE 754 packed and scalar arithmetic round alike), as one
/// packed SSE2 instruction on x86-64 (part of its baseline; the compiler
/// did not pair the scalar operations by itself).
#[derive(Debug, Clone, Copy)]
pub(crate) struct F64x2(
    #[cfg(target_arch = "x86_64")] std::arch::x86_64::__m128d,
    #[cfg(not(target_arch = "x86_64"))] [f64; 2],
);

#[cfg(target_arch = "x86_64")]
mod lanes_x86_64 {
    use super::F64x2;
    use std::arch::x86_64::*;
    use std::ops::{Add, Div, Mul, Neg, Sub};

    /// An SSE2 intrinsic called outside a `#[target_feature]` function.
    macro_rules! sse2 {
        ($e:expr) => {
            // SAFETY: SSE2 is part of the x86-64 baseline: every x86-64
            // processor has it, and these intrinsics only compute on
            // registers.
            unsafe { $e }
        };
    }

    impl F64x2 {
        /// `[a, b]`.
        #[inline(always)]
        pub(crate) fn new(a: f64, b: f64) -> Self {
            Self(sse2!(_mm_set_pd(b, a)))
        }
        /// Both lanes `v`.
        #[inline(always)]
        pub(crate) fn splat(v: f64) -> Self {
            Self(sse2!(_mm_set1_pd(v)))
        }
        /// The lanes.
        #[inline(always)]
        pub(crate) fn to_array(self) -> [f64; 2] {
            sse2!([_mm_cvtsd_f64(self.0), _mm_cvtsd_f64(_mm_unpackhi_pd(self.0, self.0))])
        }
        /// The square root of each lane.
        #[inline(always)]
        pub(crate) fn sqrt(self) -> Self {
            Self(sse2!(_mm_sqrt_pd(self.0)))
        }
    }
    impl Add for F64x2 {
        type Output = Self;
        #[inline(always)]
        fn add(self, o: Self) -> Self {
            Self(sse2!(_mm_add_pd(self.0, o.0)))
        }
    }
    impl Sub for F64x2 {
        type Output = Self;
        #[inline(always)]
        fn sub(self, o: Self) -> Self {
            Self(sse2!(_mm_sub_pd(self.0, o.0)))
        }
    }
    impl Mul for F64x2 {
        type Output = Self;
        #[inline(always)]
        fn mul(self, o: Self) -> Self {
            Self(sse2!(_mm_mul_pd(self.0, o.0)))
        }
    }
    impl Div for F64x2 {
        type Output = Self;
        #[inline(always)]
        fn div(self, o: Self) -> Self {
            Self(sse2!(_mm_div_pd(self.0, o.0)))
        }
    }
    impl Neg for F64x2 {
        type Output = Self;
        #[inline(always)]
        fn neg(self) -> Self {
            // The sign bit flipped, as `-x` on f64.
            Self(sse2!(_mm_xor_pd(self.0, _mm_set1_pd(-0.0))))
        }
    }
}

#[cfg(not(target_arch = "x86_64"))]
mod lanes_portable {
    use super::F64x2;
    use std::ops::{Add, Div, Mul, Neg, Sub};

    impl F64x2 {
        /// `[a, b]`.
        #[inline(always)]
        pub(crate) fn new(a: f64, b: f64) -> Self {
            Self([a, b])
        }
        /// Both lanes `v`.
        #[inline(always)]
        pub(crate) fn splat(v: f64) -> Self {
            Self([v, v])
        }
        /// The lanes.
        #[inline(always)]
        pub(crate) fn to_array(self) -> [f64; 2] {
            self.0
        }
        /// The square root of each lane.
        #[inline(always)]
        pub(crate) fn sqrt(self) -> Self {
            Self(self.0.map(f64::sqrt))
        }
    }
    macro_rules! lanes_binary {
        ($($Op:ident $op:ident),*) => {$(
            impl $Op for F64x2 {
                type Output = Self;
                #[inline(always)]
                fn $op(self, o: Self) -> Self {
                    Self([self.0[0].$op(o.0[0]), self.0[1].$op(o.0[1])])
                }
            }
        )*};
    }
    lanes_binary!(Add add, Sub sub, Mul mul, Div div);
    impl Neg for F64x2 {
        type Output = Self;
        #[inline(always)]
        fn neg(self) -> Self {
            Self(self.0.map(|v| -v))
        }
    }
}

impl Lanes for F64x2 {
    #[inline(always)]
    fn splat(v: f64) -> Self {
        F64x2::splat(v)
    }
}

/// Two [`Dual`] numbers side by side: value and each derivative part as an
/// [`F64x2`]. Each operation is [`Dual`]'s formula in each lane, so the
/// same bits as two [`Dual`] operations.
#[derive(Debug, Clone, Copy)]
pub(crate) struct DualX2<const D: usize> {
    /// Values.
    pub(crate) v: F64x2,
    /// Derivative parts.
    pub(crate) d: [F64x2; D],
}

impl<const D: usize> DualX2<D> {
    /// `a` in the first lane, `b` in the second.
    #[inline(always)]
    pub(crate) fn new(a: Dual<D>, b: Dual<D>) -> Self {
        let mut d = [F64x2::splat(0.0); D];
        for k in 0..D {
            d[k] = F64x2::new(a.d[k], b.d[k]);
        }
        Self { v: F64x2::new(a.v, b.v), d }
    }
    /// `a` in both lanes.
    #[inline(always)]
    pub(crate) fn splat(a: Dual<D>) -> Self {
        Self::new(a, a)
    }
    /// The two dual numbers.
    #[inline(always)]
    pub(crate) fn to_array(self) -> [Dual<D>; 2] {
        let [va, vb] = self.v.to_array();
        let (mut a, mut b) = (Dual { v: va, d: [0.0; D] }, Dual { v: vb, d: [0.0; D] });
        for k in 0..D {
            [a.d[k], b.d[k]] = self.d[k].to_array();
        }
        [a, b]
    }
    /// As [`Dual`]'s `scale`.
    #[inline(always)]
    pub(crate) fn scale(self, k: f64) -> Self {
        let k = F64x2::splat(k);
        let mut d = self.d;
        for x in d.iter_mut() {
            *x = *x * k;
        }
        Self { v: self.v * k, d }
    }
    /// As [`Dual`]'s `sqrt_with_inv`.
    #[inline(always)]
    pub(crate) fn sqrt_with_inv(self, inv: Self) -> Self {
        let r = self.v.sqrt();
        let dfdv = F64x2::splat(0.5) * r * inv.v;
        let mut d = self.d;
        for x in d.iter_mut() {
            *x = *x * dfdv;
        }
        Self { v: r, d }
    }
    /// The derivative parts of [`Dual`]'s `hip_angle` (`self` the leg
    /// vector's `y`), with the value `psi` given.
    #[inline(always)]
    pub(crate) fn hip_angle_with(self, x: Self, phi: Self, inv_r2: Self, psi: F64x2) -> Self {
        let mut d = self.d;
        for k in 0..D {
            d[k] = (x.v * self.d[k] - self.v * x.d[k]) * inv_r2.v - phi.d[k];
        }
        Self { v: psi, d }
    }
}

impl<const D: usize> Add for DualX2<D> {
    type Output = Self;
    #[inline(always)]
    fn add(self, o: Self) -> Self {
        let mut d = self.d;
        for k in 0..D {
            d[k] = d[k] + o.d[k];
        }
        Self { v: self.v + o.v, d }
    }
}
impl<const D: usize> Sub for DualX2<D> {
    type Output = Self;
    #[inline(always)]
    fn sub(self, o: Self) -> Self {
        let mut d = self.d;
        for k in 0..D {
            d[k] = d[k] - o.d[k];
        }
        Self { v: self.v - o.v, d }
    }
}
impl<const D: usize> Mul for DualX2<D> {
    type Output = Self;
    #[inline(always)]
    fn mul(self, o: Self) -> Self {
        let mut d = self.d;
        for k in 0..D {
            d[k] = self.d[k] * o.v + self.v * o.d[k];
        }
        Self { v: self.v * o.v, d }
    }
}
impl<const D: usize> Div for DualX2<D> {
    type Output = Self;
    #[inline(always)]
    fn div(self, o: Self) -> Self {
        let inv = F64x2::splat(1.0) / o.v;
        let q = self.v * inv;
        let mut d = self.d;
        for k in 0..D {
            d[k] = (self.d[k] - q * o.d[k]) * inv;
        }
        Self { v: q, d }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// One ulp of `v` (the spacing of the doubles of its binade).
    fn ulp(v: f64) -> f64 {
        f64::EPSILON * 2f64.powi(v.abs().log2().floor() as i32)
    }

    #[test]
    fn fast_sin_cos_matches_libm() {
        // Against libm's values (within about half an ulp of the exact
        // ones), across both polynomials' ranges (|u| < 1/8 and 1/8 to 1/2,
        // u = phi - pi/2) and beyond them (where libm itself is used).
        let mut worst: f64 = 0.0;
        for k in -70_000..=70_000 {
            let phi = std::f64::consts::FRAC_PI_2 + k as f64 * 1e-5;
            let (s, c) = sin_cos_near_upright(phi);
            let (s0, c0) = phi.sin_cos();
            assert!((s - s0).abs() <= 2.0 * f64::EPSILON, "sin at {phi}");
            // Relative to |cos| (which vanishes at upright), floor 1e-3.
            assert!((c - c0).abs() <= 2.0 * f64::EPSILON * c0.abs().max(1e-3), "cos at {phi}: {c} vs {c0}");
            let u = from_upright(phi).abs();
            if (0.125..0.5).contains(&u) {
                // The longer series: within 0.71 / 0.60 ulp of the exact
                // values (docs of `sin_cos_leaning`), libm within 0.51.
                let e = ((s - s0).abs() / ulp(s0)).max((c - c0).abs() / ulp(c0));
                worst = worst.max(e);
                assert!(e <= 1.25, "leaning trunk at u = {u}: ({s}, {c}) against libm's ({s0}, {c0})");
            }
        }
        eprintln!("sin_cos, 1/8 <= |u| < 1/2: at most {worst} ulp from libm");
        let d = Dual::<1>::var(1.6, 0).sin_cos();
        assert!((d.0.d[0] - 1.6f64.cos()).abs() < 1e-15 && (d.1.d[0] + 1.6f64.sin()).abs() < 1e-15);
    }

    #[test]
    fn fast_atan2_matches_libm() {
        // Against libm's atan2 (within 1 ulp of the correct value) over the
        // polynomial's range, its edges and beyond (where libm is used):
        // leg vectors of length 1 at angles from 0 to pi from the
        // horizontal, and hip heights down to 0.01 m.
        let mut worst: f64 = 0.0;
        for k in 0..=200_000 {
            let theta = std::f64::consts::PI * k as f64 / 200_000.0;
            for r in [1.0, 0.01, 37.0] {
                let (y, x) = (r * theta.sin(), r * theta.cos());
                let (a, b) = (atan2_near_vertical(y, x), y.atan2(x));
                if b > 0.0 {
                    worst = worst.max((a - b).abs() / ulp(b));
                }
                assert!(b == 0.0 || (a - b).abs() <= 2.0 * ulp(b), "theta {theta}, r {r}: {a} vs {b}");
            }
        }
        eprintln!("fast atan2: at most {worst} ulp from libm");
        // The edges of the range, exactly.
        for (y, x) in [(1.0, 0.5), (1.0, -0.5), (2.0, 1.0), (1.0, 0.0), (1e-300, 0.0)] {
            let b = f64::atan2(y, x);
            assert!((atan2_near_vertical(y, x) - b).abs() <= 2.0 * ulp(b), "{y} {x}");
        }
        assert!(atan2_near_vertical(f64::NAN, 0.1).is_nan() && atan2_near_vertical(0.9, f64::NAN).is_nan());
        assert_eq!(atan2_near_vertical(-1.0, -0.1), f64::atan2(-1.0, -0.1));
    }

    #[test]
    fn hip_angle_matches_libm() {
        // Against wrap(atan2(y, x) - phi) by libm, whose own absolute error
        // is about 3.3e-16 here (an ulp of pi/2 and of phi; the fast path's
        // is 1.4e-16, both measured against mpmath at 20,000 random states
        // of this box): leg vectors within and beyond the polynomial's 26.6
        // degrees from vertical, trunks from 0.6 rad ahead to 2.5 rad
        // behind upright.
        let wrap = |a: f64| {
            if a > PI {
                a - 2.0 * PI
            } else if a <= -PI {
                a + 2.0 * PI
            } else {
                a
            }
        };
        use std::f64::consts::{FRAC_PI_2, PI};
        let mut worst: f64 = 0.0;
        for i in 0..=400 {
            let theta = PI * i as f64 / 400.0;
            for j in 0..=60 {
                let phi = FRAC_PI_2 - 0.6 + 3.1 * j as f64 / 60.0;
                for r in [1.0, 0.02] {
                    let (y, x) = (r * theta.sin(), r * theta.cos());
                    let (a, b) = (hip_angle_near_vertical(y, x, phi), wrap(y.atan2(x) - phi));
                    assert!(a > -PI && a <= PI, "{a} out of range");
                    worst = worst.max((a - b).abs());
                    assert!((a - b).abs() <= 6e-16, "theta {theta} phi {phi}: {a} vs {b}");
                }
            }
        }
        eprintln!("hip angle: at most {worst:e} rad from libm's");
        assert!(hip_angle_near_vertical(f64::NAN, 0.1, 1.5).is_nan());
        assert!(hip_angle_near_vertical(0.9, 0.1, f64::NAN).is_nan());
        // Derivatives: d psi = d theta - d phi, d theta from atan2's rule.
        let (x, y, phi) = (Dual::<3>::var(0.2, 0), Dual::<3>::var(0.9, 1), Dual::<3>::var(1.5, 2));
        let r2 = 0.2f64 * 0.2 + 0.9 * 0.9;
        let psi = y.hip_angle(x, phi, Dual::cst(1.0 / r2));
        let want = [-0.9 / r2, 0.2 / r2, -1.0];
        for k in 0..3 {
            assert!((psi.d[k] - want[k]).abs() < 1e-15, "{k}: {} vs {}", psi.d[k], want[k]);
        }
        assert_eq!(psi.v, hip_angle_near_vertical(0.9, 0.2, 1.5));
    }

    #[test]
    fn dual_derivatives_match_calculus() {
        // f(x, y) = atan2(y, x) * sqrt(x) + sin(x y) / cos(y) at (0.7, 0.3);
        // partial derivatives by hand (product, quotient and chain rules).
        let (x0, y0) = (0.7f64, 0.3f64);
        let x = Dual::<2>::var(x0, 0);
        let y = Dual::<2>::var(y0, 1);
        let f = y.atan2(x) * x.sqrt() + (x * y).sin() / y.cos();
        let r2 = x0 * x0 + y0 * y0;
        let at = y0.atan2(x0);
        let dfdx = (-y0 / r2) * x0.sqrt() + at * 0.5 / x0.sqrt() + (x0 * y0).cos() * y0 / y0.cos();
        let dfdy = (x0 / r2) * x0.sqrt()
            + ((x0 * y0).cos() * x0 * y0.cos() + (x0 * y0).sin() * y0.sin()) / (y0.cos() * y0.cos());
        assert!((f.d[0] - dfdx).abs() < 1e-14, "{} {}", f.d[0], dfdx);
        assert!((f.d[1] - dfdy).abs() < 1e-14, "{} {}", f.d[1], dfdy);
        assert!((f.v - (at * x0.sqrt() + (x0 * y0).sin() / y0.cos())).abs() < 1e-15);
    }
}
