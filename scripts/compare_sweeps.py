#!/usr/bin/env python3
"""Compare two `fixed-points` sweep result folders of the same grid point by
point (e.g. main's `results/paper-table2` against a branch's).

    python3 scripts/compare_sweeps.py A B [--mult-tol 1e-6] [--big 100]

Joins `_points.parquet` of A and B on `point_id` and the converged rows of
the part files (one per gait) on `point_id` and the nearest gait state, and
reports:
  * points with a gait in A and none in B, and vice versa (ids listed);
  * points whose number of gaits changed;
  * stability verdict changes (`stable` of the point, and of matched gaits);
  * |delta| of the point's best multiplier (`best_max_nontrivial`) and of
    every multiplier of matched gaits (complex, in the files' order), max
    and 99th percentile, split by |lambda| <= `--big` (default 100) and
    above (outliers near a pole of the map are reported separately);
  * the largest relative difference of matched gait states (per component,
    relative to max(1, |z|)), max and 99th percentile;
  * `status` and `failure_reason` changes of points without a gait.

Exit code 0 when no point lost its gait, no verdict changed and every
multiplier with |lambda| <= big agrees to `--mult-tol` (default 1e-6);
1 otherwise. Needs `pip install pyarrow polars`.
"""

import argparse
import glob
import os
import sys

import polars as pl

STATE = ["y_h", "vx", "vy", "phi", "dphi"]
MULTS = [f"mult{k}_{p}" for k in range(1, 6) for p in ("re", "im")]


def load(folder: str) -> tuple[pl.DataFrame, pl.DataFrame]:
    points = pl.read_parquet(os.path.join(folder, "_points.parquet"))
    parts = sorted(glob.glob(os.path.join(folder, "part-*.parquet")))
    if not parts:
        sys.exit(f"{folder}: no part files")
    cols = ["point_id", "gait", "status", "seed", "stable", "max_nontrivial"] + STATE + MULTS
    rows = pl.concat([pl.read_parquet(p, columns=cols) for p in parts])
    gaits = rows.filter(pl.col("status") == "converged")
    return points, gaits


