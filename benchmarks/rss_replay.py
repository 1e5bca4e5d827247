"""Memory of the replay stage of ``analyze``: its peak RSS above its start, flat in the trial's length?

For each generated rigid trial (gait1 at 0.3 Hz, ``--lengths`` s, the files
``benchmarks/analyze_throughput.py --lengths`` generates into ``--work``, made here if missing),
a fresh interpreter pinned to one core runs ``cobra_twin.pipeline.analysis.analyze_trial`` up to
and through its replay stage (``pipeline.replay_stage.replay_stage``, wrapped from outside; the
analysis stops after it) and reports, around that one call:

- ``start_mb``: the RSS when the stage starts; ``peak_above_start_mb``: the peak RSS during the
  stage (``VmHWM``, reset at the stage's start through ``/proc/self/clear_refs``) above it;
- ``end_above_start_mb``: the RSS after the stage (the freed heap returned to the kernel as
  ``analyze`` does, ``pipeline.memory.release_freed``) above its start: what the stage leaves
  behind (the twin's run view and the gap);
- ``cpu_s``: the stage's CPU time (``time.process_time``), beside the replayed log seconds
  (``replay_rtf``), and a digest of the replay's figures (to hold runs of two versions against
  each other).

The summary: ``peak_slope_mb_per_log_s`` and ``end_slope_mb_per_log_s`` (least squares over the
lengths) beside the target ``SLOPE_TARGET_MB_PER_S`` (0.1 MB per log second: 10 MB from a 20 s
to a 120 s trial). Usage::

    python benchmarks/rss_replay.py [--lengths 20 60 120] [--work DIR]

The last line printed is one JSON object.
"""

from __future__ import annotations

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "NUMEXPR_NUM_THREADS"):
    os.environ[_var] = "1"

import argparse  # noqa: E402
import json  # noqa: E402
import subprocess  # noqa: E402
import sys  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402
from typing import Any  # noqa: E402

import numpy as np  # noqa: E402

from procmem import reset_peak, status_mb  # noqa: E402

HERE = Path(__file__).resolve().parent
SLOPE_TARGET_MB_PER_S = 0.1


class _StageDone(Exception):
    """Raised from the wrapped stage to end the analysis once the replay stage has been measured."""




def child(log: Path) -> dict[str, Any]:
    """The replay stage of ``log``'s analysis, measured in this (fresh) process."""
    os.sched_setaffinity(0, {0})
    import cv2

    cv2.setNumThreads(1)
    import cobra_twin.pipeline.analysis as analysis
    from cobra_twin.pipeline import AnalysisConfig
    from cobra_twin.pipeline.memory import release_freed

    stage = analysis.replay_stage
    out: dict[str, Any] = {"trial": log.stem}

    def measured(*args: Any, **kwargs: Any) -> Any:
        release_freed()
        reset_peak()  # VmHWM from the current RSS
        start = status_mb("VmRSS")
        c0 = time.process_time()
        outcome = stage(*args, **kwargs)
        cpu = time.process_time() - c0
        peak = status_mb("VmHWM")
        release_freed()
        end = status_mb("VmRSS")
        result = outcome.result
        if result is None:
            raise SystemExit(f"{log}: the replay {outcome.status}: {outcome.reason}")
        g = result.gap
        out.update({"log_s": round(result.hw.duration_s, 2), "start_mb": round(start, 1),
                    "peak_above_start_mb": round(peak - start, 1), "end_above_start_mb": round(end - start, 1),
                    "cpu_s": round(cpu, 3), "replay_rtf": round(result.hw.duration_s / cpu, 2),
                    "digest": {"advance_per_cycle_twin_m": g.advance_per_cycle_twin_m,
                               "joint_rms_deg": g.joint_rms_deg, "residual_lag_s": g.residual_lag_s,
                               "ape_rmse_m": g.path.ape_rmse_m, "n_cycles": g.n_cycles}})
        raise _StageDone

    analysis.replay_stage = measured
    try:
        analysis.analyze_trial(log, AnalysisConfig())
    except _StageDone:
        return out
    raise SystemExit(f"{log}: the analysis never reached its replay stage")


def _slope(x: list[float], y: list[float]) -> float:
    return float(np.polyfit(x, y, 1)[0]) if len(x) >= 2 else float("nan")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--lengths", type=float, nargs="+", default=[20.0, 60.0, 120.0], metavar="S")
    ap.add_argument("--work", type=Path, default=Path(tempfile.gettempdir()) / "cobra-twin-throughput",
                    help="where the generated trials are (shared with analyze_throughput.py)")
    ap.add_argument("--child", type=Path, help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.child is not None:
        print(json.dumps(child(args.child)))
        return 0
    sys.path.insert(0, str(HERE))
    from analyze_throughput import make_trials

    logs = make_trials(args.work, tuple(("rigid", float(s)) for s in args.lengths))
    rows = []
    for log in logs:
        done = subprocess.run([sys.executable, __file__, "--child", str(log)], check=True, capture_output=True,
                              text=True)
        rows.append(json.loads(done.stdout.strip().splitlines()[-1]))
    print(f"{'trial':<24}{'start MB':>10}{'peak-start':>12}{'end-start':>11}{'CPU s':>8}{'RTF':>7}")
    for r in rows:
        print(f"{r['trial']:<24}{r['start_mb']:>10.1f}{r['peak_above_start_mb']:>12.1f}"
              f"{r['end_above_start_mb']:>11.1f}{r['cpu_s']:>8.2f}{r['replay_rtf']:>7.1f}")
    x = [r["log_s"] for r in rows]
    summary = {"trials": rows,
               "peak_slope_mb_per_log_s": round(_slope(x, [r["peak_above_start_mb"] for r in rows]), 4),
               "end_slope_mb_per_log_s": round(_slope(x, [r["end_above_start_mb"] for r in rows]), 4),
               "slope_target_mb_per_log_s": SLOPE_TARGET_MB_PER_S}
    summary["peak_flat"] = summary["peak_slope_mb_per_log_s"] <= SLOPE_TARGET_MB_PER_S
    print(json.dumps(summary))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
