//! Fixed-point number formatting for the per-step text tables: the same
//! characters as `format!("{x:>width$.prec$}")`, without the standard
//! library's exact-decimal machinery (Grisu with its Dragon fallback) for
//! the common case. A table of 20,000 steps spent about a tenth of
//! `fmch simulate`'s time there.

/// `10^k` for `k` in `0..=MAX_PREC`, exact in `f64`.
const POW10: [f64; MAX_PREC + 1] = [1.0, 1e1, 1e2, 1e3, 1e4, 1e5, 1e6, 1e7, 1e8, 1e9];
/// Largest precision of the fast path.
const MAX_PREC: usize = 9;
/// `10^k` for `k` in `0..=MAX_PREC` as integers.
const POW10_INT: [u64; MAX_PREC + 1] =
    [1, 10, 100, 1000, 10_000, 100_000, 1_000_000, 10_000_000, 100_000_000, 1_000_000_000];

/// Appends `x` with `prec` decimals, right-aligned in `width` characters,
/// exactly as `write!(s, "{x:>width$.prec$}")` does (the test checks this
/// against the standard library), as bytes: a table is built in a byte
/// buffer and checked as UTF-8 once, not once per number.
///
/// Fast path: `x 10^prec = y + e` exactly (`y` rounded, `e` its error by a
/// fused multiply-add, as `10^prec` is exact); the digits are the integer
/// nearest to `y + e`, decided from the fractional part of `y` plus `e`.
/// Values that the fast path cannot decide safely go to the standard
/// library: non-finite, zero or negative values rounding to zero (the sign
/// of `-0.0`), magnitudes from `2^52 / 10^prec` on, and those within
/// `1e-6` of a rounding tie.
pub fn push_fixed(buf: &mut Vec<u8>, x: f64, width: usize, prec: usize) {
    match digits(x, prec) {
        Some((neg, n)) => push_digits(buf, neg, n, width, prec),
        None => buf.extend_from_slice(format!("{x:>width$.prec$}").as_bytes()),
    }
}

/// Appends `n`, right-aligned in `width` characters, as `write!(s,
/// "{n:>width$}")` does.
pub fn push_uint(buf: &mut Vec<u8>, n: u64, width: usize) {
    push_digits(buf, false, n, width, 0);
}

/// The two-digit strings `00` to `99`, for writing two digits per division.
const PAIRS: &[u8; 200] = b"0001020304050607080910111213141516171819\
2021222324252627282930313233343536373839\
4041424344454647484950515253545556575859\
6061626364656667686970717273747576777879\
8081828384858687888990919293949596979899";

/// Writes the last `count` decimal digits of `n` (with leading zeros)
/// before position `i` of `tmp`; returns the new start.
#[inline]
fn write_digits(tmp: &mut [u8; 40], mut i: usize, mut n: u64, mut count: usize) -> usize {
    while count >= 2 {
        let d = 2 * (n % 100) as usize;
        n /= 100;
        i -= 2;
        tmp[i..i + 2].copy_from_slice(&PAIRS[d..d + 2]);
        count -= 2;
    }
    if count == 1 {
        i -= 1;
        tmp[i] = b'0' + (n % 10) as u8;
    }
    i
}

/// Appends the decimal digits of `n` with a point before the last `prec`
/// (at least one digit before it), a leading `-` when `neg`, right-aligned
/// in `width` characters. `prec` is at most [`MAX_PREC`]. Two digits per
/// division by 100 (a tenth of `fmch simulate --steps 2000`'s table
/// formatting went to the digit loop).
fn push_digits(buf: &mut Vec<u8>, neg: bool, n: u64, width: usize, prec: usize) {
    let mut tmp = [0u8; 40];
    let mut i = tmp.len();
    let mut int = n;
    if prec > 0 {
        let p = POW10_INT[prec];
        i = write_digits(&mut tmp, i, n % p, prec);
        i -= 1;
        tmp[i] = b'.';
        int = n / p;
    }
    // The integer part, at least one digit.
    while int >= 100 {
        i = write_digits(&mut tmp, i, int % 100, 2);
        int /= 100;
    }
    i = write_digits(&mut tmp, i, int, if int >= 10 { 2 } else { 1 });
    if neg {
        i -= 1;
        tmp[i] = b'-';
    }
    let len = tmp.len() - i;
    buf.resize(buf.len() + width.saturating_sub(len), b' ');
    buf.extend_from_slice(&tmp[i..]);
}

