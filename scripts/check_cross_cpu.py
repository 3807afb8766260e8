#!/usr/bin/env python3
"""Does a sweep give the same table on another kind of x86-64 processor?

Runs `fmch sweep SPEC` natively and under qemu-user emulating an older
processor (default `Nehalem`: no AVX, so neither the integrator's x86-64-v3
kernels, faer's AVX2/FMA path nor glibc's FMA libm run), then compares the
two results folders: byte for byte, and where they differ, column by column
(the largest absolute and relative difference of each float column, and
whether every non-float column, statuses and verdicts included, is equal).

Needs `qemu-x86_64` (Debian: `apt-get install qemu-user`) and pyarrow. Not
part of CI. README, Reproducibility, has what it found on 2026-12-22.

    python3 scripts/check_cross_cpu.py                      # the built-in 8-point spec
    python3 scripts/check_cross_cpu.py --spec sweeps/fmch-vs-linear.toml --cpu Haswell
"""

import argparse
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent

# The spec of fmch-cli's tests/sweep.rs `the_portable_and_the_wide_kernels_*`:
# 8 points, 4 gaits and 4 failures, a second in emulation.
SMALL = """
name = "cross"
analysis = "fixed-points"
hips = ["fmch", "linear"]
[[axis]]
name = "psi0"
values = [0.0, 0.05]
[[axis]]
name = "speed"
values = [0.9, 1.1]
"""


def run(cmd, out):
    r = subprocess.run(cmd + ["--out", str(out), "--threads", "1", "--no-plots"], capture_output=True, text=True)
    if r.returncode != 0:
        sys.exit(f"{' '.join(cmd)} failed ({r.returncode}):\n{r.stderr}")
    return r.stdout.strip().splitlines()[0]


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--spec", help="sweep spec (default: a built-in 8-point fixed-points spec)")
    ap.add_argument("--cpu", default="Nehalem", help="qemu CPU model (qemu-x86_64 -cpu help), default Nehalem")
    ap.add_argument("--fmch", default=str(REPO / "target/release/fmch"), help="the fmch binary")
    args = ap.parse_args()
    qemu = shutil.which("qemu-x86_64")
    if not qemu:
        sys.exit("qemu-x86_64 not found (Debian: apt-get install qemu-user)")
    if not Path(args.fmch).is_file():
        sys.exit(f"{args.fmch} not found: cargo build --release -p fmch-cli")
    try:
        import pyarrow.parquet as pq
    except ImportError:
        sys.exit("pyarrow is needed: pip install pyarrow")
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        spec = Path(args.spec) if args.spec else tmp / "cross.toml"
        if not args.spec:
            spec.write_text(SMALL)
        native = run([args.fmch, "sweep", str(spec)], tmp / "native")
        emulated = run([qemu, "-cpu", args.cpu, args.fmch, "sweep", str(spec)], tmp / "emulated")
        print(f"native:        {native}\nqemu -cpu {args.cpu}: {emulated}")
        (name,) = [p.name for p in (tmp / "native").iterdir()]
        a_dir, b_dir = tmp / "native" / name, tmp / "emulated" / name
        files = sorted(p.name for p in a_dir.glob("*.parquet"))
        same = True
        for f in files:
            a_bytes, b_bytes = (a_dir / f).read_bytes(), (b_dir / f).read_bytes()
            if a_bytes == b_bytes:
                print(f"{f}: byte for byte the same")
                continue
            same = False
            a, b = pq.read_table(a_dir / f), pq.read_table(b_dir / f)
            print(f"{f}: differs ({a.num_rows} rows)")
            for c in a.column_names:
                x, y = a.column(c).to_pylist(), b.column(c).to_pylist()
                if x == y:
                    continue
                floats = [(p, q) for p, q in zip(x, y) if isinstance(p, float) and isinstance(q, float)]
                rest_equal = all(p == q for p, q in zip(x, y) if not (isinstance(p, float) and isinstance(q, float)))
                diffs = [(abs(p - q), abs(p - q) / max(abs(p), abs(q))) for p, q in floats if p == p and p != q]
                nan_mismatch = sum((p != p) != (q != q) for p, q in floats)
                if diffs:
                    print(f"  {c}: {len(diffs)} values differ, max abs {max(d[0] for d in diffs):.2e}, "
                          f"max rel {max(d[1] for d in diffs):.2e}")
                if not rest_equal or nan_mismatch:
                    print(f"  {c}: NON-FLOAT VALUES OR NULLS DIFFER")
        print("verdict: the same bytes" if same else "verdict: the files differ (above)")


if __name__ == "__main__":
    main()
