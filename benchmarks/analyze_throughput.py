"""Throughput of the whole ``analyze`` of a trial on one core: log seconds per CPU second.

For each trial (default: gait1 at 0.3 Hz, 20 s and 60 s, rigid and sand, 424x240 raw stereo,
generated once into ``--work``), a fresh interpreter pinned to one core (``sched_setaffinity``,
single-threaded BLAS and OpenCV) runs what ``cobra-twin analyze LOG --out DIR`` runs
(:func:`cobra_twin.cli._analysis.analyze_logs` then ``finish``: result folder, summary.json,
summary.png) and reports:

- ``log_s_per_cpu_s``: the log's length over the CPU time (``time.process_time``) of the
  analysis, imports excluded (they are paid once per process; ``import_cpu_s`` beside it),
  and ``log_s_per_cpu_s_without_contacts`` with the contacts stage's CPU time taken out;
- ``stages_cpu_s``: exclusive CPU time per stage (read+decode, image decode, VO, filter,
  contacts, truth scoring, locomotion, verdict, writing, the viewer recording and the log's
  second read inside it, summary, other), by timers wrapped
  around the stage functions from outside (nothing in the package is changed for it);
- ``peak_rss_mb``: the child's peak resident memory (VmHWM), to show it is flat in length, and
  ``rss_by_stage_mb``: per stage of the analysis (read through its progress hook), the RSS at
  its end and its peak (printed as a second table);
- same-run reference workloads on the same file and core: a plain ``mcap`` + ``mcap_ros2``
  decode of every message (``ref_decode_cpu_s``, and ``read_over_ref_decode``), and bare
  OpenCV KLT (GFTT 400 corners, forward pyramidal LK, same window and levels as VO) on the
  same left frames (``ref_klt_pairs_per_cpu_s``, and ``vo_over_ref_klt``), and PyBullet's
  ``stepSimulation`` alone, timed inside an untimed repeat of the trial's replay
  (``ref_physics_cpu_s``, and ``replay_over_ref_physics``);
- ``log_s_per_cpu_s_ceiling``: the log's length over those two floors alone (the physics at the
  paper's 1 ms and bare KLT on every pair), the most any analysis that replays and tracks every
  pair could reach on this machine, and ``cpu_s_left_for_10x_beside_floors``: what the 10x target
  leaves for everything else (read, filter, contacts, report, ...).

``--replay-profile fast`` runs the replay (and its physics floor) with that twin profile, as
``analyze --replay-profile`` does: each row keeps the replay's ``twin_advance_gap`` so the speed
can be held against what the replay then measures.

``--profile`` also writes ``benchmarks/profiles/<trial>.prof`` (cProfile, CPU clock) and a
top-20 text beside it, and reads from that profile the CPU time spent inside the compiled
libraries' own calls (``compiled_calls_cpu_s``: PyBullet, OpenCV, zstd, per library with their
top calls; the Python around them excluded), the log's length over it
(``log_s_per_cpu_s_ceiling_compiled``: the most any code calling them as the analysis does could
reach) and its share of what 10x allows (``compiled_calls_over_10x_budget``).
With ``--cache`` a second run reads the Parquet and VO caches a first one filled (``cached``:
the figures of that second run).

``--lengths 20 60 120`` analyses generated rigid trials of those lengths instead (generated once
into ``--work`` like the others); the summary then holds ``peak_rss_mb_by_length`` and
``rss_slope_mb_per_log_s`` (least squares over the lengths, per terrain: is the peak flat, at most
``RSS_SLOPE_TARGET_MB_PER_S``?) and ``stage_rise_slope_mb_per_log_s`` (the same slope of each
stage's peak above the RSS the stage before it ended at: which stage still grows).

``--together`` also analyses all the trials in one ``analyze`` (one process, as the verb given
several logs) and prints its peak (``peak_rss_mb_together``) and how far it is above the largest
single trial's (``together_over_max_single_mb``): what the set keeps of each trial.

Usage: ``python benchmarks/analyze_throughput.py [--work DIR] [--logs LOG ... | --lengths S ...] [--profile] [--together]``.
The last line printed is one JSON object.
"""

from __future__ import annotations

import os

# one core and single-threaded numerical libraries, set before numpy is imported
for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "NUMEXPR_NUM_THREADS"):
    os.environ[_var] = "1"

import argparse  # noqa: E402
import json  # noqa: E402
import subprocess  # noqa: E402
import sys  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402
from collections.abc import Callable  # noqa: E402
from pathlib import Path  # noqa: E402
from typing import Any  # noqa: E402

