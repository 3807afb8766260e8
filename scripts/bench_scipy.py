#!/usr/bin/env python3
"""One Poincare step of the Table II gait with scipy, against the Rust tool.

An independent implementation of the step (mid-stance -> touchdown ->
takeoff -> mid-stance on the other leg, `docs/model.md`) with
`scipy.integrate.solve_ivp(method="DOP853")` and terminal, direction-filtered
event functions. It

1. takes the Table II fixed point (1 m/s) from `fmch fixed-point --json`,
2. steps it with scipy and with `fmch simulate --steps 1 --json` at the same
   tolerances and checks that both land on the same next section state and
   event times (exit status 1 if not),
3. times the scipy step (median of --repeats) and reads the Rust step's
   median from the criterion benchmark `poincare_step` (run here unless
   --no-cargo-bench), and prints the ratio,
4. and, for information, the ratio at matched accuracy: scipy at the
   loosest tolerance (rtol and atol scaled together down a ladder) whose
   next section state is at least as accurate as the Rust step's;
5. and the ratio timed interleaved (--interleave rounds, default 31): each
   round times a batch of scipy steps and then a run of the Rust cold step
   (`examples/step_loop N RTOL ATOL dop853 cold`, its start-up subtracted
   by a run of 0 steps), so that both are timed in the same state of the
   machine; its median ratio does not carry the drift between the
   criterion run and the scipy timings.

A benchmark, not part of CI (it needs numpy and scipy):

    pip install numpy scipy
    python3 scripts/bench_scipy.py            # builds target/release/fmch if missing
    python3 scripts/bench_scipy.py --no-cargo-bench   # reuse target/criterion estimates
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import statistics
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import scipy
from scipy.integrate import solve_ivp

REPO = Path(__file__).resolve().parent.parent
TARGET = Path(os.environ.get("CARGO_TARGET_DIR", REPO / "target"))

# (rtol, atol) pairs compared and timed.
TOLERANCES = [(1e-8, 1e-8), (1e-8, 1e-10)]
# Criterion groups of crates/fmch-model/benches/poincare_step.rs: the first
# trial step size from the previous step (warm) or from the field (cold).
# Their cases are named by rtol alone: the bench runs atol = rtol.
GROUP_WARM = "poincare_step_table2"
GROUP_COLD = "poincare_step_table2_cold"
REQUIRED_RATIO = 300.0
# Factors on scipy's rtol and atol for the matched-accuracy comparison.
LADDER = [1.0, 0.7, 0.5, 0.35, 0.25, 0.18, 0.125, 0.09, 0.0625, 0.03, 0.01]
NAMES = ["y_h", "vx", "vy", "phi", "dphi"]


class StepFailure(Exception):
    """A step that did not reach the next mid-stance (the reason, the phase)."""


class Walker:
    """The BTSLIP model with the FMCH hip and VBLA leg placement.

    State q = (x, y, phi, x', y', phi'): CoM position, trunk angle from the
    horizontal (upright pi/2) and rates. The hip sits r_h below the CoM on the
    trunk axis; feet are points on the ground y = 0.
    """

    def __init__(self, p: dict, y_h_min=0.5, trunk_max=1.0, t_max=5.0, h_max=0.05):
        if p["hip"] != "fmch" or p["leg"] != "vbla":
            raise SystemExit(f"only hip = fmch with leg = vbla is implemented here, not {p['hip']} / {p['leg']}")
        self.m, self.J, self.r_h, self.l0, self.g = p["m"], p["j"], p["r_h"], p["l0"], p["g"]
        self.K = p["k_n"] * self.m * self.g / self.l0
        self.c, self.psi0, self.mu = p["c"], p["psi0"], p["mu"]
        self.y_h_min, self.trunk_max, self.t_max, self.h_max = y_h_min, trunk_max, t_max, h_max

    # --- geometry and forces -------------------------------------------
    def hip(self, x, y, phi):
        return x - self.r_h * math.cos(phi), y - self.r_h * math.sin(phi)

    def leg(self, xh, yh, phi, foot):
        """Spring force F (compression > 0), FMCH torque on the trunk and the GRF."""
        dx = xh - foot
        l = math.hypot(dx, yh)
        F = self.K * (self.l0 - l)
        psi = math.atan2(yh, dx) - phi  # hip angle, wrapped to (-pi, pi]
        if psi > math.pi:
            psi -= 2 * math.pi
        elif psi <= -math.pi:
            psi += 2 * math.pi
        tau = self.c * F * (psi - self.psi0)
        # The leg is massless: its GRF has the spring force along the leg and
        # a normal part whose moment about the hip is tau.
        grf_x = F * dx / l + tau * yh / (l * l)
        grf_y = F * yh / l - tau * dx / (l * l)
        return F, tau, grf_x, grf_y

    def unloading(self, q, foot):
        """min(F, GRF_y): the leg leaves the ground where it reaches zero."""
        x, y, phi = q[0], q[1], q[2]
        xh, yh = self.hip(x, y, phi)
        F, _, _, gy = self.leg(xh, yh, phi, foot)
        return min(F, gy)

    def swing_dir(self, vx, vy):
        """VBLA (eq. 6): unit vector along O = (1 - mu) v_CoM + mu (0, -g)."""
        ox = (1 - self.mu) * vx
        oy = (1 - self.mu) * vy - self.mu * self.g
        n = math.hypot(ox, oy)
        return ox / n, oy / n

    def field(self, feet):
        m, J, r_h, g = self.m, self.J, self.r_h, self.g
        leg = self.leg

        def f(t, q):
            x, y, phi, vx, vy, dphi = q.tolist()
            s, c = math.sin(phi), math.cos(phi)
            xh, yh = x - r_h * c, y - r_h * s
            fx = fy = tq = 0.0
            for foot in feet:
                _, tau, gx, gy = leg(xh, yh, phi, foot)
                fx += gx
                fy += gy
                tq += tau
            return [vx, vy, dphi, fx / m, fy / m - g, (tq + r_h * (fx * s - fy * c)) / J]

        return f

    # --- events ----------------------------------------------------------
    @staticmethod
    def _event(fn, direction):
        fn.terminal = True
        fn.direction = direction
        return fn

    def events(self, phase, foot_a, foot_b):
        """Primary event (ends the phase normally) first, then the failures:
        unloading of the stance (SS) or leading (DS) leg, fall, trunk range,
        stall. All terminal; only the primary of SS2 is crossed upwards."""
        ev = self._event
        l0, r_h = self.l0, self.r_h
        if phase == "ss1":

            def touchdown(t, q):  # swing foot height y_h + l0 O_y/|O|
                _, oy = self.swing_dir(q[3], q[4])
                return q[1] - r_h * math.sin(q[2]) + l0 * oy

            primary, loaded = ev(touchdown, -1), foot_a
        elif phase == "ds":

            def takeoff(t, q):
                return self.unloading(q, foot_a)

            primary, loaded = ev(takeoff, -1), foot_b
        else:

            def midstance(t, q):  # x_h - x_B
                return q[0] - r_h * math.cos(q[2]) - foot_b

            primary, loaded = ev(midstance, +1), foot_b
        return [
            primary,
            ev(lambda t, q: self.unloading(q, loaded), -1),
            ev(lambda t, q: q[1] - r_h * math.sin(q[2]) - self.y_h_min, -1),
            ev(lambda t, q: self.trunk_max - abs(q[2] - math.pi / 2), -1),
            ev(lambda t, q: q[3], -1),
        ]

    FAILURES = {
        "ss1": [None, "flight", "fell", "trunk_out_of_range", "stalled"],
        "ds": [None, "leading_leg_liftoff", "fell", "trunk_out_of_range", "stalled"],
        "ss2": [None, "flight", "fell", "trunk_out_of_range", "stalled"],
    }

    def phase(self, name, t0, q0, feet, foot_a, foot_b, rtol, atol, all_events):
        evs = self.events(name, foot_a, foot_b)
        if not all_events:
            evs = evs[:1]
        sol = solve_ivp(
            self.field(feet),
            (t0, self.t_max),
            q0,
            method="DOP853",
            rtol=rtol,
            atol=atol,
            max_step=self.h_max,
            events=evs,
        )
        if sol.status == -1:
            raise StepFailure(f"{name}: integrator failure: {sol.message}")
        for k, te in enumerate(sol.t_events):
            if len(te):
                if k:
                    raise StepFailure(f"{name}: {self.FAILURES[name][k]} at t = {te[0]}")
                return te[0], sol.y_events[k][0], sol.nfev
        raise StepFailure(f"{name}: no mid-stance within t_max = {self.t_max} s")

    # --- one step ----------------------------------------------------------
    def step(self, z, rtol, atol, all_events=True):
        """Section state z = (y_h, x', y', phi, phi') with the stance foot A
        at x = 0 -> (next z relative to foot B, event times, rhs evaluations)."""
        y_h, vx, vy, phi, dphi = z
        q0 = np.array([self.r_h * math.cos(phi), y_h + self.r_h * math.sin(phi), phi, vx, vy, dphi])
        if self.events("ss1", 0.0, None)[0](0.0, q0) <= 0:
            raise StepFailure("swing_foot_below_ground")
        t_td, q_td, n1 = self.phase("ss1", 0.0, q0, (0.0,), 0.0, None, rtol, atol, all_events)
        # Leg B lands at rest length on the side VBLA points to.
        xh, yh = self.hip(*q_td[:3])
        ux, _ = self.swing_dir(q_td[3], q_td[4])
        foot_b = xh + math.copysign(math.sqrt(self.l0**2 - yh**2), ux)
        t_to, q_to, n2 = self.phase("ds", t_td, q_td, (0.0, foot_b), 0.0, foot_b, rtol, atol, all_events)
        t_end, q_end, n3 = self.phase("ss2", t_to, q_to, (foot_b,), 0.0, foot_b, rtol, atol, all_events)
        x, y, phi, vx, vy, dphi = q_end
        z_next = np.array([y - self.r_h * math.sin(phi), vx, vy, phi, dphi])
        return z_next, {"t_touchdown": t_td, "t_takeoff": t_to, "t_end": t_end, "foot_b": foot_b}, n1 + n2 + n3


# --- the Rust tool ------------------------------------------------------------
def fmch_binary(arg: str | None) -> str:
    if arg:
        return arg
    exe = TARGET / "release" / "fmch"
    if not exe.exists():
        print(f"building {exe} (cargo build --release -p fmch-cli) ...", flush=True)
        subprocess.run(["cargo", "build", "--release", "-p", "fmch-cli"], cwd=REPO, check=True)
    return str(exe)


def run_json_lines(cmd):
    out = subprocess.run(cmd, check=True, capture_output=True, text=True).stdout
    return [json.loads(line) for line in out.splitlines() if line.strip()]


def rust_fixed_point(exe):
    fp = json.loads(subprocess.run([exe, "fixed-point", "--json"], check=True, capture_output=True, text=True).stdout)
    if fp.get("status") != "converged":
        raise SystemExit(f"fmch fixed-point did not converge: {fp.get('status')} {fp.get('failure_reason')}")
    return np.array([fp["z"][k] for k in NAMES]), fp


def rust_step(exe, z, rtol, atol):
    flags = [f"--{k.replace('_', '-')}={v!r}" for k, v in zip(NAMES, z.tolist())]
    cmd = [exe, "simulate", "--steps", "1", "--json", f"--rtol={rtol!r}", f"--atol={atol!r}", *flags]
    lines = run_json_lines(cmd)
    step = next(o for o in lines if o.get("type") == "step")
    summary = next(o for o in lines if o.get("type") == "summary")
    if summary["outcome"] != "completed":
        raise SystemExit(f"fmch simulate did not complete the step: {summary}")
    # The start state must be the one passed (flags parsed exactly).
    start = np.array([summary["initial"][k] for k in NAMES])
    assert np.array_equal(start, z), (start, z)
    nxt = np.array([step["next"][k] for k in NAMES])
    times = {k: step[k] for k in ("t_touchdown", "t_takeoff", "t_end")}
    times["foot_b"] = step["step_length"]
    return nxt, times, summary["stats"]["rhs_evals"]


def criterion_median_ns(group, rtol, atol):
    # The bench's case ids: Rust's `{:e}` of rtol ("1e-8"), with
    # "_atol1e-10" when atol differs.
    case = rust_exp(rtol) if atol == rtol else f"{rust_exp(rtol)}_atol{rust_exp(atol)}"
    f = TARGET / "criterion" / group / case / "new" / "estimates.json"
    if not f.exists():
        return None, f
    return json.loads(f.read_text())["median"]["point_estimate"], f


def rust_exp(x: float) -> str:
    """Rust's `format!("{x:e}")` for the bench's tolerances (1e-8 -> "1e-8")."""
    mant, exp = f"{x:e}".split("e")
    mant = mant.rstrip("0").rstrip(".")
    return f"{mant}e{int(exp)}"


def machine():
    cpu = "unknown"
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    try:
        usable = len(os.sched_getaffinity(0))
    except AttributeError:
        usable = os.cpu_count()
    try:
        rustc = subprocess.run(["rustc", "--version"], capture_output=True, text=True).stdout.strip()
    except OSError:
        rustc = "rustc not found"
    return (
        f"machine: {cpu}, {os.cpu_count()} logical cores ({usable} usable), {platform.machine()}, {platform.system()}\n"
        f"versions: python {platform.python_version()}, numpy {np.__version__}, scipy {scipy.__version__}, {rustc}"
    )


# The interleaved timing: scipy steps per round (their median), and Rust
# cold steps per run of examples/step_loop (about 0.1 s).
INTERLEAVE_SCIPY = 21
INTERLEAVE_STEPS = 12000


def step_loop_binary() -> Path:
    """examples/step_loop, built in release mode (the flags of the environment)."""
    subprocess.run(["cargo", "build", "--release", "-q", "-p", "fmch-model", "--example", "step_loop"],
                   cwd=REPO, check=True)
    return TARGET / "release" / "examples" / "step_loop"


def rust_loop_seconds(loop: Path, rtol: float, atol: float) -> float:
    """Seconds per cold Rust step: a run of INTERLEAVE_STEPS steps less a run of 0 (start-up, the first step)."""
    def wall(n):
        t0 = time.perf_counter()
        subprocess.run([str(loop), str(n), repr(rtol), repr(atol), "dop853", "cold"], check=True,
                       stdout=subprocess.DEVNULL)
        return time.perf_counter() - t0
    return (wall(INTERLEAVE_STEPS) - wall(0)) / INTERLEAVE_STEPS


def median_time(fn, repeats):
    fn()  # warm-up
    ts = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        ts.append(time.perf_counter() - t0)
    return statistics.median(ts)


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--fmch", help="the fmch binary (default: target/release/fmch, built if missing)")
    ap.add_argument("--repeats", type=int, default=30, help="timed scipy steps per case (default 30)")
    ap.add_argument("--no-cargo-bench", action="store_true", help="reuse target/criterion estimates, do not run cargo bench")
    ap.add_argument("--bench-args", default="", help="extra criterion arguments, e.g. '--measurement-time 3'")
    ap.add_argument("--interleave", type=int, default=31,
                    help="rounds of the interleaved timing (scipy batch, then a Rust run; default 31, 0: skip)")
    args = ap.parse_args()
    if args.repeats < 1 or args.interleave < 0:
        ap.error(f"--repeats must be >= 1 and --interleave >= 0 (got {args.repeats} and {args.interleave})")

    print(machine())
    exe = fmch_binary(args.fmch)
    z_fp, fp = rust_fixed_point(exe)
    w = Walker(fp["params"])
    print(f"Table II fixed point at {fp['speed']} m/s from `fmch fixed-point --json`:")
    print("  z = (" + ", ".join(f"{k} {v:.12g}" for k, v in zip(NAMES, z_fp)) + ")")

    # --- agreement -----------------------------------------------------------
    # The paper's z0 is the state the criterion bench steps from.
    z0 = np.array([0.99, 1.0, 0.0, math.pi / 2, 0.0])
    ok = True
    # The Rust step's error from z0 at each tolerance, and the reference.
    rust_err, z0_ref = {}, None
    print("\nagreement, scipy DOP853 against `fmch simulate --steps 1` (Rust: its default pair, DOP853):")
    for label, z in (("fixed point", z_fp), ("paper z0", z0)):
        z_ref, t_ref, _ = w.step(z, 1e-12, 1e-12)
        for rtol, atol in TOLERANCES:
            tol = 100 * max(rtol, atol)
            zs, ts, nfev = w.step(z, rtol, atol)
            zr, tr, nrhs = rust_step(exe, z, rtol, atol)
            d = np.abs(zs - zr)
            dt = {k: abs(ts[k] - tr[k]) for k in tr}
            good = d.max() <= tol and max(dt.values()) <= tol
            ok &= good
            print(f"  {label}, rtol {rtol:g} atol {atol:g}: {'OK' if good else 'FAIL'} (tolerance {tol:g}; "
                  f"rhs evaluations scipy {nfev}, Rust {nrhs})")
            print("    |z_scipy - z_rust|: " + ", ".join(f"{k} {v:.1e}" for k, v in zip(NAMES, d)))
            print("    |t_scipy - t_rust|: " + ", ".join(f"{k} {v:.1e}" for k, v in dt.items()))
            print(f"    against scipy at 1e-12: max |z_scipy - ref| {np.abs(zs - z_ref).max():.1e}, "
                  f"max |z_rust - ref| {np.abs(zr - z_ref).max():.1e}")
            if label == "paper z0":
                rust_err[(rtol, atol)], z0_ref = np.abs(zr - z_ref).max(), z_ref
        if label == "fixed point":
            print(f"    event times (scipy, 1e-12): touchdown {t_ref['t_touchdown']:.9f} s, takeoff "
                  f"{t_ref['t_takeoff']:.9f} s, mid-stance {t_ref['t_end']:.9f} s; "
                  f"|P(z) - z| = {np.abs(z_ref - z_fp).max():.1e}")

    # --- timing -------------------------------------------------------------
    print(f"\ntiming: scipy median of {args.repeats} steps (perf_counter), from the paper's z0 as the bench")
    scipy_s = {}
    for rtol, atol in TOLERANCES:
        scipy_s[(rtol, atol)] = median_time(lambda: w.step(z0, rtol, atol), args.repeats)
        at_fp = median_time(lambda: w.step(z_fp, rtol, atol), args.repeats)
        primary = median_time(lambda: w.step(z0, rtol, atol, all_events=False), args.repeats)
        print(f"  rtol {rtol:g} atol {atol:g}: {scipy_s[(rtol, atol)] * 1e3:.2f} ms (at the fixed point "
              f"{at_fp * 1e3:.2f} ms; with the primary events only, no failure guards, {primary * 1e3:.2f} ms)")

    # --- matched accuracy ------------------------------------------------------
    # The issue's bar compares at the same tolerances. At the same tolerance
    # the two steps are not equally accurate, so this also times scipy at
    # the loosest tolerance (rtol and atol scaled together down a ladder)
    # whose next section state from z0 is at least as accurate as the Rust
    # step's. Information for the reader; the verdict stays the issue's.
    print(f"\nmatched accuracy: scipy with rtol and atol scaled by {', '.join(f'{f:g}' for f in LADDER)} until "
          "max |z_scipy - ref| <= the Rust step's (from z0)")
    matched = {}
    for rtol, atol in TOLERANCES:
        target = rust_err[(rtol, atol)]
        tried = []
        for f in LADDER:
            zs, _, _ = w.step(z0, rtol * f, atol * f)
            err = np.abs(zs - z0_ref).max()
            tried.append(f"{f:g}: {err:.1e}")
            if err <= target:
                t = median_time(lambda: w.step(z0, rtol * f, atol * f), args.repeats)
                matched[(rtol, atol)] = (f, err, t)
                break
        if (rtol, atol) in matched:
            f, err, t = matched[(rtol, atol)]
            print(f"  Rust at rtol {rtol:g} atol {atol:g} (error {target:.1e}): scipy at rtol {rtol * f:g} atol "
                  f"{atol * f:g} (error {err:.1e}) takes {t * 1e3:.2f} ms")
        else:
            print(f"  Rust at rtol {rtol:g} atol {atol:g} (error {target:.1e}): no scipy tolerance on the ladder was "
                  "as accurate")
        print(f"    scipy's error by factor: {'; '.join(tried)}")

    # --- interleaved --------------------------------------------------------
    interleaved = {}
    if args.interleave:
        loop = step_loop_binary()
        print(f"\ninterleaved: {args.interleave} rounds of a batch of {INTERLEAVE_SCIPY} scipy steps (median) and "
              f"`{loop.name} {INTERLEAVE_STEPS} RTOL ATOL dop853 cold` (wall time less a run of 0 steps), from z0")
        for rtol, atol in TOLERANCES:
            rounds = []
            for _ in range(args.interleave):
                s_t = median_time(lambda: w.step(z0, rtol, atol), INTERLEAVE_SCIPY)
                r_t = rust_loop_seconds(loop, rtol, atol)
                rounds.append((s_t, r_t, s_t / r_t))
            ratios = sorted(r for _, _, r in rounds)
            q = statistics.quantiles(ratios, n=4) if len(ratios) > 1 else [ratios[0]] * 3
            interleaved[(rtol, atol)] = statistics.median(ratios)
            print(f"  rtol {rtol:g} atol {atol:g}: scipy {statistics.median(s for s, _, _ in rounds) * 1e3:.2f} ms, "
                  f"Rust cold {statistics.median(r for _, r, _ in rounds) * 1e6:.2f} us (medians); ratio by round: "
                  f"median {interleaved[(rtol, atol)]:.0f}, quartiles {q[0]:.0f} / {q[2]:.0f}, "
                  f"range {ratios[0]:.0f}-{ratios[-1]:.0f}")

    if not args.no_cargo_bench:
        cmd = ["cargo", "bench", "-p", "fmch-model", "--bench", "poincare_step", "--",
               f"^{GROUP_WARM}(_cold)?/", "--noplot", *args.bench_args.split()]
        print("\nrunning " + " ".join(cmd), flush=True)
        started = time.time()
        subprocess.run(cmd, cwd=REPO, check=True)
    else:
        started = None

    missing = []
    rows = []
    for rtol, atol in TOLERANCES:
        # The bench names its cases "1e-8" (atol = rtol) and "1e-8_atol1e-10".
        (warm, fw), (cold, fc) = criterion_median_ns(GROUP_WARM, rtol, atol), criterion_median_ns(GROUP_COLD, rtol, atol)
        for v, f in ((warm, fw), (cold, fc)):
            if v is None:
                print(f"missing criterion estimate {f}")
                missing.append(f"rtol {rust_exp(rtol)} with atol {rust_exp(atol)} in {GROUP_WARM} and {GROUP_COLD}")
            elif started is not None and f.stat().st_mtime < started:
                print(f"warning: {f} is older than this run")
        rows.append((rtol, atol, warm, cold))

    print("\n" + machine())
    print(f"\n{'tolerance':<22} {'scipy [ms]':>10} {'Rust warm [us]':>15} {'Rust cold [us]':>15} {'ratio':>8}  "
          f">= {REQUIRED_RATIO:g}   {'scipy matched [ms]':>18} {'ratio':>6} {'interleaved':>12}")
    for rtol, atol, warm, cold in rows:
        s = scipy_s[(rtol, atol)]
        rust = cold if cold is not None else warm
        fmt = lambda v: f"{v / 1e3:.2f}" if v is not None else "n/a"
        ratio = s * 1e9 / rust if rust else None
        ratio_s = f"{ratio:.0f}" if ratio else "n/a"
        verdict = ("yes" if ratio >= REQUIRED_RATIO else "NO") if ratio else "n/a"
        m = matched.get((rtol, atol))
        m_ms = f"{m[2] * 1e3:.2f}" if m else "n/a"
        m_ratio = f"{m[2] * 1e9 / rust:.0f}" if m and rust else "n/a"
        il = interleaved.get((rtol, atol))
        il_s = f"{il:.0f}" if il else "n/a"
        print(f"rtol {rtol:g} atol {atol:<8g} {s * 1e3:>10.2f} {fmt(warm):>15} {fmt(cold):>15} {ratio_s:>8}  {verdict:<6}"
              f" {m_ms:>18} {m_ratio:>6} {il_s:>12}")
    print("ratio = scipy / Rust cold (both choose the first step size from the field; warm starts from the "
          "previous step's size); the verdict is at the same tolerances, as the issue asks; 'matched' is scipy at "
          "the loosest tolerance on the ladder that is as accurate as the Rust step (above); 'interleaved' is the "
          "median over rounds of scipy and the Rust cold step timed one after the other, at the same tolerance")
    if missing:
        print("benchmark cases needed in crates/fmch-model/benches/poincare_step.rs: " + "; ".join(missing))
    if not ok:
        print("\nFAIL: scipy and Rust do not land on the same next section state")
        sys.exit(1)


if __name__ == "__main__":
    main()
