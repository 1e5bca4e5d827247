"""Shared by ``analyze`` and ``demo``: options, the run over trials, the table and the summary.

A thin shell: the analysis is :func:`cobra_twin.pipeline.analyze_trial`, the folders are
written by :func:`cobra_twin.pipeline.write_analysis`; this module parses, loops with a
progress bar, and prints.
"""

from __future__ import annotations

import json
import math
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

from cobra_twin.cli._options import add_calibration, add_strict, add_topic_map
from cobra_twin.errors import CobraTwinError, ConfigError, DegradedResultError

if TYPE_CHECKING:
    from cobra_twin.locomotion import TerrainComparison
    from cobra_twin.pipeline import AnalysisConfig
    from cobra_twin.pipeline.kept import TrialSummary

_SENSORS_HELP = "sensors the head estimate fuses: imu, vo, contacts, mocap, odom, ahrs (default imu,vo)"


def add_analysis_options(p: Any) -> None:
    p.add_argument("--sensors", default="imu,vo", metavar="LIST", help=_SENSORS_HELP)
    p.add_argument("--contact-method", default="observer",
                   choices=("observer", "inverse-dynamics", "quasi-static", "threshold"),
                   help="contact detector (default observer)")
    p.add_argument("--reference", default="auto", metavar="REF",
                   help="head reference for scoring: auto (mocap, else simulated truth), mocap, none, or a TUM file")
    p.add_argument("--freq-hz", type=float, default=None, metavar="HZ",
                   help="gait frequency (default: detected from /joint_commands)")
    p.add_argument("--steady", type=float, nargs=2, default=None, metavar=("FROM_S", "TO_S"),
                   help="steady window in seconds since the log's first joint state (default: detected "
                        "from the commanded wave: still start, ramp and stop left out)")
    p.add_argument("--settle-periods", type=float, default=0.5, metavar="N",
                   help="gait periods left out after the detected start of the steady part (default 0.5)")
    p.add_argument("--max-unaided-s", type=float, default=0.5, metavar="S",
                   help="an estimate unaided by VO for longer than this inside the measured cycles is "
                        "marked degraded (default 0.5 s)")
    p.add_argument("--replay-profile", default="nominal", metavar="NAME_OR_FILE",
                   help="twin profile the trial is replayed with: a name (nominal: the paper's twin at its "
                        "1 ms step; fast: the same at 2 ms, about 1.7x quicker) or a profile YAML written by "
                        "'cobra-twin calibrate' (default nominal)")
    p.add_argument("--no-replay", action="store_true",
                   help="skip the replay in the twin (the result says it was skipped and why)")
    add_strict(p)
    add_topic_map(p)
    add_calibration(p)
    p.add_argument("--json", action="store_true", help="print the summary as one JSON object")


def add_output_options(p: Any) -> None:
    """What a trial's folder gets beside its results (``analyze``, ``demo``)."""
    p.add_argument("--no-report", action="store_true", help="do not write report.html (per trial and for the set)")
    p.add_argument("--no-recording", action="store_true",
                   help="do not write trial.rrd (the rerun recording; 'cobra-twin view RESULT' writes one later)")


def config_from(args: Any) -> AnalysisConfig:
    """The analysis configuration from parsed options; values checked before any work."""
    from cobra_twin.errors import LocomotionError
    from cobra_twin.locomotion import SegmentOptions
    from cobra_twin.pipeline import AnalysisConfig

    sensors = tuple(s.strip() for s in args.sensors.split(",") if s.strip())
    if not sensors:
        raise ConfigError("--sensors is empty; give e.g. imu,vo")
    if not (math.isfinite(args.max_unaided_s) and args.max_unaided_s > 0):
        raise ConfigError(f"--max-unaided-s {args.max_unaided_s} must be a positive number of seconds")
    steady = args.steady or (None, None)
    try:
        seg = SegmentOptions(freq_hz=args.freq_hz, steady_from_s=steady[0], steady_to_s=steady[1],
                             settle_periods=args.settle_periods)
    except LocomotionError as err:
        raise ConfigError(str(err)) from err
    from cobra_twin.ingest.calibration_file import load_calibration

    cal = load_calibration(args.calibration) if args.calibration is not None else None
    return AnalysisConfig(sensors=sensors, contact_method=args.contact_method, reference=args.reference,
                          segment=seg, max_unaided_s=args.max_unaided_s, calibration=cal,
                          replay_profile=args.replay_profile,
                          replay_skip="--no-replay given" if args.no_replay else "")