from procmem import reset_peak, status_mb  # noqa: E402

HERE = Path(__file__).resolve().parent
TRIALS = (("rigid", 20.0), ("sand", 20.0), ("rigid", 60.0), ("sand", 60.0))
RTF_TARGET = 10.0
RSS_TARGET_MB = 500.0
#: "flat in the trial's length": the peak may rise at most this much per log second (12 MB over 2 min)
RSS_SLOPE_TARGET_MB_PER_S = 0.1

# (module, attribute, stage): CPU time inside the attribute is charged to the stage, minus the
# time of any other stage entered from inside it (exclusive times: they add up to the total)
STAGE_HOOKS = (
    ("cobra_twin.pipeline.analysis", "open_trial", "read+decode"),
    ("cobra_twin.ingest.images.ImageIndex", "left", "image decode"),
    ("cobra_twin.ingest.images.ImageIndex", "right", "image decode"),
    ("cobra_twin.estimation.pipeline", "vo_from_trial_cached", "VO"),  # computed, or read from the cache
    ("cobra_twin.pipeline.analysis", "estimate_trial", "filter"),
    ("cobra_twin.pipeline.analysis", "infer_contacts", "contacts"),
    ("cobra_twin.pipeline.analysis", "resolve_reference", "truth scoring"),
    ("cobra_twin.pipeline.analysis", "evaluate", "truth scoring"),
    ("cobra_twin.pipeline.analysis", "score_trial", "truth scoring"),
    ("cobra_twin.pipeline.analysis", "head_sources", "locomotion"),
    ("cobra_twin.pipeline.analysis", "_locomotion", "locomotion"),
    ("cobra_twin.pipeline.analysis", "assess", "verdict"),
    ("cobra_twin.pipeline.analysis", "replay_stage", "replay"),
    ("cobra_twin.pipeline.job", "write_analysis", "writing"),
    ("cobra_twin.reports.html", "write_trial_report", "report"),
    ("cobra_twin.viewer", "write_recording", "recording"),
    ("cobra_twin.viewer.inputs", "open_trial", "recording read"),  # the log opened again for its images
    ("cobra_twin.cli._analysis", "finish", "summary"),
)
#: modules whose hooks wait until the job writes the recording and the report (their imports)
DEFERRED = ("cobra_twin.reports.html", "cobra_twin.viewer", "cobra_twin.viewer.inputs")
STAGES = ("read+decode", "image decode", "VO", "filter", "contacts", "truth scoring", "locomotion",
          "verdict", "replay", "writing", "report", "recording", "recording read", "summary", "other")


class StageClock:
    """Exclusive CPU time per stage (a stack: a nested stage's time leaves its caller's)."""

    def __init__(self) -> None:
        self.cpu_s = dict.fromkeys(STAGES, 0.0)
        self._stack: list[tuple[str, float]] = []
        self.late_import_cpu_s = 0.0  # the deferred hooks' imports (see install)

    def wrap(self, fn: Callable[..., Any], stage: str) -> Callable[..., Any]:
        clock = self

        def timed(*args: Any, **kwargs: Any) -> Any:
            now = time.process_time()
            if clock._stack:
                outer, since = clock._stack[-1]
                clock.cpu_s[outer] += now - since
            clock._stack.append((stage, now))
            try:
                return fn(*args, **kwargs)
            finally:
                end = time.process_time()
                clock.cpu_s[stage] += end - clock._stack.pop()[1]
                if clock._stack:
                    clock._stack[-1] = (clock._stack[-1][0], end)

        return timed

    def install(self) -> None:
        """Wrap the stage functions; those of the viewer and the report once the job reaches them
        (``pipeline.job._write_extras``), as ``analyze`` imports them: the viewer's imports (rerun,
        30 MB resident) would otherwise sit under every earlier stage's peak."""
        import cobra_twin.pipeline.job as job

        now = [h for h in STAGE_HOOKS if h[0] not in DEFERRED]
        later = [h for h in STAGE_HOOKS if h[0] in DEFERRED]
        self._hook(now)
        extras = job._write_extras

        def write_extras(*args: Any, **kwargs: Any) -> Any:
            if later:  # import time is left out of the analysis's CPU time, as for the other imports
                t = time.process_time()
                self._hook(later)
                later.clear()
                self.late_import_cpu_s += time.process_time() - t
            return extras(*args, **kwargs)

        job._write_extras = write_extras

    def _hook(self, hooks: list[tuple[str, str, str]]) -> None:
        import importlib

        for target, attr, stage in hooks:
            mod_name, _, cls = target.rpartition(".") if target.endswith("ImageIndex") else (target, "", "")
            owner: Any = getattr(importlib.import_module(mod_name), cls) if cls else importlib.import_module(target)
            setattr(owner, attr, self.wrap(getattr(owner, attr), stage))


