//! Coefficients of Dormand & Prince's explicit Runge–Kutta pair of order
//! 8(5,3), `DOP853` (Hairer, Nørsett & Wanner, *Solving Ordinary Differential
//! Equations I*, 2nd ed., Sec. II.10, and their code `dop853.f`), with the
//! three extra stages and the coefficients of its 7th-order continuous
//! extension.
//!
//! The values are the published ones as double-precision numbers; they were
//! printed (shortest round-trip decimal) from the tables scipy 1.17.1 ships in
//! `scipy/integrate/_ivp/dop853_coefficients.py`, so the two integrations use
//! bit-identical coefficients. The order conditions are checked by the tests
//! in `integrator.rs` (8th-order convergence with fixed steps, 7th-order
//! dense output).

#![allow(clippy::excessive_precision, clippy::unreadable_literal)]

#[cfg(target_arch = "x86_64")]
use super::isa;
use super::{IntegratorOptions, Pair, Pending, Problem, Stats, x86_64_v3_kernel};

/// `y + h sum_m w_m k_m`, the state at which a stage (or the new point)
/// evaluates the field, with the stages `k_m` in the order they were
/// computed. Formed as `(y + sum_{m < K-1} (h w_m) k_m) + (h w_{K-1})
/// k_{K-1}`: the newest stage, which the previous field evaluation has just
/// produced, enters through one multiplication and one addition, so the
/// next evaluation waits for two operations instead of four.
#[inline(always)]
fn stage<const N: usize, const K: usize>(y: &[f64; N], h: f64, w: [f64; K], k: [&[f64; N]; K]) -> [f64; N] {
    let mut out = [0.0; N];
    stage_into(&mut out, y, h, w, k, N);
    out
}

/// States up to this length are passed by value between the stages
/// ([`Dop853`]'s trial step).
const SMALL_N: usize = 8;

/// [`stage`] written into the first `n` components of `out`.
#[inline(always)]
fn stage_into<const N: usize, const K: usize>(
    out: &mut [f64; N],
    y: &[f64; N],
    h: f64,
    w: [f64; K],
    k: [&[f64; N]; K],
    n: usize,
) {
    let mut hw = [0.0; K];
    for m in 0..K {
        hw[m] = h * w[m];
    }
    for i in 0..n {
        let newest = hw[K - 1] * k[K - 1][i];
        if K == 1 {
            out[i] = y[i] + newest;
        } else {
            let mut old = hw[0] * k[0][i];
            for m in 1..K - 1 {
                old += hw[m] * k[m][i];
            }
            out[i] = (y[i] + old) + newest;
        }
    }
}

/// Dormand–Prince 8(5,3) ([`super::Method::Dop853`]).
pub(super) struct Dop853;

/// Nodes `c_i` of the 12 stages and the 3 extra stages of the interpolant (16).
const C: [f64; 16] = [
    0.0,
    0.05260015195876773,
    0.0789002279381516,
    0.1183503419072274,
    0.2816496580927726,
    0.3333333333333333,
    0.25,
    0.3076923076923077,
    0.6512820512820513,
    0.6,
    0.8571428571428571,
    1.0,
    1.0,
    0.1,
    0.2,
    0.7777777777777778,
];

