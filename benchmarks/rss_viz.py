"""Peak RSS of the recording (``trial.rrd``) and the report (``report.html``) stages, by trial length.

For each log (default: the throughput benchmark's rigid trials of 20, 60 and 120 s in
``--work``, read only), the log is analysed once into ``--results/<trial>`` (``analyze
--no-report --no-recording``; kept and reused), then a fresh interpreter per stage and trial:

- imports what ``analyze`` has imported by then (OpenCV, matplotlib, the pipeline), opens the
  log's image index as the analysis does (the recording takes its images from it), frees the
  rest and trims the heap (``pipeline.memory.release_freed``);
- resets ``VmHWM`` (``/proc/self/clear_refs``) and runs the stage as ``pipeline.job`` does:
  ``viewer.write_recording(folder, log, image_index=...)`` or ``reports.html.write_trial_report``;
- reports the stage's peak above its start (``peak_above_start_mb``), what it leaves resident
  (``end_above_start_mb``) and its CPU time, beside a same-process reference: reading every
  Parquet table of the folder whole with ``pandas.read_parquet`` after the stage, its imports
  paid first (``ref_read_all_cpu_s``, ``ref_read_all_peak_mb``: what reading the tables whole
  costs), and the stage's CPU over it (``cpu_over_ref``).

The summary holds, per stage, the least-squares slope of the peak over the log's length
(MB per log second) beside the target (0.1 MB/s: flat), and the growth from the shortest to
the longest trial (target ~10 MB). The last line printed is one JSON object.

Usage: ``python benchmarks/rss_viz.py [--work DIR] [--results DIR] [--logs LOG ...]``.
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

from procmem import reset_peak, status_mb

STAGES = ("recording", "report")
SLOPE_TARGET_MB_PER_S = 0.1
GROWTH_TARGET_MB = 10.0
DEFAULT_LENGTHS_S = (20, 60, 120)






def _ref_read_all(folder: Path) -> tuple[float, float]:
    """CPU s and peak MB above start of reading every Parquet table of ``folder`` whole."""
    import pandas as pd

    from cobra_twin.pipeline.memory import release_freed

    tables = sorted(folder.glob("*.parquet"))
    for p in tables[:1]:
        pd.read_parquet(p)  # its imports paid before the clock starts
    release_freed()
    start = status_mb("VmRSS")
    reset_peak()
    t0 = time.process_time()
    for p in tables:
        pd.read_parquet(p)
    cpu = time.process_time() - t0
    peak = status_mb("VmHWM") - start
    release_freed()
    return cpu, peak


def child(stage: str, folder: Path, log: Path) -> dict[str, Any]:
    """One stage on one result folder in this (fresh) process."""
    import gc

    import cv2  # noqa: F401  (imported by the analysis before the stage, as in analyze)
    import matplotlib

    matplotlib.use("Agg")
    import cobra_twin.pipeline  # noqa: F401
    from cobra_twin.ingest import open_trial
    from cobra_twin.pipeline.memory import release_freed

    images = None
    if stage == "recording":
        trial = open_trial(log)
        images = trial.images
        del trial
        if images is not None:
            images.close()  # reopened on the first frame, as analyze leaves it
    gc.collect()
    release_freed()
    start = status_mb("VmRSS")
    reset_peak()
    t0 = time.process_time()
    with tempfile.TemporaryDirectory(prefix="rss-viz-") as tmp:
        if stage == "recording":
            from cobra_twin.viewer import write_recording

            s = write_recording(folder, log, image_index=images, out=Path(tmp) / "trial.rrd")
            out: dict[str, Any] = {"entities": len(s.rows), "rows": sum(s.rows.values()), "n_images": s.n_images,
                                   "rrd_bytes": s.n_bytes}
        else:
            import shutil

            from cobra_twin.reports.html import write_trial_report

            copy = Path(shutil.copytree(folder, Path(tmp) / folder.name))
            out = {"html_bytes": write_trial_report(copy).stat().st_size}
    cpu = time.process_time() - t0
    peak = status_mb("VmHWM") - start
    release_freed()
    out.update(stage=stage, trial=folder.name, start_mb=round(start, 1), peak_above_start_mb=round(peak, 1),
               end_above_start_mb=round(status_mb("VmRSS") - start, 1), cpu_s=round(cpu, 3))
    ref_cpu, ref_peak = _ref_read_all(folder)
    out.update(ref_read_all_cpu_s=round(ref_cpu, 3), ref_read_all_peak_mb=round(ref_peak, 1),
               cpu_over_ref=round(cpu / ref_cpu, 2) if ref_cpu > 0 else None)
    return out


def result_folder(log: Path, results: Path) -> tuple[Path, float]:
    """``log`` analysed once into ``results`` (reused); the folder and the log's length (s)."""
    out = results / log.stem
    folder = out / log.stem
    if not (folder / ".complete").exists():
        print(f"analysing {log} into {out} (once)", file=sys.stderr)
        subprocess.run([sys.executable, "-m", "cobra_twin", "analyze", str(log), "--out", str(out), "--no-report",
                        "--no-recording"], check=True, capture_output=True, text=True)
    import pyarrow.parquet as pq

    metrics = json.loads((folder / "metrics.json").read_text(encoding="utf-8"))
    source = metrics["locomotion"]["pose_source"]
    t = pq.read_table(folder / f"run_{source}.parquet", columns=["t_ns"]).column("t_ns").to_numpy()
    return folder, float(t[-1] - t[0]) * 1e-9