class StageMemory:
    """Resident memory per stage of the analysis, read through its progress hook: at each stage's
    start the RSS, and the peak since the previous stage started (``VmHWM``, reset at every
    stage through ``/proc/self/clear_refs``; without that, the peaks are the run's so far).

    Stands in for the CLI's stage bar (``cobra_twin.cli._progress.StageBar``), which draws
    nothing in a child without a terminal anyway.
    """

    def __init__(self) -> None:
        self.rows: list[dict[str, Any]] = []
        self._current = "imports"

    def install(self) -> None:
        import cobra_twin.cli._progress as progress

        memory = self

        class Bar:
            def __init__(self, label: str, stages: Any, disable: Any = None) -> None:
                self.label = label

            def stage(self, name: str, units: int | None = None) -> None:
                memory.mark(f"{self.label}: {name}")

            def update(self, n: int = 1) -> None:
                pass

            def __enter__(self) -> Any:
                return self

            def __exit__(self, *exc: Any) -> None:
                memory.mark(f"{self.label}: done")

        progress.StageBar = Bar  # type: ignore[misc, assignment]

    def mark(self, next_stage: str) -> None:
        """The stage under way ends (its row: RSS at its end, its peak), ``next_stage`` starts."""
        self.rows.append({"stage": self._current, "rss_end_mb": round(status_mb("VmRSS"), 1),
                          "peak_mb": round(status_mb("VmHWM"), 1)})
        reset_peak()
        self._current = next_stage

    def peak_mb(self) -> float:
        return max((r["peak_mb"] for r in self.rows), default=float("nan"))






def ref_decode_cpu_s(log: Path) -> tuple[float, int]:
    """CPU seconds of a plain mcap + mcap_ros2 decode of every message of ``log``."""
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    t = time.process_time()
    n = 0
    with open(log, "rb") as f:
        for _ in make_reader(f, decoder_factories=[DecoderFactory()]).iter_decoded_messages():
            n += 1
    return time.process_time() - t, n


def ref_klt_pairs_per_cpu_s(log: Path, max_frames: int = 300) -> float:
    """Bare OpenCV KLT on the log's left frames: GFTT corners, forward LK to the next frame."""
    import cv2
    import numpy as np

    from cobra_twin.estimation.vo import VoConfig
    from cobra_twin.ingest import open_trial

    trial = open_trial(log)
    assert trial.images is not None
    frames = [np.asarray(trial.images.left(i)) for i in range(min(len(trial.images), max_frames))]
    trial.images.close()
    cfg = VoConfig()
    win = (cfg.klt_window_px, cfg.klt_window_px)
    crit = (cv2.TERM_CRITERIA_EPS | cv2.TERM_CRITERIA_COUNT, 30, 0.01)
    t = time.process_time()
    for a, b in zip(frames[:-1], frames[1:], strict=True):
        p0 = cv2.goodFeaturesToTrack(a, cfg.max_features, cfg.quality_level, cfg.min_distance_px)
        cv2.calcOpticalFlowPyrLK(a, b, p0, None, winSize=win, maxLevel=cfg.klt_levels, criteria=crit)
    return (len(frames) - 1) / (time.process_time() - t)


def ref_physics_cpu_s(log: Path, replay_profile: str = "nominal") -> tuple[float, int]:
    """CPU seconds spent inside PyBullet's ``stepSimulation`` alone over a replay of the trial
    (the one ``analyze`` runs with ``replay_profile``, repeated untimed: the same scene, the same
    commands, the same motion), and the number of steps (1 ms at the paper's step): the
    replay's physics, its floor.

    Timed inside the replay rather than by stepping the scene again without its servos: held
    between the twin's 200 Hz samples, the same torques drive another motion, 1.4x dearer to
    step on the 20 s trial (and zero torques, the robot collapsing onto every link, 4.7x)."""
    import pybullet as p

    from cobra_twin.pipeline.replay_stage import open_case
    from cobra_twin.replay.drive import ReplayStart, drive
    from cobra_twin.replay.profile import load_profile

    case, _, _ = open_case(log, contacts=False)
    step, spent = p.stepSimulation, [0.0, 0]

    def timed_step(*args: Any, **kwargs: Any) -> Any:
        t = time.process_time()
        out = step(*args, **kwargs)
        spent[0] += time.process_time() - t
        spent[1] += 1
        return out

    p.stepSimulation = timed_step  # the twin's loop looks it up once per run
    try:
        drive(case.track, ReplayStart.of_run(case.hw), case.hw.duration_s + 0.05, case.terrain,
              profile=load_profile(replay_profile),
              t0_ns=case.hw.t0_ns, keep_sim=False)
    finally:
        p.stepSimulation = step
    return spent[0], int(spent[1])