class Failure:
    """A trial that could not be analysed, and why."""

    def __init__(self, path: Path, error: CobraTwinError) -> None:
        self.path, self.error = path, error

    def to_dict(self) -> dict[str, Any]:
        return {"source": str(self.path), "error": str(self.error), "kind": type(self.error).__name__}


def analyze_logs(logs: Sequence[tuple[str, Path]], out: Path, cfg: AnalysisConfig, cache_dir: Path | None,
                 topic_map: Path | None = None, *, report: bool = True,
                 recording: bool = True) -> tuple[list[TrialSummary], list[Failure]]:
    """Analyse each ``(result name, log)`` into ``out/<name>/``, then draw each trial's recording
    and report from its folder (:mod:`cobra_twin.pipeline.job`); a failing trial is recorded, not
    fatal. Of each trial only its summary is kept (the set's table, summary.json and figure).

    Every trial is analysed before any recording or report is drawn: the viewer's and the
    report's imports and buffers then never sit under a later trial's analysis (a two-trial
    ``analyze`` peaked 93 MB above its larger trial alone when each trial was finished in turn).
    """
    from tqdm import tqdm

    from cobra_twin.cli._progress import StageBar
    from cobra_twin.pipeline.job import analyze_results_into, write_trial_extras
    from cobra_twin.pipeline.progress import ANALYSIS_STAGES, planned_stages

    analysed, failures = [], []
    quiet = not sys.stderr.isatty()
    with tqdm(total=len(logs), desc="trials", unit="trial", file=sys.stderr, disable=quiet or len(logs) < 2) as top:
        for name, log in logs:
            with StageBar(log.name, ANALYSIS_STAGES, disable=quiet) as bar:
                try:
                    analysed.append(analyze_results_into(log, out / name, cfg, topic_map=topic_map,
                                                         cache_dir=cache_dir, progress=bar))
                except CobraTwinError as err:
                    failures.append(Failure(log, err))
                    print(f"cobra-twin: {log}: {err}", file=sys.stderr)
            top.update(1)
    # every report, then every recording: a report drawn over an earlier trial's recording
    # (rerun's buffers) peaked 38 MB above the larger trial alone
    for draw_report, draw_recording in ((report, False), (False, recording)):
        extras = planned_stages(draw_report, draw_recording)[len(ANALYSIS_STAGES):]
        for t in analysed if extras else ():
            with StageBar(Path(t.log).name, extras, disable=quiet) as bar:
                # the image index stays open after a report when a recording pass follows
                notes = write_trial_extras(t, topic_map=topic_map, report=draw_report, recording=draw_recording,
                                           progress=bar, close=not (draw_report and recording))[2]
            for note in notes:
                print(f"cobra-twin: {t.folder.name}: {note}", file=sys.stderr)
    return [t.summary for t in analysed], failures


def _ci(ci: tuple[float, float] | None, scale: float = 1.0) -> list[float] | None:
    return None if ci is None else [ci[0] * scale, ci[1] * scale]


def summary(analyses: Sequence[TrialSummary], comparisons: Sequence[TerrainComparison],
            failures: Sequence[Failure]) -> dict[str, Any]:
    return {"schema": "cobra-twin/summary/1",
            "trials": [{"trial_id": a.trial_id, "source": a.source, **a.metrics} for a in analyses],
            "terrain_comparison": [c.to_dict() for c in comparisons],
            "failed": [f.to_dict() for f in failures]}


def _fmt(v: float | None, spec: str) -> str:
    return "-" if v is None or not math.isfinite(v) else format(v, spec)


def _row(a: TrialSummary, name: str) -> str:
    """One trial's line of the table (``-`` where a figure is missing)."""
    s = a.locomotion

    def fig(attr: str, spec: str) -> str:
        return _fmt(getattr(s, attr) if s is not None else None, spec)

    ape = f"{a.ape_percent:.1f}%" if a.ape_percent is not None else "-"
    gap = a.twin_advance_gap
    twin = f"{100 * gap:+.1f}%" if gap is not None and math.isfinite(gap) else "-"
    return (f"{name:<28} {a.terrain:<7} {fig('advance_per_cycle_m', '.3f'):>11} m "
            f"{s.n_cycles if s else 0:>2} {a.pose_source:<8} {fig('speed_mps', '.3f'):>5}/s "
            f"{fig('mean_elec_power_w', '.0f'):>5} W {fig('cot_elec_j_per_kg_m', '.0f'):>8} "
            f"{fig('cot_mech_j_per_kg_m', '.1f'):>8} {ape:>6} "
            f"{_fmt(a.contact_f1, '.2f'):>10} {twin:>6}  "
            f"{'DEGRADED' if a.verdict.degraded else 'ok'}")


