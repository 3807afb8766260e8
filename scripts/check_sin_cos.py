#!/usr/bin/env python3
"""Accuracy of the trunk angle's longer sine/cosine series.

`fmch_model::scalar::sin_cos_leaning` evaluates, for 1/8 <= |u| < 1/2,

    cos u = 1 + x C(x),   sin u = u + (u x) S(x),   x = u^2,

with C and S the Taylor coefficients (to u^14 and u^15) by Estrin's scheme.
This script repeats the same float64 operations in the same order with numpy
and measures the error in ulps against mpmath at 40 digits, at 40,000
evenly spaced and 40,000 random points of the range (both signs). It also
measures libm's (numpy's) sin and cos at 5,000 of them for comparison.

    python3 scripts/check_sin_cos.py      # needs numpy and mpmath

2026-12-22: cosine 0.71 ulp, sine 0.60 ulp at most; libm 0.50 / 0.51.
"""
import math

import mpmath
import numpy as np

mpmath.mp.dps = 40
f = np.float64
C = [f((-1) ** n) / f(math.factorial(2 * n)) for n in range(1, 8)]
S = [f((-1) ** n) / f(math.factorial(2 * n + 1)) for n in range(1, 8)]


def estrin(c, x):
    x2 = x * x
    x4 = x2 * x2
    return ((c[0] + c[1] * x) + x2 * (c[2] + c[3] * x)) + x4 * ((c[4] + c[5] * x) + x2 * c[6])


def sin_cos_leaning(u):
    u = f(u)
    x = u * u
    return u + (u * x) * estrin(S, x), f(1.0) + x * estrin(C, x)


def ulps(v, exact):
    return abs(float(mpmath.mpf(float(v)) - exact)) / float(np.spacing(abs(f(float(exact)))))


def main():
    rng = np.random.default_rng(1)
    us = np.concatenate([np.linspace(0.125, 0.5, 20001)[:-1], rng.uniform(0.125, 0.5, 20000)])
    us = np.concatenate([us, -us])
    worst = [0.0, 0.0, 0.0, 0.0]
    for i, u in enumerate(us):
        s, c = sin_cos_leaning(u)
        se, ce = mpmath.sin(mpmath.mpf(float(u))), mpmath.cos(mpmath.mpf(float(u)))
        worst[0] = max(worst[0], ulps(s, se))
        worst[1] = max(worst[1], ulps(c, ce))
        if i % 16 == 0:
            worst[2] = max(worst[2], ulps(np.sin(f(u)), se))
            worst[3] = max(worst[3], ulps(np.cos(f(u)), ce))
    print(f"{len(us)} points, 1/8 <= |u| < 1/2: series sine {worst[0]:.2f} ulp, cosine {worst[1]:.2f} ulp; "
          f"libm sine {worst[2]:.2f}, cosine {worst[3]:.2f} (at every 16th point)")


if __name__ == "__main__":
    main()