#: the compiled libraries whose calls the analysis makes as its algorithms require (the twin's
#: 1 kHz step and its servo I/O, OpenCV's tracking, PnP and stereo on every pair, the log's zstd
#: chunks): their own CPU time, Python around them excluded, is what no rewrite of ours removes
COMPILED_LIBRARIES = ("pybullet", "opencv", "zstd")
#: OpenCV's drawing calls (the recording's overlays): a choice of ours, not counted
OPENCV_DRAWING = ("circle", "line", "arrowedLine", "polylines", "putText", "rectangle")


def compiled_calls_cpu_s(stats: Any) -> dict[str, Any]:
    """CPU seconds spent inside the calls of :data:`COMPILED_LIBRARIES` in a profile
    (``pstats.Stats``: the calls' own time), per library, their top calls and the total."""
    import cv2

    cv_names = {f"<{n}>" for n in dir(cv2) if n not in OPENCV_DRAWING}
    spent: dict[str, list[tuple[float, int, str]]] = {k: [] for k in COMPILED_LIBRARIES}
    for (file, _, name), (_, n_calls, own_s, _, _) in stats.stats.items():
        if file != "~":
            continue
        lib = ("pybullet" if "pybullet." in name else "zstd" if "zstandard" in name
               else "opencv" if name in cv_names or "of 'cv2." in name else None)
        if lib is not None:
            spent[lib].append((own_s, n_calls, name))
    out: dict[str, Any] = {lib: round(sum(s for s, _, _ in calls), 3) for lib, calls in spent.items()}
    out["top"] = {lib: [{"call": n, "cpu_s": round(s, 3), "calls": c} for s, c, n in sorted(calls, reverse=True)[:5]]
                  for lib, calls in spent.items()}
    out["total"] = round(sum(out[lib] for lib in COMPILED_LIBRARIES), 3)
    return out


def _twin_advance_gap(a: Any) -> float | None:
    """The replay's headline figure (twin advance per cycle over the hardware's, minus 1), None
    when the replay did not run."""
    outcome = a.replay
    if outcome is None or outcome.result is None:
        return None
    return float(outcome.result.gap.advance_gap)


def keep_figures() -> list[dict[str, Any]]:
    """The figures the benchmark prints, taken from each trial's whole analysis as ``analyze``
    summarises it (``analyze_logs`` keeps only the summary): one dict per trial, filled as they run."""
    import cobra_twin.pipeline.job as job

    figures: list[dict[str, Any]] = []
    summarize = job.summarize

    def keep(a: Any) -> Any:
        head, vo = a.estimate.head, a.estimate.vo
        figures.append({"terrain": a.terrain, "log_s": float(head.t_s[-1] - head.t_s[0]),
                        "vo_pairs": 0 if vo is None else len(vo.frames),
                        "advance_per_cycle_m": a.displacement_per_cycle_m,
                        "ape_rmse_m": None if a.evaluation is None else a.evaluation.ape_rmse_m,
                        "contact_state_f1": None if a.contact_score is None else a.contact_score.state_f1,
                        "twin_advance_gap": _twin_advance_gap(a)})
        return summarize(a)

    job.summarize = keep
    return figures