def quant(s: pl.Series) -> str:
    s = s.drop_nulls()
    if s.len() == 0:
        return "n = 0"
    return f"n = {s.len()}, max {s.max():.3g}, p99 {s.quantile(0.99, 'higher'):.3g}, median {s.median():.3g}"


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("a")
    ap.add_argument("b")
    ap.add_argument("--mult-tol", type=float, default=1e-6)
    ap.add_argument("--big", type=float, default=100.0)
    ap.add_argument("--list", type=int, default=20, help="ids listed at most per category")
    args = ap.parse_args()
    pa, ga = load(args.a)
    pb, gb = load(args.b)
    ok = True
    print(f"A = {args.a}\nB = {args.b}")
    if pa.height != pb.height:
        print(f"different point counts: {pa.height} vs {pb.height}")
        return 1
    j = pa.join(pb, on="point_id", suffix="_b")
    has_a = j["n_gaits"] > 0
    has_b = j["n_gaits_b"] > 0
    print(f"points {j.height}; with a gait: A {int(has_a.sum())}, B {int(has_b.sum())}; "
          f"stable: A {int((j['stable'] == True).sum())}, B {int((j['stable_b'] == True).sum())}; "  # noqa: E712
          f"several gaits: A {int((j['n_gaits'] > 1).sum())}, B {int((j['n_gaits_b'] > 1).sum())}")

    def ids(mask) -> str:
        v = j.filter(mask)["point_id"].to_list()
        return f"{len(v)}" + (f" {v[:args.list]}" + (" ..." if len(v) > args.list else "") if v else "")

    lost = has_a & ~has_b
    gained = ~has_a & has_b
    print(f"gait in A, none in B: {ids(lost)}")
    print(f"gait in B, none in A: {ids(gained)}")
    print(f"n_gaits changed (both > 0): {ids(has_a & has_b & (j['n_gaits'] != j['n_gaits_b']))}")
    verdict = has_a & has_b & (j["stable"] != j["stable_b"])
    print(f"point stability verdict changed: {ids(verdict)}")
    seed = has_a & has_b & (j["best_seed"] != j["best_seed_b"])
    print(f"best gait found from another seed kind: {ids(seed)}")
    if int(lost.sum()) > 0 or int(verdict.sum()) > 0:
        ok = False
    none = ~has_a & ~has_b
    print(f"no gait in either: {int(none.sum())}; status changed: "
          f"{ids(none & (j['status'] != j['status_b']))}; failure_reason changed: "
          f"{ids(none & (j['failure_reason'].fill_null('') != j['failure_reason_b'].fill_null('')))}")
    both = j.filter(has_a & has_b)
    d_best = (both["best_max_nontrivial"] - both["best_max_nontrivial_b"]).abs()
    small = both["best_max_nontrivial"].abs() <= args.big
    print(f"|d best_max_nontrivial|, |lambda| <= {args.big}: {quant(d_best.filter(small))}")
    print(f"|d best_max_nontrivial|, |lambda| >  {args.big}: {quant(d_best.filter(~small))}")

    # Gaits matched by nearest state within a point.
    za = ga.select(["point_id", "gait", "stable"] + STATE + MULTS)
    zb = gb.select(["point_id", "gait", "stable"] + STATE + MULTS)
    pairs = za.join(zb, on="point_id", suffix="_b")
    rel = [((pl.col(c) - pl.col(c + "_b")).abs()
            / pl.max_horizontal(pl.col(c).abs(), pl.col(c + "_b").abs(), pl.lit(1.0))) for c in STATE]
    pairs = pairs.with_columns(pl.max_horizontal(rel).alias("dz"))
    best = pairs.sort(["point_id", "gait", "dz"]).group_by(["point_id", "gait"], maintain_order=True).first()
    matched = best.filter(pl.col("dz") < 1e-4)
    unmatched_a = za.height - matched.height
    dmult = pl.max_horizontal([
        ((pl.col(f"mult{k}_re") - pl.col(f"mult{k}_re_b")) ** 2
         + (pl.col(f"mult{k}_im") - pl.col(f"mult{k}_im_b")) ** 2).sqrt() for k in range(1, 6)])
    mod = pl.max_horizontal([(pl.col(f"mult{k}_re") ** 2 + pl.col(f"mult{k}_im") ** 2).sqrt()
                             for k in range(1, 6)])
    matched = matched.with_columns(dmult.alias("dmult"), mod.alias("mod"))
    print(f"gait rows: A {za.height}, B {zb.height}; A's matched in B (|dz| < 1e-4): {matched.height}; "
          f"unmatched: {unmatched_a}")
    print(f"matched gait state |dz| (relative): {quant(matched['dz'])}")
    sm = matched.filter(pl.col("mod") <= args.big)
    bg = matched.filter(pl.col("mod") > args.big)
    print(f"matched gait |d multiplier| (max over 5), |lambda| <= {args.big}: {quant(sm['dmult'])}")
    print(f"matched gait |d multiplier| (max over 5), |lambda| >  {args.big}: {quant(bg['dmult'])}")
    if bg.height:
        rel_big = (bg["dmult"] / bg["mod"])
        print(f"   relative to |lambda|: {quant(rel_big)}")
    over = sm.filter(pl.col("dmult") > args.mult_tol)
    if over.height:
        ok = False
        print(f"multipliers differing by more than {args.mult_tol}: "
              f"{over.select(['point_id', 'gait', 'mod', 'dmult']).head(args.list).rows()}")
    gv = matched.filter(pl.col("stable") != pl.col("stable_b"))
    print(f"matched gait stability verdict changed: {gv.height} {gv['point_id'].to_list()[:args.list]}")
    if gv.height:
        ok = False
    print("OK" if ok else "DIFFERENCES")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
