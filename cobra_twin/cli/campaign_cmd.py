"""``cobra-twin campaign DIR --out DIR``: every trial of a campaign analysed on Dask, into a catalog."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import TYPE_CHECKING, Any

from cobra_twin.cli._analysis import add_analysis_options, config_from
from cobra_twin.errors import ConfigError

if TYPE_CHECKING:
    from cobra_twin.campaign import CampaignResult
    from cobra_twin.locomotion import TerrainComparison

MAX_EXIT = 125  # exit codes above are the shell's

_HELP = """\
Analyse every trial under DIR (any format ingest reads; a campaign.yaml where present) as
one task per trial on dask.distributed: a LocalCluster of --workers processes by default, or
the cluster behind --scheduler tcp://HOST:PORT (its workers must see the same paths).
Progress (done, failed, remaining, ETA) and the Dask dashboard's address go to stderr.

Writes into --out: results/<trial_id>/ (the result folder `analyze` writes) and catalog/, a
Parquet dataset partitioned by terrain and gait: trials/ (one row per trial), cycles/ (one
row per steady gait cycle and head source), failures/ (trials that could not be analysed,
with the reason). Query it with `cobra-twin query --catalog OUT "SQL"`, or any Parquet reader.

Resumable: a trial whose input digest (its bytes), options and cobra-twin version match its
row in the catalog is skipped; --force analyses all again. One trial failing does not stop
the others; the exit code is the number of trials that failed (with --strict, failed plus
degraded), at most 125."""


def register(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    p = sub.add_parser("campaign", help="analyse every trial of a campaign on Dask, into a results catalog",
                       description=_HELP, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("dir", type=Path, metavar="DIR", help="folder of trials, or a campaign.yaml")
    p.add_argument("--out", type=Path, required=True, metavar="DIR", help="output folder (created)")
    p.add_argument("--scheduler", default=None, metavar="ADDR",
                   help="address of a running Dask scheduler (tcp://HOST:PORT); default: a local cluster")
    p.add_argument("--workers", type=int, default=None, metavar="N",
                   help="worker processes of the local cluster (default: one per core, at most one per trial)")
    p.add_argument("--force", action="store_true", help="analyse every trial again, even those current in the catalog")
    p.add_argument("--cache-dir", type=Path, default=None, metavar="DIR",
                   help="cache of ingested tables (Parquet) and of each log's VO result, seen by every worker "
                        "(default: none)")
    add_analysis_options(p)
    p.set_defaults(func=run)


def _check(args: argparse.Namespace) -> None:
    if args.scheduler is not None and args.workers is not None:
        raise ConfigError("--workers sizes the local cluster; with --scheduler the cluster's own workers run the "
                          "trials: drop one of the two")
    if args.workers is not None and args.workers < 1:
        raise ConfigError(f"--workers {args.workers}: give at least 1 worker process")


def summary(result: CampaignResult, comparisons: list[TerrainComparison]) -> dict[str, Any]:
    """The campaign's outcome as one JSON-ready object."""
    return {"terrain_comparison": [c.to_dict() for c in comparisons],"schema": "cobra-twin/campaign/1", "out": str(result.out), "catalog": str(result.catalog),
            "dashboard": result.dashboard, "n_workers": result.n_workers, "wall_s": result.wall_s,
            "tasks_s": result.tasks_s,
            "counts": {s: result.count(s) for s in ("ok", "skipped", "failed")},
            "trials": [{"trial_id": o.trial_id, "status": o.status, "kind": o.kind or None,
                        "reason": o.reason or None, "elapsed_s": o.elapsed_s, "peak_rss_mb": o.peak_rss_mb,
                        "worker": o.worker} for o in result.outcomes]}


def _print(result: CampaignResult, comparisons: list[TerrainComparison]) -> None:
    counts = ", ".join(f"{result.count(s)} {s}" for s in ("ok", "skipped", "failed"))
    print(f"{len(result.outcomes)} trial(s): {counts} on {result.n_workers} worker(s) in {result.wall_s:.1f} s")
    for o in result.failed:
        print(f"FAILED {o.trial_id}: {o.kind}: {o.reason}")
    degraded = [r["trial_id"] for r in result.tables.trials if r["degraded"]]
    if degraded:
        print(f"DEGRADED ({len(degraded)}): {', '.join(degraded)}")
    for c in comparisons:  # from the catalog's rows alone
        lo, hi = c.loss_ci
        print(f"{c.gait} at {c.freq_hz:g} Hz: {c.sand_advance_m:.3f} m per cycle on sand vs {c.rigid_advance_m:.3f} m "
              f"rigid, {100 * c.loss_fraction:.1f}% lost (95% CI {100 * lo:.1f} to {100 * hi:.1f}%, "
              f"{c.n_trials['rigid']}+{c.n_trials['sand']} trials)"
              + (f"; DEGRADED: rests on {', '.join(c.degraded_trials)}" if c.degraded_trials else ""))
    print(f"catalog: {result.catalog}  (cobra-twin query --catalog {result.catalog} \"SELECT * FROM trials\")")


def run(args: argparse.Namespace) -> int:
    from cobra_twin.campaign import CampaignOptions, run_campaign
    from cobra_twin.campaign.compare import catalog_comparisons
    from cobra_twin.jsonio import to_jsonable
    from cobra_twin.pipeline import check_cache_dir, check_out_dir

    _check(args)
    cfg = config_from(args)
    check_out_dir(args.out)
    check_cache_dir(args.cache_dir)
    result = run_campaign([args.dir], args.out, CampaignOptions(cfg, args.topic_map, args.cache_dir, args.force),
                          scheduler=args.scheduler, n_workers=args.workers)
    comparisons = catalog_comparisons(result.tables)
    if args.json:
        print(json.dumps(summary(result, comparisons), default=to_jsonable))
    else:
        _print(result, comparisons)
    bad = len(result.failed)
    if args.strict:
        bad += sum(bool(r["degraded"]) for r in result.tables.trials)
    if bad:
        print(f"cobra-twin campaign: {len(result.failed)} trial(s) failed"
              + (" (exit code counts degraded trials too: --strict)" if args.strict else ""), file=sys.stderr)
    return min(bad, MAX_EXIT)
