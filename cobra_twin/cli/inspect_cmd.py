"""``cobra-twin inspect LOG``: what a log holds and what ingest could not read."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any, TextIO

from cobra_twin.cli._options import add_topic_map
from cobra_twin.errors import CobraTwinError, IngestError

_HELP = """\
Read a trial log (MCAP, ROS 2 bag folder, ROS 1 .bag, EuRoC folder) and print its
validation report: per topic the message count, rate, duration, gaps longer than three
periods, out-of-order and duplicate stamps, rows with NaN/inf, clock jumps and decode
failures; then what was lost (topic, count, time range, reason), the roles no topic
serves, and notes (topic substitutions, type-store fallbacks).

Exit status: 0 when the log was read, even partly; non-zero (3) only when a role named
with --require has no readable data or the path is no readable log at all."""


def register(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    p = sub.add_parser("inspect", help="print a log's validation report", description=_HELP,
                       formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("log", type=Path, help="log file or folder")
    add_topic_map(p)
    p.add_argument("--require", action="append", default=[], metavar="ROLE",
                   help="role that must be readable (repeatable, or comma-separated)")
    p.add_argument("--cache-dir", type=Path, default=None, metavar="DIR",
                   help="Parquet cache folder (a second inspect of the same log is fast)")
    p.add_argument("--json", action="store_true", help="print the report as one JSON object")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from cobra_twin.cli._progress import StageBar
    from cobra_twin.ingest import open_trial

    require = tuple(r.strip() for item in args.require for r in item.split(",") if r.strip())
    try:
        with StageBar(args.log.name, ("read",)) as bar:
            trial = open_trial(args.log, args.topic_map, require=require, cache_dir=args.cache_dir, progress=bar)
    except CobraTwinError:
        raise
    except Exception as err:  # never a traceback: a reader bug still gets one line
        first = str(err).splitlines()[0] if str(err) else ""
        raise IngestError(f"{args.log}: could not be read ({type(err).__name__}: {first})") from err
    doc = {"source": trial.source, "format": trial.format, "metadata": dict(trial.metadata),
           "roles": dict(trial.roles), **trial.report.to_dict()}
    if args.json:
        print(json.dumps(doc, default=str))
    else:
        print_report(doc, sys.stdout)
    return 0


def _table(rows: list[list[str]], out: TextIO) -> None:
    widths = [max(len(r[i]) for r in rows) for i in range(len(rows[0]))]
    for k, r in enumerate(rows):
        out.write("  ".join(c.ljust(w) if i == 0 else c.rjust(w)
                            for i, (c, w) in enumerate(zip(r, widths))).rstrip() + "\n")
        if k == 0:
            out.write("  ".join("-" * w for w in widths) + "\n")


def _t(v: Any) -> str:
    return "?" if v is None else f"{int(v) / 1e9:.3f}"


def print_report(doc: dict[str, Any], out: TextIO) -> None:
    """Human-readable form of the report dict (as ``--json`` prints it)."""
    out.write(f"{doc['source']}  ({doc['format']})\n")
    if doc["metadata"]:
        out.write("metadata: " + ", ".join(f"{k}={v}" for k, v in doc["metadata"].items()) + "\n")
    rows = [["topic", "type", "count", "rate_hz", "dur_s", "gaps", "ooo", "dup", "nan", "jumps",
             "failed", "role"]]
    role_of = {t: r for r, t in doc["roles"].items()}
    for s in doc["streams"].values():
        rows.append([s["topic"], s["msgtype"].split("/")[-1] or "?", str(s["count"]),
                     f"{s['rate_hz']:.1f}", f"{s['duration_s']:.1f}", str(s["n_gaps"]),
                     str(s["out_of_order"]), str(s["duplicates"]), str(s["non_finite"]),
                     str(s["clock_jumps"]), str(s["decode_failures"]), role_of.get(s["topic"], "")])
    _table(rows, out)
    if doc["losses"]:
        out.write("\nlost:\n")
        lrows = [["topic", "count", "from_s", "to_s", "reason"]]
        for l in doc["losses"]:
            lrows.append([l["topic"], "?" if l["count"] < 0 else str(l["count"]),
                          _t(l["t_first_ns"]), _t(l["t_last_ns"]), l["reason"]])
        _table(lrows, out)
    if doc["missing_roles"]:
        out.write(f"\nmissing roles: {', '.join(doc['missing_roles'])}\n")
    for n in doc["notes"]:
        out.write(f"note: {n}\n")
    out.write(_verdict(doc))


_DEFECTS = (("n_gaps", "gaps"), ("out_of_order", "out-of-order"), ("duplicates", "duplicate stamps"),
            ("non_finite", "non-finite values"), ("clock_jumps", "clock jumps"),
            ("decode_failures", "decode failures"))


def _verdict(doc: dict[str, Any]) -> str:
    """Closing line: OK, or which topics have which defects (missing roles are listed above)."""
    n, lost = len(doc["streams"]), len(doc["losses"])
    bad = []
    for s in doc["streams"].values():
        found = [f"{s[k]} {name}" for k, name in _DEFECTS if s.get(k)]
        if found:
            bad.append(f"{s['topic']} ({', '.join(found)})")
    if not bad and not lost:
        return f"\nOK: {n} topics, nothing lost, no defects\n"
    parts = [f"{lost} losses"] if lost else []
    if bad:
        parts.append(f"defects in {len(bad)} of {n} topics: " + "; ".join(bad))
    return "\nDEFECTS FOUND: " + "; ".join(parts) + "\n"
