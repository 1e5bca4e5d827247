"""``cobra-twin query [--catalog DIR] "SQL"``: SQL over a campaign's results catalog (DuckDB)."""

from __future__ import annotations

import argparse
import csv
import json
import math
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

_HELP = """\
Run SQL (DuckDB's dialect) over the results catalog that `cobra-twin campaign` writes. The
views: trials (one row per analysed trial, its headline figures and verdict), cycles (one row
per steady gait cycle and head source), failures (trials that could not be analysed, and why).
Columns carry their units (cot_elec_j_per_kg_m, com_advance_m, t_ns ...); trials and cycles
have terrain and gait. Example:

  cobra-twin query --catalog OUT "SELECT terrain, gait, avg(cot_elec_j_per_kg_m) FROM cycles GROUP BY ALL"

Prints a table; --json prints the rows as a JSON array of objects, --csv as CSV."""


def register(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    p = sub.add_parser("query", help="SQL over a campaign's results catalog", description=_HELP,
                       formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("sql", metavar="SQL", help="the query (views trials, cycles, failures)")
    p.add_argument("--catalog", type=Path, default=Path("."), metavar="DIR",
                   help="the catalog, or the campaign's --out folder holding catalog/ (default: this folder)")
    fmt = p.add_mutually_exclusive_group()
    fmt.add_argument("--json", action="store_true", help="print the rows as a JSON array of objects")
    fmt.add_argument("--csv", action="store_true", help="print the rows as CSV with a header line")
    p.set_defaults(func=run)


def _cell(v: Any) -> str:
    if v is None:
        return "NULL"
    if isinstance(v, float):
        return format(v, ".6g") if math.isfinite(v) else str(v)
    return str(v)


def print_table(columns: Sequence[str], rows: Sequence[Sequence[Any]]) -> None:
    """Aligned columns, numbers to the right; ``(n rows)`` under it."""
    cells = [[_cell(v) for v in r] for r in rows]
    widths = [max([len(c)] + [len(r[k]) for r in cells]) for k, c in enumerate(columns)]
    numeric = [all(isinstance(r[k], (int, float)) or r[k] is None for r in rows) and bool(rows)
               for k in range(len(columns))]

    def line(values: Sequence[str]) -> str:
        return "  ".join(v.rjust(w) if num else v.ljust(w)
                         for v, w, num in zip(values, widths, numeric, strict=True)).rstrip()

    print(line(list(columns)))
    print("  ".join("-" * w for w in widths))
    for r in cells:
        print(line(r))
    print(f"({len(rows)} row{'s' if len(rows) != 1 else ''})")


def run(args: argparse.Namespace) -> int:
    from cobra_twin.campaign.query import run_query
    from cobra_twin.jsonio import to_jsonable

    result = run_query(args.catalog, args.sql)
    if args.json:
        records = [dict(zip(result.columns, r, strict=True)) for r in result.rows]
        print(json.dumps(records, default=to_jsonable))
    elif args.csv:
        writer = csv.writer(sys.stdout, lineterminator="\n")
        writer.writerow(result.columns)
        writer.writerows(result.rows)
    else:
        print_table(result.columns, result.rows)
    return 0