def child(log: Path, out: Path, cache_dir: Path | None, profile: Path | None,
          replay_profile: str = "nominal") -> dict[str, Any]:
    """One trial's analysis in this (fresh) process (the replay with ``replay_profile``); the
    figures as a dict."""
    os.sched_setaffinity(0, {0})
    t_imp = time.process_time()
    import cv2

    cv2.setNumThreads(1)
    import matplotlib

    matplotlib.use("Agg")
    import cobra_twin.cli._analysis as cli_analysis
    import cobra_twin.pipeline  # noqa: F401
    import cobra_twin.reports.summary  # noqa: F401
    import cobra_twin.estimation.evaluate  # noqa: F401
    from cobra_twin.pipeline import AnalysisConfig

    import_cpu_s = time.process_time() - t_imp
    rss_imports = status_mb("VmHWM")
    clock = StageClock()
    clock.install()
    figures = keep_figures()
    memory = StageMemory()
    memory.install()
    memory.mark("start")
    prof = None
    if profile is not None:
        import cProfile

        prof = cProfile.Profile(time.process_time)
    import contextlib
    import io

    t0 = time.process_time()
    if prof is not None:
        prof.enable()
    with contextlib.redirect_stdout(io.StringIO()):
        analyses, failures = cli_analysis.analyze_logs([(log.stem, log)], out,
                                                        AnalysisConfig(replay_profile=replay_profile), cache_dir)
        cli_analysis.finish(analyses, failures, out, False, "throughput", False)
        memory.mark("summary")
    memory.mark("end")
    if prof is not None:
        prof.disable()
    cpu_s = time.process_time() - t0 - clock.late_import_cpu_s
    import_cpu_s += clock.late_import_cpu_s
    rss = memory.peak_mb()
    if failures:
        raise SystemExit(f"{log}: {failures[0].error}")
    fig = figures[0]
    dur, n_pairs = fig["log_s"], fig["vo_pairs"]
    stages = dict(clock.cpu_s)
    stages["other"] = max(cpu_s - sum(v for k, v in stages.items() if k != "other"), 0.0)
    res: dict[str, Any] = {
        "trial": log.stem, "terrain": fig["terrain"], "log_s": round(dur, 2), "cpu_s": round(cpu_s, 3),
        "log_s_per_cpu_s": round(dur / cpu_s, 2), "import_cpu_s": round(import_cpu_s, 3),
        "log_s_per_cpu_s_without_contacts": round(dur / max(cpu_s - stages["contacts"], 1e-9), 2),
        "stages_cpu_s": {k: round(v, 3) for k, v in stages.items()},
        "vo_pairs": n_pairs, "peak_rss_mb": round(rss, 1), "rss_after_imports_mb": round(rss_imports, 1),
        "rss_by_stage_mb": memory.rows,
        "advance_per_cycle_m": fig["advance_per_cycle_m"], "ape_rmse_m": fig["ape_rmse_m"],
        "contact_state_f1": fig["contact_state_f1"],
        "replay_profile": replay_profile, "twin_advance_gap": fig["twin_advance_gap"],
    }
    if prof is not None and profile is not None:
        import pstats

        profile.parent.mkdir(parents=True, exist_ok=True)
        prof.dump_stats(str(profile))
        text = io.StringIO()
        pstats.Stats(prof, stream=text).sort_stats("cumulative").print_stats(20)
        pstats.Stats(prof, stream=text).sort_stats("tottime").print_stats(20)
        profile.with_suffix(".txt").write_text(text.getvalue())
        res["profile"] = str(profile)
        res["compiled_calls_cpu_s"] = compiled_calls_cpu_s(pstats.Stats(prof))
        return res  # a profiled run's times are not the benchmark's
    ref_s, n_msgs = ref_decode_cpu_s(log)
    res["ref_decode_cpu_s"] = round(ref_s, 3)
    res["ref_decode_messages"] = n_msgs
    res["read_over_ref_decode"] = round(stages["read+decode"] / ref_s, 3)
    klt = ref_klt_pairs_per_cpu_s(log)
    vo_s = stages["VO"] + stages["image decode"]
    res["vo_pairs_per_cpu_s"] = round(n_pairs / vo_s, 1) if vo_s > 0 else None
    res["ref_klt_pairs_per_cpu_s"] = round(klt, 1)
    res["vo_over_ref_klt"] = round(n_pairs / vo_s / klt, 3) if vo_s > 0 else None
    physics_s, n_steps = ref_physics_cpu_s(log, replay_profile)
    res["ref_physics_cpu_s"] = round(physics_s, 3)
    res["ref_physics_steps"] = n_steps
    res["replay_over_ref_physics"] = round(stages["replay"] / physics_s, 3) if physics_s > 0 else None
    # the two floors no analysis of this trial avoids (the replay's physics at its step, KLT on every pair):
    # with every other stage free, log s per CPU s could be at most this
    floor_s = physics_s + max(n_pairs - 1, 0) / klt
    res["floor_cpu_s"] = round(floor_s, 3)
    res["log_s_per_cpu_s_ceiling"] = round(dur / floor_s, 2) if floor_s > 0 else None
    res["cpu_s_left_for_10x_beside_floors"] = round(dur / RTF_TARGET - floor_s, 3)
    return res