/// Stage weights `a_ij` (row `i` uses stages `j < i`; rows 12..15 are the
/// new-point weights `b` and the three extra stages).
const A: [[f64; 16]; 16] = [
    [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
    [0.05260015195876773, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
    [0.0197250569845379, 0.0591751709536137, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
    [0.02958758547680685, 0.0, 0.08876275643042054, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
    [
        0.2413651341592667,
        0.0,
        -0.8845494793282861,
        0.924834003261792,
        0.0,
        0.0,
        0.0,
        0.0,
        0.0,
        0.0,
        0.0,
        0.0,
        0.0,
        0.0,
        0.0,
        0.0,
    ],
    [
        0.037037037037037035,
        0.0,
        0.0,
        0.17082860872947386,
        0.12546768756682242,
        0.0,
        0.0,
        0.0,
        0.0,
        0.0,
        0.0,
        0.0,
        0.0,
        0.0,
        0.0,
        0.0,
    ],
    [
        0.037109375,
        0.0,
        0.0,
        0.17025221101954405,
        0.06021653898045596,
        -0.017578125,
        0.0,
        0.0,
        0.0,
        0.0,
        0.0,
        0.0,
        0.0,
        0.0,
        0.0,
        0.0,
    ],
    [
        0.03709200011850479,
        0.0,
        0.0,
        0.17038392571223998,
        0.10726203044637328,
        -0.015319437748624402,
        0.008273789163814023,
        0.0,
        0.0,
        0.0,
        0.0,
        0.0,
        0.0,
        0.0,
        0.0,
        0.0,
    ],
    [
        0.6241109587160757,
        0.0,
        0.0,
        -3.3608926294469414,
        -0.868219346841726,
        27.59209969944671,
        20.154067550477894,
        -43.48988418106996,
        0.0,
        0.0,
        0.0,
        0.0,
        0.0,
        0.0,
        0.0,
        0.0,
    ],
    [
        0.47766253643826434,
        0.0,
        0.0,
        -2.4881146199716677,
        -0.590290826836843,
        21.230051448181193,
        15.279233632882423,
        -33.28821096898486,
        -0.020331201708508627,
        0.0,
        0.0,
        0.0,
        0.0,
        0.0,
        0.0,
        0.0,
    ],
    [
        -0.9371424300859873,
        0.0,
        0.0,
        5.186372428844064,
        1.0914373489967295,
        -8.149787010746927,
        -18.52006565999696,
        22.739487099350505,
        2.4936055526796523,
        -3.0467644718982196,
        0.0,
        0.0,
        0.0,
        0.0,
        0.0,
        0.0,
    ],
    [
        2.273310147516538,
        0.0,
        0.0,
        -10.53449546673725,
        -2.0008720582248625,
        -17.9589318631188,
        27.94888452941996,
        -2.8589982771350235,
        -8.87285693353063,
        12.360567175794303,
        0.6433927460157636,
        0.0,
        0.0,
        0.0,
        0.0,
        0.0,
    ],
    [
        0.054293734116568765,
        0.0,
        0.0,
        0.0,
        0.0,
        4.450312892752409,
        1.8915178993145003,
        -5.801203960010585,
        0.3111643669578199,
        -0.1521609496625161,
        0.20136540080403034,
        0.04471061572777259,
        0.0,
        0.0,
        0.0,
        0.0,
    ],
    [
        0.056167502283047954,
        0.0,
        0.0,
        0.0,
        0.0,
        0.0,
        0.25350021021662483,
        -0.2462390374708025,
        -0.12419142326381637,
        0.15329179827876568,
        0.00820105229563469,
        0.007567897660545699,
        -0.008298,
        0.0,
        0.0,
        0.0,
    ],
    [
        0.03183464816350214,
        0.0,
        0.0,
        0.0,
        0.0,
        0.028300909672366776,
        0.053541988307438566,
        -0.05492374857139099,
        0.0,
        0.0,
        -0.00010834732869724932,
        0.0003825710908356584,
        -0.00034046500868740456,
        0.1413124436746325,
        0.0,
        0.0,
    ],
    [
        -0.42889630158379194,
        0.0,
        0.0,
        0.0,
        0.0,
        -4.697621415361164,
        7.683421196062599,
        4.06898981839711,
        0.3567271874552811,
        0.0,
        0.0,
        0.0,
        -0.0013990241651590145,
        2.9475147891527724,
        -9.15095847217987,
        0.0,
    ],
];

/// Weights of the 8th-order solution (= row 12 of `A`).
const B: [f64; 12] = [
    0.054293734116568765,
    0.0,
    0.0,
    0.0,
    0.0,
    4.450312892752409,
    1.8915178993145003,
    -5.801203960010585,
    0.3111643669578199,
    -0.1521609496625161,
    0.20136540080403034,
    0.04471061572777259,
];

/// Weights of the 5th-order error estimate (on the 12 stages).
const E5: [f64; 12] = [
    0.01312004499419488,
    0.0,
    0.0,
    0.0,
    0.0,
    -1.2251564463762044,
    -0.4957589496572502,
    1.6643771824549864,
    -0.35032884874997366,
    0.3341791187130175,
    0.08192320648511571,
    -0.022355307863886294,
];

/// Weights of the 3rd-order error estimate (on the 12 stages).
const E3: [f64; 12] = [
    -0.18980075407240762,
    0.0,
    0.0,
    0.0,
    0.0,
    4.450312892752409,
    1.8915178993145003,
    -5.801203960010585,
    -0.4226823213237919,
    -0.1521609496625161,
    0.20136540080403034,
    0.02265179219836082,
];

/// Coefficients of the last four interpolant terms (on the 16 stages).
const D: [[f64; 16]; 4] = [
    [
        -8.428938276109013,
        0.0,
        0.0,
        0.0,
        0.0,
        0.5667149535193777,
        -3.0689499459498917,
        2.38466765651207,
        2.117034582445028,
        -0.871391583777973,
        2.2404374302607883,
        0.6315787787694688,
        -0.08899033645133331,
        18.148505520854727,
        -9.194632392478356,
        -4.436036387594894,
    ],
    [
        10.427508642579134,
        0.0,
        0.0,
        0.0,
        0.0,
        242.28349177525817,
        165.20045171727028,
        -374.5467547226902,
        -22.113666853125306,
        7.733432668472264,
        -30.674084731089398,
        -9.332130526430229,
        15.697238121770845,
        -31.139403219565178,
        -9.35292435884448,
        35.81684148639408,
    ],
    [
        19.985053242002433,
        0.0,
        0.0,
        0.0,
        0.0,
        -387.0373087493518,
        -189.17813819516758,
        527.8081592054236,
        -11.57390253995963,
        6.8812326946963,
        -1.0006050966910838,
        0.7777137798053443,
        -2.778205752353508,
        -60.19669523126412,
        84.32040550667716,
        11.99229113618279,
    ],
    [
        -25.69393346270375,
        0.0,
        0.0,
        0.0,
        0.0,
        -154.18974869023643,
        -231.5293791760455,
        357.6391179106141,
        93.40532418362432,
        -37.45832313645163,
        104.0996495089623,
        29.8402934266605,
        -43.53345659001114,
        96.32455395918828,
        -39.17726167561544,
        -149.72683625798564,
    ],
];

impl<const N: usize> Pair<N> for Dop853 {
    type Stages = [[f64; N]; 11];
    const ORDER: f64 = 8.0;
    const HIGH: bool = true;
    const EXPO1: f64 = 1.0 / 8.0;
    const BETA: f64 = 0.0;
    // Hairer's DOP853 uses 0.9. With the eighth-order error estimate that
    // aims at err = 0.43 and rejects the step after every growth where the
    // error constant rises (three of twelve trial steps of a Table II
    // step); 0.8 aims at 0.17. Measured over paper-table2's sweep: 297.5M
    // -> 292.5M field evaluations, no gait lost, no verdict changed.
    const SAFE: f64 = 0.8;
    const FAC_MIN: f64 = 1.0 / 3.0;
    const FAC_MAX: f64 = 6.0;
    const EVALS: u64 = 12;
    fn stages() -> [[f64; N]; 11] {
        [[0.0; N]; 11]
    }
    #[inline]
    fn trial<const M: usize, P: Problem<N, M>>(
        p: &P,
        t: f64,
        y: &[f64; N],
        k1: &[f64; N],
        h: f64,
        t_new: f64,
        k: &mut [[f64; N]; 11],
    ) -> [f64; N] {
        #[cfg(target_arch = "x86_64")]
        if isa::wide() {
            // SAFETY: `isa::wide` has checked at run time that the
            // processor has the features `trial_x86_64_v3` is built for.
            return unsafe { trial_x86_64_v3(p, t, y, k1, h, t_new, k) };
        }
        trial_kernel(p, t, y, k1, h, t_new, k)
    }
    #[inline]
    fn error(
        h: f64,
        k1: &[f64; N],
        k: &[[f64; N]; 11],
        _k_new: &[f64; N],
        y: &[f64; N],
        y_new: &[f64; N],
        opts: &IntegratorOptions,
        nd: usize,
    ) -> f64 {
        #[cfg(target_arch = "x86_64")]
        if isa::wide() {
            // SAFETY: `isa::wide` has checked at run time that the
            // processor has the features `error_x86_64_v3` is built for.
            return unsafe { error_x86_64_v3(h, k1, k, y, y_new, opts.atol, opts.rtol, nd) };
        }
        error_kernel(h, k1, k, y, y_new, opts.atol, opts.rtol, nd)
    }
    #[inline]
    #[allow(clippy::too_many_arguments)]
    fn pending(
        t: f64,
        h: f64,
        t_end: f64,
        y: &[f64; N],
        k1: &[f64; N],
        y_new: &[f64; N],
        k_new: &[f64; N],
        stages: &[[f64; N]; 11],
    ) -> Option<Pending<N>> {
        // `dense` reads `k[4]` to `k[10]` only.
        let mut kept = [[0.0; N]; 7];
        kept.copy_from_slice(&stages[4..]);
        Some(Pending { t0: t, h, t_end, y: *y, k1: *k1, y_new: *y_new, k_new: *k_new, stages: kept })
    }
    // The interpolant's three extra stages and terms: one call per argument.
    #[allow(clippy::too_many_arguments)]
    fn dense<const M: usize, P: Problem<N, M>>(
        p: &P,
        t: f64,
        y: &[f64; N],
        k1: &[f64; N],
        h: f64,
        y_new: &[f64; N],
        k_new: &[f64; N],
        k: &[[f64; N]; 11],
        stats: &mut Stats,
    ) -> [[f64; N]; 8] {
        #[cfg(target_arch = "x86_64")]
        if isa::wide() {
            // SAFETY: `isa::wide` has checked at run time that the
            // processor has the features `dense_x86_64_v3` is built for.
            return unsafe { dense_x86_64_v3(p, t, y, k1, h, y_new, k_new, k, stats) };
        }
        dense_kernel(p, t, y, k1, h, y_new, k_new, k, stats)
    }
}

x86_64_v3_kernel! {
    /// [`error_kernel`] built for x86-64-v3 (see [`trial_x86_64_v3`]).
    #[allow(clippy::too_many_arguments)]
    fn error_x86_64_v3<const N: usize>(
        h: f64,
        k1: &[f64; N],
        k: &[[f64; N]; 11],
        y: &[f64; N],
        y_new: &[f64; N],
        atol: f64,
        rtol: f64,
        nd: usize,
    ) -> f64 {
        error_kernel(h, k1, k, y, y_new, atol, rtol, nd)
    }
}

/// Hairer's DOP853 error norm of a trial step over the leading `nd`
/// components: the 5th-order estimate, damped where the 3rd-order one is
/// much smaller, `|h| e5^2 / sqrt(nd (e5^2 + 0.01 e3^2))`.
///
/// The scaled estimates of the first `min(N, 8)` components (a number
/// known when compiling) are formed first, in a loop the compiler runs
/// several components at a time, and summed in order after; where `nd`
/// is larger, the rest follow one at a time. Each component's operations
/// and the order of the sums are those of one loop, so the bits are too.
#[inline(always)]
#[allow(clippy::too_many_arguments)]
fn error_kernel<const N: usize>(
    h: f64,
    k1: &[f64; N],
    k: &[[f64; N]; 11],
    y: &[f64; N],
    y_new: &[f64; N],
    atol: f64,
    rtol: f64,
    nd: usize,
) -> f64 {
    let scaled = |i: usize| {
        let sc = atol + rtol * y[i].abs().max(y_new[i].abs());
        let a = (E5[0] * k1[i]
            + E5[5] * k[4][i]
            + E5[6] * k[5][i]
            + E5[7] * k[6][i]
            + E5[8] * k[7][i]
            + E5[9] * k[8][i]
            + E5[10] * k[9][i]
            + E5[11] * k[10][i])
            / sc;
        let b = (E3[0] * k1[i]
            + E3[5] * k[4][i]
            + E3[6] * k[5][i]
            + E3[7] * k[6][i]
            + E3[8] * k[7][i]
            + E3[9] * k[8][i]
            + E3[10] * k[9][i]
            + E3[11] * k[10][i])
            / sc;
        (a, b)
    };
    const W: usize = 8;
    let head = N.min(W);
    let (mut a, mut b) = ([0.0; W], [0.0; W]);
    for i in 0..head {
        (a[i], b[i]) = scaled(i);
    }
    let (mut e5, mut e3) = (0.0, 0.0);
    for i in 0..nd.min(head) {
        e5 += a[i] * a[i];
        e3 += b[i] * b[i];
    }
    for i in head..nd {
        let (a, b) = scaled(i);
        e5 += a * a;
        e3 += b * b;
    }
    let deno = e5 + 0.01 * e3;
    let deno = if deno > 0.0 { deno } else { 1.0 };
    h.abs() * e5 / (deno * nd as f64).sqrt()
}

x86_64_v3_kernel! {
    /// [`trial_kernel`] built for x86-64-v3 (AVX2, FMA, BMI2): the same
    /// operations in the same order, so the same bits (see [`isa`]).
    fn trial_x86_64_v3<const N: usize, const M: usize, P: Problem<N, M>>(
        p: &P,
        t: f64,
        y: &[f64; N],
        k1: &[f64; N],
        h: f64,
        t_new: f64,
        k: &mut [[f64; N]; 11],
    ) -> [f64; N] {
        trial_kernel(p, t, y, k1, h, t_new, k)
    }
}

/// One trial step of DOP853 from `(t, y)` with `k1 = f(t, y)`: the twelve
/// stages (the last at `t_new`) written to `k`, the 8th-order new state
/// returned.
#[inline(always)]
fn trial_kernel<const N: usize, const M: usize, P: Problem<N, M>>(
    p: &P,
    t: f64,
    y: &[f64; N],
    k1: &[f64; N],
    h: f64,
    t_new: f64,
    k: &mut [[f64; N]; 11],
) -> [f64; N] {
    // Small states (the walking model's 6) stay in registers when each
    // stage is a value; the 42-state variational flow writes each stage
    // state into one buffer and each stage's field in place, without
    // the temporaries and copies (16% of a Jacobian's time).
    // The constant tail (`Problem::varying_dims`) is copied once.
    let mut yt = *y;
    let nv = p.varying_dims().min(N);
    macro_rules! stage {
        ($j:expr, $t:expr, $w:expr, $k:expr) => {
            if N <= SMALL_N {
                k[$j] = p.rhs($t, &stage(y, h, $w, $k));
            } else {
                stage_into(&mut yt, y, h, $w, $k, nv);
                p.rhs_into($t, &yt, &mut k[$j]);
            }
        };
    }
    stage!(0, t + C[1] * h, [A[1][0]], [k1]);
    stage!(1, t + C[2] * h, [A[2][0], A[2][1]], [k1, &k[0]]);
    stage!(2, t + C[3] * h, [A[3][0], A[3][2]], [k1, &k[1]]);
    stage!(3, t + C[4] * h, [A[4][0], A[4][2], A[4][3]], [k1, &k[1], &k[2]]);
    stage!(4, t + C[5] * h, [A[5][0], A[5][3], A[5][4]], [k1, &k[2], &k[3]]);
    stage!(5, t + C[6] * h, [A[6][0], A[6][3], A[6][4], A[6][5]], [k1, &k[2], &k[3], &k[4]]);
    stage!(6, t + C[7] * h, [A[7][0], A[7][3], A[7][4], A[7][5], A[7][6]], [k1, &k[2], &k[3], &k[4], &k[5]]);
    stage!(
        7,
        t + C[8] * h,
        [A[8][0], A[8][3], A[8][4], A[8][5], A[8][6], A[8][7]],
        [k1, &k[2], &k[3], &k[4], &k[5], &k[6]]
    );
    stage!(
        8,
        t + C[9] * h,
        [A[9][0], A[9][3], A[9][4], A[9][5], A[9][6], A[9][7], A[9][8]],
        [k1, &k[2], &k[3], &k[4], &k[5], &k[6], &k[7]]
    );
    stage!(
        9,
        t + C[10] * h,
        [A[10][0], A[10][3], A[10][4], A[10][5], A[10][6], A[10][7], A[10][8], A[10][9]],
        [k1, &k[2], &k[3], &k[4], &k[5], &k[6], &k[7], &k[8]]
    );
    stage!(
        10,
        t_new,
        [A[11][0], A[11][3], A[11][4], A[11][5], A[11][6], A[11][7], A[11][8], A[11][9], A[11][10]],
        [k1, &k[2], &k[3], &k[4], &k[5], &k[6], &k[7], &k[8], &k[9]]
    );
    stage(
        y,
        h,
        [B[0], B[5], B[6], B[7], B[8], B[9], B[10], B[11]],
        [k1, &k[4], &k[5], &k[6], &k[7], &k[8], &k[9], &k[10]],
    )
}

x86_64_v3_kernel! {
    /// [`dense_kernel`] built for x86-64-v3 (see [`trial_x86_64_v3`]).
    #[allow(clippy::too_many_arguments)]
    fn dense_x86_64_v3<const N: usize, const M: usize, P: Problem<N, M>>(
        p: &P,
        t: f64,
        y: &[f64; N],
        k1: &[f64; N],
        h: f64,
        y_new: &[f64; N],
        k_new: &[f64; N],
        k: &[[f64; N]; 11],
        stats: &mut Stats,
    ) -> [[f64; N]; 8] {
        dense_kernel(p, t, y, k1, h, y_new, k_new, k, stats)
    }
}

/// The continuous extension of one accepted DOP853 step: three more stages
/// and the eight coefficient vectors.
#[inline(always)]
#[allow(clippy::too_many_arguments)]
fn dense_kernel<const N: usize, const M: usize, P: Problem<N, M>>(
    p: &P,
    t: f64,
    y: &[f64; N],
    k1: &[f64; N],
    h: f64,
    y_new: &[f64; N],
    k_new: &[f64; N],
    k: &[[f64; N]; 11],
    stats: &mut Stats,
) -> [[f64; N]; 8] {
    let mut x = [[0.0; N]; 3];
    let mut yt = [0.0; N];
    for i in 0..N {
        yt[i] = y[i]
            + h * (A[13][0] * k1[i]
                + A[13][6] * k[5][i]
                + A[13][7] * k[6][i]
                + A[13][8] * k[7][i]
                + A[13][9] * k[8][i]
                + A[13][10] * k[9][i]
                + A[13][11] * k[10][i]
                + A[13][12] * k_new[i]);
    }
    p.rhs_into(t + C[13] * h, &yt, &mut x[0]);
    for i in 0..N {
        yt[i] = y[i]
            + h * (A[14][0] * k1[i]
                + A[14][5] * k[4][i]
                + A[14][6] * k[5][i]
                + A[14][7] * k[6][i]
                + A[14][10] * k[9][i]
                + A[14][11] * k[10][i]
                + A[14][12] * k_new[i]
                + A[14][13] * x[0][i]);
    }
    p.rhs_into(t + C[14] * h, &yt, &mut x[1]);
    for i in 0..N {
        yt[i] = y[i]
            + h * (A[15][0] * k1[i]
                + A[15][5] * k[4][i]
                + A[15][6] * k[5][i]
                + A[15][7] * k[6][i]
                + A[15][8] * k[7][i]
                + A[15][12] * k_new[i]
                + A[15][13] * x[0][i]
                + A[15][14] * x[1][i]);
    }
    p.rhs_into(t + C[15] * h, &yt, &mut x[2]);
    stats.rhs_evals += 3;
    let mut r = [[0.0; N]; 8];
    for i in 0..N {
        let ydiff = y_new[i] - y[i];
        let bspl = h * k1[i] - ydiff;
        r[0][i] = y[i];
        r[1][i] = ydiff;
        r[2][i] = bspl;
        r[3][i] = ydiff - h * k_new[i] - bspl;
        r[4][i] = h
            * (D[0][0] * k1[i]
                + D[0][5] * k[4][i]
                + D[0][6] * k[5][i]
                + D[0][7] * k[6][i]
                + D[0][8] * k[7][i]
                + D[0][9] * k[8][i]
                + D[0][10] * k[9][i]
                + D[0][11] * k[10][i]
                + D[0][12] * k_new[i]
                + D[0][13] * x[0][i]
                + D[0][14] * x[1][i]
                + D[0][15] * x[2][i]);
        r[5][i] = h
            * (D[1][0] * k1[i]
                + D[1][5] * k[4][i]
                + D[1][6] * k[5][i]
                + D[1][7] * k[6][i]
                + D[1][8] * k[7][i]
                + D[1][9] * k[8][i]
                + D[1][10] * k[9][i]
                + D[1][11] * k[10][i]
                + D[1][12] * k_new[i]
                + D[1][13] * x[0][i]
                + D[1][14] * x[1][i]
                + D[1][15] * x[2][i]);
        r[6][i] = h
            * (D[2][0] * k1[i]
                + D[2][5] * k[4][i]
                + D[2][6] * k[5][i]
                + D[2][7] * k[6][i]
                + D[2][8] * k[7][i]
                + D[2][9] * k[8][i]
                + D[2][10] * k[9][i]
                + D[2][11] * k[10][i]
                + D[2][12] * k_new[i]
                + D[2][13] * x[0][i]
                + D[2][14] * x[1][i]
                + D[2][15] * x[2][i]);
        r[7][i] = h
            * (D[3][0] * k1[i]
                + D[3][5] * k[4][i]
                + D[3][6] * k[5][i]
                + D[3][7] * k[6][i]
                + D[3][8] * k[7][i]
                + D[3][9] * k[8][i]
                + D[3][10] * k[9][i]
                + D[3][11] * k[10][i]
                + D[3][12] * k_new[i]
                + D[3][13] * x[0][i]
                + D[3][14] * x[1][i]
                + D[3][15] * x[2][i]);
    }
    r
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Hairer's DOP853 error norm as one loop over the components (its
    /// definition, and this module's code before the loop was split).
    #[allow(clippy::too_many_arguments)]
    fn error_one_loop<const N: usize>(
        h: f64,
        k1: &[f64; N],
        k: &[[f64; N]; 11],
        y: &[f64; N],
        y_new: &[f64; N],
        atol: f64,
        rtol: f64,
        nd: usize,
    ) -> f64 {
        let (mut e5, mut e3) = (0.0, 0.0);
        for i in 0..nd {
            let sc = atol + rtol * y[i].abs().max(y_new[i].abs());
            let (mut a, mut b) = (E5[0] * k1[i], E3[0] * k1[i]);
            for s in 5..12 {
                a += E5[s] * k[s - 1][i];
                b += E3[s] * k[s - 1][i];
            }
            let (a, b) = (a / sc, b / sc);
            e5 += a * a;
            e3 += b * b;
        }
        let deno = e5 + 0.01 * e3;
        let deno = if deno > 0.0 { deno } else { 1.0 };
        h.abs() * e5 / (deno * nd as f64).sqrt()
    }

    fn check<const N: usize>(seed: u64) {
        // Pseudo-random stages and states over several decades.
        let mut s = seed;
        let mut next = || {
            s = s.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            let u = (s >> 11) as f64 / (1u64 << 53) as f64;
            (u - 0.5) * 10f64.powi(((s >> 3) % 7) as i32 - 3)
        };
        let mut arr = || std::array::from_fn::<f64, N, _>(|_| next());
        let (k1, y, y_new) = (arr(), arr(), arr());
        let k: [[f64; N]; 11] = std::array::from_fn(|_| arr());
        let h = next();
        let opts = IntegratorOptions { rtol: 1e-8, atol: 1e-10, ..Default::default() };
        for nd in 1..=N {
            let want = error_one_loop(h, &k1, &k, &y, &y_new, opts.atol, opts.rtol, nd);
            let got = error_kernel(h, &k1, &k, &y, &y_new, opts.atol, opts.rtol, nd);
            // Through the pair, on the instruction set `isa::wide` chose.
            let via = <Dop853 as Pair<N>>::error(h, &k1, &k, &k1, &y, &y_new, &opts, nd);
            assert_eq!(want.to_bits(), got.to_bits(), "N = {N}, nd = {nd}: {want:e} against {got:e}");
            assert_eq!(want.to_bits(), via.to_bits(), "N = {N}, nd = {nd} through Pair::error");
        }
    }

    #[test]
    fn the_split_error_norm_is_the_one_loop_norm_to_the_bit() {
        // The first min(N, 8) components are formed apart from the sum: the
        // walk's 6 states, the variational flow's 42 (6 in the norm), and
        // sizes around the split.
        for seed in 1..20 {
            check::<1>(seed);
            check::<6>(seed);
            check::<8>(seed);
            check::<9>(seed);
            check::<12>(seed);
            check::<42>(seed);
        }
    }
}