def print_table(analyses: Sequence[TrialSummary], comparisons: Sequence[TerrainComparison],
                failures: Sequence[Failure], out: Path) -> None:
    head = (f"{'trial':<28} {'terrain':<7} {'advance/cycle':>13} {'n':>2} {'from':<8} {'speed':>7} "
            f"{'P_elec':>7} {'CoT_elec':>8} {'CoT_mech':>8} {'APE':>6} {'contact F1':>10} {'twin':>6}  verdict")
    print(head)
    print("-" * len(head))
    ids = [a.trial_id for a in analyses]
    for a in analyses:
        name = a.trial_id if ids.count(a.trial_id) == 1 else f"{a.trial_id} ({Path(a.source).name})"
        print(_row(a, name))
    for f in failures:
        print(f"{f.path.name:<28} failed: {f.error}")
    print()
    print("units: advance m of the centre of mass per gait cycle (n whole steady cycles); speed m/s; "
          "P_elec W (servo model, logged currents); CoT J/kg/m; APE RMSE as % of distance (SE(3)); "
          "F1 of per-link contact state; twin: how much farther per cycle the twin, replayed on the trial's "
          "own commands, went than the hardware")
    for a in analyses:
        for r in a.verdict.reasons:
            print(f"{a.trial_id}: degraded: {r}")
        for src, v in a.verdicts.items():
            if src != a.pose_source and v.degraded:
                why = "; ".join(v.reasons)
                print(f"{a.trial_id}: the {src} figures beside the headline rest on degraded input ({why})")
    for c in comparisons:
        lo, hi = c.loss_ci
        cot = (f"; electrical CoT x{c.cot_ratio_elec:.2f} on sand" if c.cot_ratio_elec is not None else "")
        print(f"{c.gait} at {c.freq_hz:g} Hz: {c.sand_advance_m:.3f} m per cycle on sand vs {c.rigid_advance_m:.3f} m "
              f"on rigid ground: {100 * c.loss_fraction:.1f}% of the advance lost on sand "
              f"(95% CI {100 * lo:.1f} to {100 * hi:.1f}%, {c.n_trials['rigid']}+{c.n_trials['sand']} trials){cot}"
              + (f"; DEGRADED: rests on {', '.join(c.degraded_trials)}" if c.degraded_trials else ""))
    print(f"results: {out}")


def finish(analyses: list[TrialSummary], failures: list[Failure], out: Path, as_json: bool, title: str,
           strict: bool, *, report: bool = True) -> int:
    """Write ``summary.json``, ``summary.png`` and the reports, print, and return the exit code."""
    from cobra_twin.jsonio import to_jsonable
    from cobra_twin.pipeline.kept import summary_comparisons
    from cobra_twin.reports.html import write_set_report
    from cobra_twin.reports.summary import summary_figure

    comparisons = summary_comparisons(analyses)
    data = summary(analyses, comparisons, failures)
    try:
        out.mkdir(parents=True, exist_ok=True)
        (out / "summary.json").write_text(json.dumps(data, indent=2, default=to_jsonable), encoding="utf-8")
    except OSError as err:
        raise ConfigError(f"cannot write the summary into {out}: {err}") from err
    if analyses:
        summary_figure([a.plot for a in analyses], out / "summary.png", title)
    page = write_set_report(out) if report else None
    if as_json:
        print(json.dumps(data, default=to_jsonable))
    else:
        print_table(analyses, comparisons, failures, out)
        if page is not None:
            print(f"report: {page} (one report.html per trial beside it)")
        recordings = sorted(out.glob("*/trial.rrd"))
        if recordings:
            print(f"recordings: {', '.join(str(r) for r in recordings)} (open with 'rerun FILE')")
    if failures:
        return max(f.error.exit_code for f in failures)
    degraded = [a.trial_id for a in analyses if a.verdict.degraded]
    if strict and degraded:
        strict_err = DegradedResultError(f"{len(degraded)} trial(s) computed from degraded input: "
                                         f"{', '.join(degraded)} (--strict)")
        print(f"cobra-twin: {strict_err}", file=sys.stderr)
        return DegradedResultError.exit_code
    return 0