/// The sign and the decimal digits (as an integer) of `x` rounded to `prec`
/// decimals, or `None` where the fast path does not decide it.
fn digits(x: f64, prec: usize) -> Option<(bool, u64)> {
    if prec > MAX_PREC || !x.is_finite() || x == 0.0 {
        return None;
    }
    let p = POW10[prec];
    let a = x.abs();
    let y = a * p;
    if y >= 4_503_599_627_370_496.0 {
        return None;
    }
    // a p = y + e exactly.
    let e = a.mul_add(p, -y);
    let floor = y.floor();
    let frac = (y - floor) + e;
    if (frac - 0.5).abs() < 1e-6 {
        return None;
    }
    let n = floor as u64 + u64::from(frac > 0.5);
    if n == 0 && x < 0.0 {
        return None;
    }
    Some((x < 0.0, n))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The fast path against the standard library's formatter (the
    /// reference), at every precision and width the tables use, on values
    /// spread over magnitudes 1e-8 .. 1e6 of both signs (a fixed
    /// pseudo-random sequence), on exact decimal ties and near-ties, and on
    /// zero, negative zero and non-finite values.
    #[test]
    fn fixed_matches_the_standard_formatter() {
        let mut state = 0x2545_f491_4f6c_dd1d_u64;
        let mut next = || {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            state
        };
        let mut values = vec![0.0, -0.0, f64::NAN, f64::INFINITY, -f64::INFINITY, 0.5, -0.5, 1.5, 2.5, 0.125, 0.375];
        values.extend([0.05, 0.15, 0.25, 0.35, 1.005, 2.675, 1e15, -1e15, 4.5e15, 123456.78905, 9.99995, -9.99995]);
        for _ in 0..200_000 {
            let r = next();
            let mantissa = (r >> 11) as f64 / (1u64 << 53) as f64;
            let exp = (next() % 15) as i32 - 8;
            let sign = if r & 1 == 1 { -1.0 } else { 1.0 };
            values.push(sign * mantissa * 10f64.powi(exp));
        }
        // Decimal ties and their neighbours, e.g. k.5 / 10^p.
        for k in 0..2000 {
            for p in &POW10[..5] {
                let t = (k as f64 + 0.5) / p;
                values.extend([t, -t, f64::from_bits(t.to_bits() + 1), f64::from_bits(t.to_bits() - 1)]);
            }
        }
        let mut fast = 0;
        for &x in &values {
            for prec in 0..=4 {
                for width in [0, 7, 12] {
                    let mut b = Vec::new();
                    push_fixed(&mut b, x, width, prec);
                    let s = String::from_utf8(b).expect("ASCII");
                    assert_eq!(s, format!("{x:>width$.prec$}"), "x = {x:e}, width {width}, prec {prec}");
                    fast += usize::from(digits(x, prec).is_some());
                }
            }
        }
        // The fast path is the one taken for most values (of these, the
        // negative ones below 10^-prec / 2 and the ties go to the standard
        // library: about a fifth).
        assert!(fast > values.len() * 15 * 3 / 4, "fast path taken {fast} times of {}", values.len() * 15);
    }

    /// The step numbers against the standard library's integer formatter.
    #[test]
    fn uint_matches_the_standard_formatter() {
        for n in [0u64, 1, 9, 10, 99, 100, 12_345, 99_999, 100_000, 1 << 40] {
            for width in [0, 5, 9] {
                let mut b = Vec::new();
                push_uint(&mut b, n, width);
                assert_eq!(String::from_utf8(b).expect("ASCII"), format!("{n:>width$}"));
            }
        }
    }
}
