"""Peak memory of the contacts stage of ``analyze``: is it flat in the trial's length? (issue 16,
"Must show" 3, the contacts stage's share).

For each trial (default: the throughput benchmark's gait1 rigid trials of 20, 60 and 120 s in
``--work``, as ``benchmarks/analyze_throughput.py --lengths 20 60 120`` generated them; this
script never generates or deletes them), a fresh interpreter pinned to one core opens the log
and runs the head estimator as ``analyze`` does (Parquet and VO caches in ``--cache``, so a
rerun skips VO), hands freed pages back (``pipeline.memory.release_freed``, as ``analyze`` does
before the stage), then runs the contacts stage alone
(:func:`cobra_twin.estimation.contacts.stage.infer_contacts`, fed the estimator's state) and
reports:

- ``peak_above_start_mb``: the stage's peak resident memory (``VmHWM``, reset through
  ``/proc/self/clear_refs`` at its start) above the RSS at its start;
- ``end_above_start_mb``: what it leaves resident (the contact estimate, after a trim);
- ``contacts_cpu_s`` and ``log_s_per_cpu_s`` of the stage (``time.process_time``);
- with ``--trace``, the largest live allocations at the stage's traced peak (``tracemalloc``,
  lines in this package), to stderr: what holds the memory.

The summary holds the slope of ``peak_above_start_mb`` over the log's length (least squares,
MB per log second) beside :data:`SLOPE_TARGET_MB_PER_S`, and its growth from the shortest to
the longest trial. Speeds and memory measured on a shared machine are noisy. The resident peak
also depends on what the allocator kept of the stages before (glibc keeps freed pages until a
trim): with VO read from the cache the estimator leaves a different heap than when it computes
VO, as ``analyze`` does, so ``analyze_throughput.py``'s per-stage table is the reference and
this script the quick, stage-only probe (the first run fills the cache and is the closer one).

Usage: ``python benchmarks/rss_contacts.py [--work DIR] [--lengths 20 60 120] [--logs LOG ...]
[--cache DIR] [--trace]``. The last line printed is one JSON object.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

from procmem import reset_peak, status_mb

#: the stage's peak above its start may grow at most this much per log second (MB/s)
SLOPE_TARGET_MB_PER_S = 0.1
#: allocations listed with --trace
TRACE_TOP = 10






def _trace_peak(run: Any) -> tuple[Any, list[str]]:
    """Run ``run()`` under tracemalloc; the live allocations (this package's lines) at its peak."""
    import tracemalloc

    tracemalloc.start(12)
    best: dict[str, Any] = {"mb": tracemalloc.get_traced_memory()[0] / 2**20 + 1.0, "snap": None}

    def hook(frame: Any, event: str, arg: Any) -> None:
        if event in ("return", "c_return"):
            mb = tracemalloc.get_traced_memory()[0] / 2**20
            if mb > best["mb"] + 1.0:  # a new peak by more than 1 MB: keep its snapshot
                best.update(mb=mb, snap=tracemalloc.take_snapshot())

    sys.setprofile(hook)
    try:
        out = run()
    finally:
        sys.setprofile(None)
        tracemalloc.stop()
    lines = []
    for st in (best["snap"].statistics("traceback")[:TRACE_TOP] if best["snap"] is not None else []):
        where = [f"{f.filename.split('/')[-1]}:{f.lineno}" for f in st.traceback if "cobra_twin" in f.filename]
        lines.append(f"{st.size / 2**20:8.2f} MB  {' <- '.join(reversed(where[-4:]))}")
    return out, lines


def child(log: Path, cache: Path, trace: bool) -> dict[str, Any]:
    """The contacts stage of one trial in this (fresh) process."""
    os.sched_setaffinity(0, {0})
    from cobra_twin.estimation.contacts.stage import ContactConfig, infer_contacts
    from cobra_twin.estimation.pipeline import EstimateConfig, estimate_trial
    from cobra_twin.ingest import open_trial
    from cobra_twin.model.spec import COBRA
    from cobra_twin.pipeline import AnalysisConfig
    from cobra_twin.pipeline.analysis import _freq_hint
    from cobra_twin.pipeline.memory import release_freed

    cfg = AnalysisConfig()
    trial = open_trial(log, cache_dir=cache)
    est = estimate_trial(trial, EstimateConfig(sensors=cfg.sensors, calibration=cfg.calibration), cache_dir=cache)
    hint = cfg.segment.freq_hz or _freq_hint(dict(trial.metadata))

    def run() -> Any:
        return infer_contacts(trial, ContactConfig(cfg.contact_method), COBRA, 1.0 / hint if hint else None, est)

    release_freed()
    start = status_mb("VmRSS")
    reset_peak()
    c0 = time.process_time()
    contacts = run()
    cpu_s = time.process_time() - c0
    peak = status_mb("VmHWM")
    release_freed()
    end = status_mb("VmRSS")
    log_s = float(contacts.t_s[-1] - contacts.t_s[0])
    out = {"trial": log.stem, "log_s": round(log_s, 1), "samples": int(len(contacts.t_s)),
           "start_mb": round(start, 1), "peak_above_start_mb": round(peak - start, 1),
           "end_above_start_mb": round(end - start, 1), "contacts_cpu_s": round(cpu_s, 3),
           "log_s_per_cpu_s": round(log_s / max(cpu_s, 1e-9), 1)}
    if trace:
        del contacts
        _, out["traced_peak_top"] = _trace_peak(run)
    return out


def slope(rows: list[dict[str, Any]], key: str) -> float:
    """Least-squares slope of ``key`` over the trials' lengths (MB per log second)."""
    x = np.array([r["log_s"] for r in rows], float)
    y = np.array([r[key] for r in rows], float)
    return float(np.polyfit(x, y, 1)[0]) if len(rows) > 1 else float("nan")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--work", type=Path, default=Path(tempfile.gettempdir()) / "cobra-twin-throughput",
                    help="folder of the throughput benchmark's trials (read only)")
    ap.add_argument("--lengths", type=int, nargs="+", default=[20, 60, 120], help="trial lengths (s) in --work")
    ap.add_argument("--logs", type=Path, nargs="*", default=None, help="these logs instead")
    ap.add_argument("--cache", type=Path, default=Path.home() / ".cache" / "cobra-twin" / "rss_contacts",
                    help="Parquet and VO cache (kept: a rerun skips VO)")
    ap.add_argument("--trace", action="store_true", help="also the largest allocations at the traced peak")
    ap.add_argument("--child", type=Path, help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.child is not None:
        print(json.dumps(child(args.child, args.cache, args.trace)))
        return 0
    logs = args.logs or [args.work / f"thr_gait1_rigid_{n}s.mcap" for n in args.lengths]
    missing = [str(p) for p in logs if not p.exists()]
    if missing:
        raise SystemExit(f"no trial {missing[0]}; generate the set with "
                         f"benchmarks/analyze_throughput.py --lengths {' '.join(map(str, args.lengths))}")
    args.cache.mkdir(parents=True, exist_ok=True)
    rows = []
    for log in logs:
        cmd = [sys.executable, __file__, "--child", str(log), "--cache", str(args.cache)]
        cmd += ["--trace"] if args.trace else []
        done = subprocess.run(cmd, check=True, capture_output=True, text=True)
        row = json.loads(done.stdout.strip().splitlines()[-1])
        for line in row.pop("traced_peak_top", []):
            print(f"{row['trial']}: {line}", file=sys.stderr)
        rows.append(row)
        print(json.dumps(row), file=sys.stderr)
    rows.sort(key=lambda r: r["log_s"])
    peak_slope = slope(rows, "peak_above_start_mb")
    summary = {
        "peak_above_start_mb_by_length": {f"{r['log_s']:.0f}s": r["peak_above_start_mb"] for r in rows},
        "end_above_start_mb_by_length": {f"{r['log_s']:.0f}s": r["end_above_start_mb"] for r in rows},
        "contacts_cpu_s_by_length": {f"{r['log_s']:.0f}s": r["contacts_cpu_s"] for r in rows},
        "peak_growth_mb": round(rows[-1]["peak_above_start_mb"] - rows[0]["peak_above_start_mb"], 1),
        "peak_slope_mb_per_log_s": round(peak_slope, 3),
        "end_slope_mb_per_log_s": round(slope(rows, "end_above_start_mb"), 3),
        "slope_target_mb_per_log_s": SLOPE_TARGET_MB_PER_S,
        "log_s_per_cpu_s_min": min(r["log_s_per_cpu_s"] for r in rows),
        "pass": bool(peak_slope <= SLOPE_TARGET_MB_PER_S),
        "rows": rows,
    }
    print(json.dumps(summary))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
