"""How a campaign scales with Dask workers: 12 trials on 1 and on 2 local worker processes.

    python benchmarks/campaign_scaling.py [--campaign DIR] [--duration S] [--sensors imu]

Generates (once, into --campaign; reused when its campaign.yaml is there) the paper's
campaign, {gait1, gait2} x {rigid, sand} x {0.2, 0.3, 0.4 Hz}: 12 short trials without
rendered images, then analyses all of them with ``run_campaign`` (``--force``: every trial
analysed) on a LocalCluster of 1 and then of 2 worker processes. Prints the time of the
tasks (first submission to last result; ``wall_s`` with cluster start and catalog beside
it), the speed-up (target: at least 1.7x on 2 workers), and the peak resident memory of
each worker process.

The same-run reference: a fixed CPU-bound numpy workload run twice one after the other,
then twice at once in two processes; its speed-up is how much of a second core this machine
gave just then (1.0 on a machine whose other core is busy, ~2 on idle cores). The campaign's
speed-up is printed beside it and as a ratio to it. The last line is one JSON object.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any

# one BLAS thread per process, before numpy loads (as dask's nanny sets for its workers)
for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import numpy as np  # noqa: E402

TARGET_SPEEDUP = 1.7


def reference_work(n: int = 60) -> float:
    """A fixed CPU-bound workload (dense solves), seconds it took in this process."""
    rng = np.random.default_rng(0)
    a = rng.standard_normal((300, 300)) + 300 * np.eye(300)
    t0 = time.perf_counter()
    for _ in range(n):
        np.linalg.solve(a, rng.standard_normal((300, 50)))
        np.sort(rng.standard_normal(400_000))
    return time.perf_counter() - t0


def reference_speedup() -> dict[str, float]:
    """Two runs of :func:`reference_work` in sequence against two at once (two processes)."""
    with ProcessPoolExecutor(2) as pool:
        list(pool.map(reference_work, [5, 5]))  # start both processes and warm them
        t0 = time.perf_counter()
        for _ in range(2):
            pool.submit(reference_work).result()
        serial = time.perf_counter() - t0
        t0 = time.perf_counter()
        list(pool.map(reference_work, [60, 60]))
        parallel = time.perf_counter() - t0
    return {"serial_s": serial, "parallel_s": parallel, "speedup": serial / parallel}


def ensure_campaign(folder: Path, duration_s: float) -> Path:
    if (folder / "campaign.yaml").is_file():
        return folder
    subprocess.run([sys.executable, "-m", "cobra_twin", "generate", "--campaign", "paper", "--out", str(folder),
                    "--duration", str(duration_s), "--no-images"], check=True, stdout=subprocess.DEVNULL,
                   stderr=subprocess.DEVNULL)
    return folder


def run(folder: Path, out: Path, n_workers: int, sensors: tuple[str, ...]) -> dict[str, Any]:
    from cobra_twin.campaign import CampaignOptions, run_campaign
    from cobra_twin.pipeline import AnalysisConfig

    result = run_campaign([folder], out, CampaignOptions(AnalysisConfig(sensors=sensors), force=True),
                          n_workers=n_workers)
    per_worker: dict[str, float] = {}
    for o in result.outcomes:
        per_worker[o.worker] = max(per_worker.get(o.worker, 0.0), o.peak_rss_mb)
    busy_s = sum(o.elapsed_s for o in result.outcomes)
    cpu_s = sum(o.cpu_s for o in result.outcomes)
    return {"n_workers": result.n_workers, "tasks_s": result.tasks_s, "wall_s": result.wall_s,
            "n_ok": result.count("ok"), "n_failed": result.count("failed"),
            "trial_s_mean": busy_s / len(result.outcomes), "trial_cpu_s_mean": cpu_s / len(result.outcomes),
            # trials in flight on average (2 when both workers are always busy), and the cores' worth
            # of CPU the trials got: on a shared machine the second falls short of the first
            "concurrency": busy_s / result.tasks_s, "cores_used": cpu_s / result.tasks_s,
            "peak_rss_mb_per_worker": per_worker}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--campaign", type=Path, default=Path(tempfile.gettempdir()) / "cobra-twin-bench-campaign",
                    help="folder of the 12 trials (generated there once)")
    ap.add_argument("--duration", type=float, default=12.0, help="trial length when generating, s (12)")
    ap.add_argument("--sensors", default="imu", help="sensors of the analysis (imu: no VO, the fastest)")
    args = ap.parse_args()
    folder = ensure_campaign(args.campaign, args.duration)
    sensors = tuple(s for s in args.sensors.split(",") if s)
    load_before = os.getloadavg()
    ref_before = reference_speedup()
    with tempfile.TemporaryDirectory() as tmp:
        one = run(folder, Path(tmp) / "one", 1, sensors)
        two = run(folder, Path(tmp) / "two", 2, sensors)
    ref_after = reference_speedup()
    load_after = os.getloadavg()
    speedup = one["tasks_s"] / two["tasks_s"]
    ref = 0.5 * (ref_before["speedup"] + ref_after["speedup"])
    for r in (one, two):
        mem = ", ".join(f"{w} {mb:.0f} MiB" for w, mb in sorted(r["peak_rss_mb_per_worker"].items()))
        print(f"{r['n_workers']} worker(s): tasks {r['tasks_s']:.1f} s (wall {r['wall_s']:.1f} s), "
              f"{r['n_ok']} ok / {r['n_failed']} failed, mean trial {r['trial_s_mean']:.1f} s wall "
              f"{r['trial_cpu_s_mean']:.1f} s CPU, {r['concurrency']:.2f} trials in flight, "
              f"{r['cores_used']:.2f} cores used; peak RSS: {mem}")
    print(f"speed-up on 2 workers: {speedup:.2f}x (target {TARGET_SPEEDUP}x); reference CPU workload in 2 "
          f"processes: {ref:.2f}x (before {ref_before['speedup']:.2f}, after {ref_after['speedup']:.2f}); "
          f"ratio {speedup / ref:.2f}; load average {load_before[0]:.1f} -> {load_after[0]:.1f} "
          f"on {os.cpu_count()} cores")
    peaks = [mb for r in (one, two) for mb in r["peak_rss_mb_per_worker"].values()]
    print(json.dumps({"n_trials": one["n_ok"] + one["n_failed"], "tasks_1_worker_s": one["tasks_s"],
                      "tasks_2_workers_s": two["tasks_s"], "wall_1_worker_s": one["wall_s"],
                      "wall_2_workers_s": two["wall_s"], "speedup": speedup, "speedup_target": TARGET_SPEEDUP,
                      "speedup_wall": one["wall_s"] / two["wall_s"], "reference_speedup": ref,
                      "speedup_ratio_to_reference": speedup / ref,
                      "concurrency_1_worker": one["concurrency"], "concurrency_2_workers": two["concurrency"],
                      "cores_used_1_worker": one["cores_used"], "cores_used_2_workers": two["cores_used"],
                      "trial_cpu_s_mean_1_worker": one["trial_cpu_s_mean"],
                      "trial_cpu_s_mean_2_workers": two["trial_cpu_s_mean"],
                      "peak_rss_mb_per_worker_1": one["peak_rss_mb_per_worker"],
                      "peak_rss_mb_per_worker_2": two["peak_rss_mb_per_worker"], "peak_rss_mb_max": max(peaks),
                      "loadavg_1min_before": load_before[0], "loadavg_1min_after": load_after[0],
                      "cpu_count": os.cpu_count()}))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
