#!/usr/bin/env python3
"""Regenerates the README's column tables from the schemas.

    cargo test --release -p fmch-sweep --lib -- --ignored print_markdown_tables --nocapture > /tmp/t.txt
    python3 scripts/regen_readme_tables.py /tmp/t.txt

The test `the_readme_tables_are_the_schemas` fails until the README matches.
"""
import sys

HEADINGS = [
    "#### Columns: `fixed-points`",
    "#### Columns: `_points.parquet`",
    "#### Columns: `survival`",
    "#### Columns: `basin`",
    "#### Columns: `_basins.parquet`",
]

tables, cur = [], []
for line in open(sys.argv[1]).read().splitlines():
    if line.startswith("|"):
        cur.append(line)
    elif cur:
        tables.append("\n".join(cur))
        cur = []
if cur:
    tables.append("\n".join(cur))
assert len(tables) == len(HEADINGS), f"{len(tables)} tables printed, {len(HEADINGS)} headings"
readme = open("README.md").read()
for heading, table in zip(HEADINGS, tables):
    i = readme.index(heading)
    j = readme.index("| column", i)
    end = j
    for line in readme[j:].split("\n"):
        if not line.startswith("|"):
            break
        end += len(line) + 1
    readme = readme[:j] + table + "\n" + readme[end:]
open("README.md", "w").write(readme)