def child_set(logs: list[Path], out: Path) -> dict[str, Any]:
    """Every log in one ``analyze`` (one ``analyze_logs`` call, as the verb given several logs):
    the peak RSS of the set, to hold against the largest single trial's."""
    os.sched_setaffinity(0, {0})
    import cv2

    cv2.setNumThreads(1)
    import matplotlib

    matplotlib.use("Agg")
    import contextlib
    import io

    import cobra_twin.cli._analysis as cli_analysis
    from cobra_twin.pipeline import AnalysisConfig

    figures = keep_figures()
    memory = StageMemory()
    memory.install()
    memory.mark("start")
    with contextlib.redirect_stdout(io.StringIO()):
        analyses, failures = cli_analysis.analyze_logs([(log.stem, log) for log in logs], out, AnalysisConfig(), None)
        memory.mark("summary")
        cli_analysis.finish(analyses, failures, out, False, "throughput", False)
    memory.mark("end")
    if failures:
        raise SystemExit(f"{failures[0].path}: {failures[0].error}")
    return {"trials": [log.stem for log in logs], "peak_rss_mb": round(memory.peak_mb(), 1),
            "rss_by_stage_mb": memory.rows, "figures": figures}


def run_child(log: Path, cache_dir: Path | None, profile: Path | None,
              replay_profile: str = "nominal") -> dict[str, Any]:
    with tempfile.TemporaryDirectory(prefix="thr-out-") as out:
        cmd = [sys.executable, __file__, "--child", str(log), "--out", out, "--replay-profile", replay_profile]
        if cache_dir is not None:
            cmd += ["--cache-dir", str(cache_dir)]
        if profile is not None:
            cmd += ["--profile-to", str(profile)]
        done = subprocess.run(cmd, check=True, capture_output=True, text=True)
    result: dict[str, Any] = json.loads(done.stdout.strip().splitlines()[-1])
    return result


def run_set(logs: list[Path]) -> dict[str, Any]:
    with tempfile.TemporaryDirectory(prefix="thr-set-") as out:
        cmd = [sys.executable, __file__, "--child-set", *map(str, logs), "--out", out]
        done = subprocess.run(cmd, check=True, capture_output=True, text=True)
    result: dict[str, Any] = json.loads(done.stdout.strip().splitlines()[-1])
    return result


def make_trials(work: Path, trials: tuple[tuple[str, float], ...] = TRIALS) -> list[Path]:
    """The benchmark's trials (generated once into ``work``; same seed, so the same files)."""
    from cobra_twin.datasets.bag_export import write_trial
    from cobra_twin.datasets.trial import TrialConfig, generate_trial

    work.mkdir(parents=True, exist_ok=True)
    out = []
    for terrain, dur in trials:
        name = f"thr_gait1_{terrain}_{dur:.0f}s"
        path = work / f"{name}.mcap"
        if not path.exists():
            print(f"generating {path} (a minute or more per 20 s of log)", file=sys.stderr)
            cfg = TrialConfig(gait="gait1", terrain=terrain, freq_hz=0.3, duration_s=dur, seed=3, trial_id=name)
            tmp = write_trial(generate_trial(cfg).recording, work / f".{name}.mcap", "mcap", "raw")
            os.replace(tmp, path)
        out.append(path)
    return out


def table(rows: list[dict[str, Any]]) -> str:
    head = f"{'stage (CPU s)':<16}" + "".join(f"{r['trial'][-14:]:>16}" for r in rows)
    lines = [head, "-" * len(head)]
    for s in STAGES:
        lines.append(f"{s:<16}" + "".join(f"{r['stages_cpu_s'][s]:>16.3f}" for r in rows))
    lines.append(f"{'total':<16}" + "".join(f"{r['cpu_s']:>16.3f}" for r in rows))
    lines.append(f"{'log s / CPU s':<16}" + "".join(f"{r['log_s_per_cpu_s']:>16.2f}" for r in rows))
    lines.append(f"{'  w/o contacts':<16}" + "".join(f"{r['log_s_per_cpu_s_without_contacts']:>16.2f}" for r in rows))
    lines.append(f"{'floors CPU s':<16}" + "".join(f"{r['floor_cpu_s']:>16.3f}" for r in rows))
    lines.append(f"{'  ceiling':<16}" + "".join(f"{r['log_s_per_cpu_s_ceiling']:>16.2f}" for r in rows))
    lines.append(f"{'peak RSS MB':<16}" + "".join(f"{r['peak_rss_mb']:>16.1f}" for r in rows))
    return "\n".join(lines)


