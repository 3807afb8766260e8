#!/usr/bin/env python3
"""Query a sweep's result folder (all shards together) with DuckDB or polars.

    python3 scripts/query_results.py results/paper-table2            # DuckDB
    python3 scripts/query_results.py results/paper-table2 --polars

Counts are of points, not rows: a `fixed-points` part file has one row per
point *and gait*, so the per-point numbers come from `_points.parquet` (one
row per point, written when every part is done) or, while a sweep still
runs, from the parts with `count(DISTINCT point_id)`. Survival tables have
one row per point. Temporary files of a running sweep end in `.tmp` and are
not matched by the glob.

The same in the DuckDB shell:

    -- points and stable points by controller and speed
    SELECT hip, speed, count(*) AS points, count(*) FILTER (WHERE stable) AS stable,
           min(best_max_nontrivial) AS best_max_multiplier
    FROM 'results/paper-table2/_points.parquet'
    GROUP BY hip, speed ORDER BY hip, speed;

    -- why points without a gait have none
    SELECT coalesce(failure_reason, status) AS reason, count(*) AS n
    FROM 'results/paper-table2/_points.parquet'
    WHERE n_gaits = 0 GROUP BY reason ORDER BY n DESC;

    -- the spec of the results (key-value metadata of any part)
    SELECT key, value FROM parquet_kv_metadata('results/paper-table2/part-*.parquet')
    WHERE key = 'fmch.spec_hash';

pandas: pd.read_parquet("results/paper-table2") reads the parts (names
starting with `_` are skipped). polars: pl.read_parquet on the glob
`part-*.parquet`, not the folder. MATLAB: parquetread on each file.
"""

import argparse
import os
import sys

POINTS_SQL = """
SELECT hip, speed, count(*) AS points, count(*) FILTER (WHERE stable) AS stable,
       min(best_max_nontrivial) AS best_max_multiplier
FROM read_parquet('{src}') GROUP BY hip, speed ORDER BY hip, speed
"""
# A folder without _points.parquet (a sweep still running, or shards not yet
# merged): one row per point from the parts.
PARTS_SQL = """
WITH p AS (
  SELECT point_id, any_value(hip) AS hip, any_value(speed) AS speed,
         bool_or(coalesce(stable, false)) AS stable, bool_or(status = 'converged') AS gait,
         min(max_nontrivial) AS best_max_nontrivial,
         any_value(coalesce(failure_reason, status)) AS reason
  FROM read_parquet('{src}') GROUP BY point_id)
SELECT hip, speed, count(*) AS points, count(*) FILTER (WHERE stable) AS stable,
       min(best_max_nontrivial) AS best_max_multiplier
FROM p GROUP BY hip, speed ORDER BY hip, speed
"""


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("folder", help="results/<sweep name>")
    ap.add_argument("--polars", action="store_true", help="use polars instead of DuckDB")
    args = ap.parse_args()
    folder = args.folder.rstrip("/")
    glob = f"{folder}/part-*.parquet"
    points = f"{folder}/_points.parquet"
    has_points = os.path.exists(points)
    if args.polars:
        import polars as pl

        df = pl.scan_parquet(glob)
        if "stable" not in df.collect_schema().names():  # survival: one row per point
            print(df.group_by("hip", "speed").agg(pl.len().alias("points"),
                                                  pl.col("steps_survived").mean().alias("mean_steps"))
                  .sort("hip", "speed").collect())
            return 0
        if has_points:
            p = pl.scan_parquet(points)
        else:
            p = df.group_by("point_id").agg(
                pl.col("hip").first(), pl.col("speed").first(),
                pl.col("stable").fill_null(False).any().alias("stable"),
                (pl.col("status") == "converged").any().alias("gait"),
                pl.coalesce("failure_reason", "status").first().alias("failure_reason"),
            ).with_columns(pl.when(pl.col("gait")).then(1).otherwise(0).alias("n_gaits"))
        print(p.group_by("hip", "speed")
              .agg(pl.len().alias("points"), pl.col("stable").fill_null(False).sum().alias("stable"))
              .sort("hip", "speed").collect())
        print(p.filter(pl.col("n_gaits") == 0).group_by("failure_reason")
              .agg(pl.len().alias("n")).sort("n", descending=True).collect())
    else:
        import duckdb

        con = duckdb.connect()
        cols = [r[0] for r in con.execute(f"DESCRIBE SELECT * FROM read_parquet('{glob}')").fetchall()]
        if "stable" not in cols:  # survival sweeps: one row per point
            print(con.sql(f"SELECT hip, speed, count(*) AS points, avg(steps_survived) AS mean_steps "
                          f"FROM read_parquet('{glob}') GROUP BY hip, speed ORDER BY hip, speed"))
            print(con.sql(f"SELECT coalesce(failure_reason, status) AS reason, count(*) AS n "
                          f"FROM read_parquet('{glob}') GROUP BY reason ORDER BY n DESC"))
            return 0
        if has_points:
            print(con.sql(POINTS_SQL.format(src=points)))
            print(con.sql(f"SELECT coalesce(failure_reason, status) AS reason, count(*) AS n "
                          f"FROM read_parquet('{points}') WHERE n_gaits = 0 GROUP BY reason ORDER BY n DESC"))
        else:
            print(con.sql(PARTS_SQL.format(src=glob)))
    return 0


if __name__ == "__main__":
    sys.exit(main())
