"""VO configurations side by side on logs with ground truth: CPU time, APE/RPE, advance per cycle.

For each log and each configuration (``--config NAME=JSON`` of :class:`VoConfig` overrides;
default: ``before``, the tracker of issue 16's first round, against ``after``, today's
defaults), on one core:

- ``vo_cpu_s`` / ``pairs_per_cpu_s``: :func:`run_vo` over the log's pairs, decoded beforehand
  (decode is the same for every configuration and is not timed);
- ``ape_mm`` / ``rpe_per_m_mm`` of the ``vo`` and ``imu+vo`` estimates against
  ``/groundtruth/head_pose`` (:func:`cobra_twin.estimation.evaluate.evaluate`, SE(3) aligned);
- ``advance_m`` / ``advance_err_pct``: advance per cycle of the analysis's ``estimate`` head
  source (what ``cobra-twin analyze`` computes, with this VO) against the centre-of-mass truth
  over the same cycles (``benchmarks/locomotion_accuracy.py``'s ``score_trial``).

Usage: ``python benchmarks/vo_variants.py LOG [LOG ...] [--config NAME=JSON ...]``.
The last line printed is one JSON object.
"""

from __future__ import annotations

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ[_var] = "1"

import argparse  # noqa: E402
import json  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from dataclasses import replace  # noqa: E402
from pathlib import Path  # noqa: E402
from typing import Any  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parent))

#: the first round's tracker (block matching every frame, backward KLT, gates 5 and 2 px)
BEFORE = {"stereo_from_track": False, "fb_check": True, "refine_gates": [5.0, 2.0]}
CONFIGS = {"before": BEFORE, "after": {}}


def _frames(trial: Any, t0_ns: int) -> list[tuple[float, Any, Any]]:
    from cobra_twin.estimation import from_log

    im = trial.images
    return [((int(im.t_ns[i]) - t0_ns) * 1e-9, from_log._mono(im.left(i)), from_log._mono(im.right(i)))
            for i in range(len(im))]


def _accuracy(trial: Any, vo: Any, cfg: Any, ref: Any) -> dict[str, Any]:
    from cobra_twin.estimation.evaluate import evaluate
    from cobra_twin.estimation.pipeline import EstimateConfig, estimate_trial

    out: dict[str, Any] = {}
    for name, sensors in (("vo", ("vo",)), ("imu+vo", ("imu", "vo"))):
        res = estimate_trial(trial, EstimateConfig(sensors=sensors, vo=cfg), vo=vo)
        ev = evaluate(res.head, ref, align="se3", clock_offset_s=0.0)
        out[name] = {"ape_mm": round(ev.ape_rmse_m * 1e3, 2),
                     "rpe_per_m_mm": None if ev.rpe_per_m_rmse_m is None else round(ev.rpe_per_m_rmse_m * 1e3, 2)}
    return out


def _advance(log: Path, cfg: Any) -> dict[str, Any]:
    """Advance per cycle of the ``estimate`` source, the analysis run with VO config ``cfg``."""
    import locomotion_accuracy

    import cobra_twin.pipeline.analysis as analysis
    from cobra_twin.estimation.pipeline import EstimateConfig

    saved = analysis.EstimateConfig
    analysis.EstimateConfig = lambda **kw: EstimateConfig(vo=cfg, **kw)  # type: ignore[assignment,misc]
    try:
        row = locomotion_accuracy.score_trial(str(log), ("imu", "vo"))
    finally:
        analysis.EstimateConfig = saved  # type: ignore[misc]
    est = row["sources"]["estimate"]
    return {"advance_m": round(est["advance_m"], 5), "truth_advance_m": round(est["truth_advance_m"], 5),
            "advance_err_pct": round(est["advance_err_pct"], 3)}


def run_log(log: Path, configs: dict[str, dict[str, Any]]) -> list[dict[str, Any]]:
    from cobra_twin.estimation.evaluate import reference_from_trial
    from cobra_twin.estimation.from_log import stereo_rig
    from cobra_twin.estimation.pipeline import imu_from_trial, rig_for
    from cobra_twin.estimation.vo import VoConfig, run_vo
    from cobra_twin.ingest import open_trial

    trial = open_trial(log)
    _, t0_ns, _ = imu_from_trial(trial)
    srig = stereo_rig(trial, rig_for(trial, None, None, need_camera=True))
    frames = _frames(trial, t0_ns)
    ref = reference_from_trial(trial, "groundtruth")
    rows = []
    for name, over in configs.items():
        cfg = replace(VoConfig(), **{k: tuple(v) if isinstance(v, list) else v for k, v in over.items()})
        run_vo(frames[:5], srig, cfg)  # warm-up
        c0 = time.process_time()
        vo = run_vo(frames, srig, cfg)
        cpu = time.process_time() - c0
        row = {"log": log.name, "config": name, "pairs": len(frames), "vo_cpu_s": round(cpu, 3),
               "pairs_per_cpu_s": round(len(frames) / cpu, 1), "steps": len(vo.steps), "gaps": len(vo.gaps),
               **_accuracy(trial, vo, cfg, ref), **_advance(log, cfg)}
        print(json.dumps(row), file=sys.stderr, flush=True)
        rows.append(row)
    return rows


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("logs", type=Path, nargs="+")
    ap.add_argument("--config", action="append", default=[], metavar="NAME=JSON",
                    help="a VoConfig override set (default: before and after)")
    ap.add_argument("--core", type=int, default=0, help="the one core to run on")
    args = ap.parse_args(argv)
    os.sched_setaffinity(0, {args.core})
    import cv2

    cv2.setNumThreads(1)
    configs = dict(CONFIGS) if not args.config else {
        c.split("=", 1)[0]: json.loads(c.split("=", 1)[1]) for c in args.config}
    rows = [r for log in args.logs for r in run_log(log, configs)]
    for r in rows:
        print(f"{r['log']:<28} {r['config']:<8} {r['pairs_per_cpu_s']:>7.1f} pairs/s  "
              f"vo APE {r['vo']['ape_mm']:>6.2f} mm  imu+vo APE {r['imu+vo']['ape_mm']:>5.2f} mm "
              f"RPE {r['imu+vo']['rpe_per_m_mm']} mm/m  advance err {r['advance_err_pct']:+.3f} %")
    print(json.dumps({"rows": rows, "load_average_1min": os.getloadavg()[0]}))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