def memory_table(rows: list[dict[str, Any]]) -> str:
    """RSS at each stage's end and its peak (MB), one column pair per trial."""
    head = f"{'stage (MB)':<16}" + "".join(f"{r['trial'][-14:] + ' end/peak':>24}" for r in rows)
    lines = [head, "-" * len(head)]
    stages = [s["stage"].split(": ")[-1] for s in rows[0]["rss_by_stage_mb"]]
    for k, name in enumerate(stages):
        cells = []
        for r in rows:
            st = r["rss_by_stage_mb"]
            cells.append(f"{st[k]['rss_end_mb']:>14.0f} / {st[k]['peak_mb']:<7.0f}" if k < len(st) else " " * 24)
        lines.append(f"{name:<16}" + "".join(cells))
    return "\n".join(lines)


def rss_by_length(rows: list[dict[str, Any]]) -> dict[str, Any]:
    """Peak RSS per trial length and its least-squares slope (MB per log second), per terrain."""
    import numpy as np

    by: dict[str, dict[str, float]] = {}
    slope: dict[str, float | None] = {}
    for terrain in sorted({r["terrain"] for r in rows}):
        part = sorted((r for r in rows if r["terrain"] == terrain), key=lambda r: r["log_s"])
        by[terrain] = {f"{r['log_s']:.0f}s": r["peak_rss_mb"] for r in part}
        x = np.array([r["log_s"] for r in part], float)
        y = np.array([r["peak_rss_mb"] for r in part], float)
        slope[terrain] = round(float(np.polyfit(x, y, 1)[0]), 3) if np.unique(x).size >= 2 else None
    return {"peak_rss_mb_by_length": by, "rss_slope_mb_per_log_s": slope,
            "rss_slope_target_mb_per_log_s": RSS_SLOPE_TARGET_MB_PER_S,
            "stage_rise_slope_mb_per_log_s": stage_rise_slopes(rows)}


def stage_rises_mb(row: dict[str, Any]) -> dict[str, float]:
    """Per stage of one trial: its peak above the RSS the stage before it ended at (MB)."""
    st = row["rss_by_stage_mb"]
    out: dict[str, float] = {}
    for prev, cur in zip(st, st[1:]):
        name = cur["stage"].split(": ")[-1]
        out[name] = max(out.get(name, 0.0), round(cur["peak_mb"] - prev["rss_end_mb"], 1))
    return out


def stage_rise_slopes(rows: list[dict[str, Any]]) -> dict[str, dict[str, float]]:
    """Per terrain and stage, the least-squares slope over the trials' lengths of the stage's
    rise (:func:`stage_rises_mb`), MB per log second: which stage's peak still grows."""
    import numpy as np

    out: dict[str, dict[str, float]] = {}
    for terrain in sorted({r["terrain"] for r in rows}):
        part = [r for r in rows if r["terrain"] == terrain]
        x = np.array([r["log_s"] for r in part], float)
        if np.unique(x).size < 2:
            continue
        rises = [stage_rises_mb(r) for r in part]
        names = [n for n in rises[0] if all(n in r for r in rises)]
        out[terrain] = {n: round(float(np.polyfit(x, [r[n] for r in rises], 1)[0]), 3) for n in names}
    return out