def run_child(stage: str, folder: Path, log: Path) -> dict[str, Any]:
    cmd = [sys.executable, __file__, "--child", stage, str(folder), str(log)]
    done = subprocess.run(cmd, check=True, capture_output=True, text=True)
    result: dict[str, Any] = json.loads(done.stdout.strip().splitlines()[-1])
    return result


def summary(rows: list[dict[str, Any]]) -> dict[str, Any]:
    """Per stage: peak by length, least-squares slope (MB per log s), growth shortest -> longest."""
    import numpy as np

    out: dict[str, Any] = {}
    for stage in STAGES:
        part = sorted((r for r in rows if r["stage"] == stage), key=lambda r: r["log_s"])
        x = np.array([r["log_s"] for r in part], float)
        y = np.array([r["peak_above_start_mb"] for r in part], float)
        out[stage] = {
            "peak_above_start_mb_by_length": {f"{r['log_s']:.0f}s": r["peak_above_start_mb"] for r in part},
            "end_above_start_mb_by_length": {f"{r['log_s']:.0f}s": r["end_above_start_mb"] for r in part},
            "cpu_s_by_length": {f"{r['log_s']:.0f}s": r["cpu_s"] for r in part},
            "peak_slope_mb_per_log_s": round(float(np.polyfit(x, y, 1)[0]), 3) if np.unique(x).size >= 2 else None,
            "peak_growth_mb": round(float(y[-1] - y[0]), 1) if len(y) else None,
        }
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--work", type=Path, default=Path(tempfile.gettempdir()) / "cobra-twin-throughput",
                    help="folder of the throughput benchmark's trials (read, never changed)")
    ap.add_argument("--results", type=Path, default=Path(tempfile.gettempdir()) / "cobra-twin-rss-viz",
                    help="where the trials are analysed once (kept, reused)")
    ap.add_argument("--logs", type=Path, nargs="*", default=None, help="these logs instead of its rigid trials")
    ap.add_argument("--child", nargs=3, metavar=("STAGE", "FOLDER", "LOG"), help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.child is not None:
        stage, folder, log = args.child
        print(json.dumps(child(stage, Path(folder), Path(log))))
        return 0
    logs = args.logs or [args.work / f"thr_gait1_rigid_{s}s.mcap" for s in DEFAULT_LENGTHS_S]
    missing = [str(p) for p in logs if not p.exists()]
    if missing:
        raise SystemExit(f"no such log {missing[0]}; run benchmarks/analyze_throughput.py --lengths 20 60 120 "
                         f"once to generate the trials, or give --logs")
    rows = []
    for log in logs:
        folder, log_s = result_folder(log, args.results)
        for stage in STAGES:
            row = run_child(stage, folder, log)
            row["log_s"] = round(log_s, 2)
            rows.append(row)
            print(json.dumps(row), file=sys.stderr)
    print(f"{'stage':<10}{'log s':>8}{'peak above start MB':>22}{'end above start MB':>21}{'CPU s':>8}"
          f"{'ref read-all CPU s':>20}")
    for r in rows:
        print(f"{r['stage']:<10}{r['log_s']:>8.1f}{r['peak_above_start_mb']:>22.1f}{r['end_above_start_mb']:>21.1f}"
              f"{r['cpu_s']:>8.2f}{r['ref_read_all_cpu_s']:>20.3f}")
    result = {"trials": rows, **summary(rows), "peak_slope_target_mb_per_log_s": SLOPE_TARGET_MB_PER_S,
              "peak_growth_target_mb": GROWTH_TARGET_MB, "load_average_1min": os.getloadavg()[0]}
    print(json.dumps(result))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