def together(logs: list[Path], rows: list[dict[str, Any]]) -> dict[str, Any]:
    """The set's peak RSS (all ``logs`` in one analyze) beside the largest single trial's."""
    res = run_set(logs)
    print(json.dumps(res), file=sys.stderr)
    single = max(r["peak_rss_mb"] for r in rows)
    return {"peak_rss_mb_together": res["peak_rss_mb"], "together_trials": res["trials"],
            "together_over_max_single_mb": round(res["peak_rss_mb"] - single, 1)}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--work", type=Path, default=Path(tempfile.gettempdir()) / "cobra-twin-throughput",
                    help="folder of the generated trials (kept, reused)")
    ap.add_argument("--logs", type=Path, nargs="*", default=None, help="analyse these logs instead")
    ap.add_argument("--lengths", type=float, nargs="+", default=None, metavar="S",
                    help="generated trials of these lengths (s) instead of the default set, on --terrains "
                         "(e.g. --lengths 20 60 120: is peak RSS flat in the trial's length?)")
    ap.add_argument("--terrains", nargs="+", default=["rigid"], choices=("rigid", "sand"),
                    help="terrains of the --lengths trials (default rigid)")
    ap.add_argument("--profile", action="store_true",
                    help="also write benchmarks/profiles/<trial>.prof and .txt (top 20) per trial")
    ap.add_argument("--cache", action="store_true", help="also a second run from the Parquet and VO caches a first run filled")
    ap.add_argument("--together", action="store_true",
                    help="also analyse all the trials in one analyze (one process): its peak RSS against the "
                         "largest single trial's (together_over_max_single_mb)")
    ap.add_argument("--replay-profile", default="nominal", metavar="NAME_OR_FILE",
                    help="the twin profile the replay runs with, as analyze's --replay-profile (e.g. fast: the "
                         "same twin at a 2 ms step; the paper's 1 ms by default). Each row keeps the replay's "
                         "twin_advance_gap, to set the speed against what the replay measures")
    ap.add_argument("--child", type=Path, help=argparse.SUPPRESS)
    ap.add_argument("--child-set", type=Path, nargs="+", help=argparse.SUPPRESS)
    ap.add_argument("--out", type=Path, help=argparse.SUPPRESS)
    ap.add_argument("--cache-dir", type=Path, default=None, help=argparse.SUPPRESS)
    ap.add_argument("--profile-to", type=Path, default=None, help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.child is not None:
        print(json.dumps(child(args.child, args.out, args.cache_dir, args.profile_to, args.replay_profile)))
        return 0
    if args.child_set is not None:
        print(json.dumps(child_set(args.child_set, args.out)))
        return 0
    trials = tuple((t, float(d)) for t in args.terrains for d in args.lengths) if args.lengths else TRIALS
    logs = args.logs or make_trials(args.work, trials)
    rows = []
    for log in logs:
        rp = args.replay_profile
        row = run_child(log, None, None, rp)
        if args.cache:
            with tempfile.TemporaryDirectory(prefix="thr-cache-") as cache:
                run_child(log, Path(cache), None, rp)  # fills the cache
                row["cached"] = run_child(log, Path(cache), None, rp)
        if args.profile:
            profiled = run_child(log, None, HERE / "profiles" / f"{log.stem}.prof", rp)
            row["profile"] = profiled["profile"]
            compiled = profiled["compiled_calls_cpu_s"]
            row["compiled_calls_cpu_s"] = compiled
            row["log_s_per_cpu_s_ceiling_compiled"] = round(row["log_s"] / compiled["total"], 2)
            row["compiled_calls_over_10x_budget"] = round(compiled["total"] / (row["log_s"] / RTF_TARGET), 2)
        rows.append(row)
        print(json.dumps(row), file=sys.stderr)
    print(table(rows))
    print(memory_table(rows))
    # the targets are held on the 60 s trials (the 20 s ones beside them; longer ones show the slope)
    long = [r for r in rows if 50 <= r["log_s"] < 70]
    short = [r for r in rows if r["log_s"] < 50]
    worst_long = min((r["log_s_per_cpu_s"] for r in long), default=None)
    worst_long_nc = min((r["log_s_per_cpu_s_without_contacts"] for r in long), default=None)
    rss_long = max((r["peak_rss_mb"] for r in long), default=None)
    rss_short = max((r["peak_rss_mb"] for r in short), default=None)
    summary = {
        "trials": rows, "log_s_per_cpu_s_60s_min": worst_long, "log_s_per_cpu_s_target": RTF_TARGET,
        "log_s_per_cpu_s_60s_min_without_contacts": worst_long_nc,
        "peak_rss_mb_60s": rss_long, "peak_rss_mb_20s": rss_short, "peak_rss_mb_target": RSS_TARGET_MB,
        "rss_60s_over_20s": round(rss_long / rss_short, 3) if rss_long and rss_short else None,
        **rss_by_length(rows),
        **(together(logs, rows) if args.together else {}),
        "load_average_1min": os.getloadavg()[0],
    }
    slopes = [v for v in summary["rss_slope_mb_per_log_s"].values() if v is not None]
    for terrain, by_stage in summary["stage_rise_slope_mb_per_log_s"].items():
        print(f"stage peak rise, MB per log s ({terrain}): "
              + ", ".join(f"{name} {v:+.2f}" for name, v in by_stage.items()))
    summary["pass"] = bool(worst_long is not None and worst_long >= RTF_TARGET and rss_long is not None
                           and rss_long < RSS_TARGET_MB and all(v <= RSS_SLOPE_TARGET_MB_PER_S for v in slopes))
    print(json.dumps(summary))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
