"""What one trial's report page shows, gathered from its result folder (see ``folder``).

Builds the template's context: the verdict first (degraded inputs and reasons, what was
skipped and why), metadata, headline figures, then one section per figure, each either a
picture, an interactive plot, or the reason it is missing. Every string taken from the
folder may have come from a log and is handed to the template as data (the template
escapes it); nothing here builds HTML.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from cobra_twin.reports import static
from cobra_twin.reports.folder import RUN_SOURCES, TrialResults
from cobra_twin.reports.trial_sections import Section, trial_sections


@dataclass(frozen=True)
class Fact:
    """One headline figure: ``label``, formatted ``value``, ``unit``, and where it comes from."""

    label: str
    value: str
    unit: str
    source: str = ""


@dataclass(frozen=True)
class TrialPage:
    """The context of ``trial.html.j2``."""

    trial_id: str
    degraded: bool
    reasons: tuple[str, ...]
    other_verdicts: tuple[tuple[str, tuple[str, ...]], ...]
    skipped: tuple[str, ...]
    replay: str
    metadata: tuple[tuple[str, str], ...]
    header: tuple[tuple[str, str], ...]
    facts: tuple[Fact, ...]
    sections: tuple[Section, ...]
    validation: tuple[dict[str, Any], ...]
    losses: tuple[str, ...]
    missing_roles: tuple[str, ...]
    ingest_notes: tuple[str, ...]
    extra: dict[str, Any] = field(default_factory=dict)


def _fmt(v: Any, spec: str) -> str:
    try:
        x = float(v)
    except (TypeError, ValueError):
        return "-"
    return format(x, spec) if np.isfinite(x) else "-"


def replay_reason(res: TrialResults) -> str | None:
    """None when a replay ran (the folder has the twin's run), else why not ("" when unsaid)."""
    if res.has_table("run_twin"):
        return None
    rep = res.metrics.get("replay")
    if isinstance(rep, dict) and rep.get("reason"):
        return str(rep["reason"])
    return rep if isinstance(rep, str) else ""


def replay_status(res: TrialResults) -> str:
    """What the page says of the twin replay: run, or not run and why (metrics.json ``replay``)."""
    why = replay_reason(res)
    if why is None:
        return "replay run: the twin driven by the trial's commands (run_twin.parquet)"
    return f"replay not run: {why}" if why else \
        "replay not run (the result folder has no twin run and metrics.json no replay section)"


#: metrics.json section -> what it holds, for "not computed by this verb"
_STAGES = {"locomotion": "locomotion figures", "estimate": "head estimate", "contacts": "contact inference"}


def not_run_by_verb(res: TrialResults, section: str) -> str | None:
    """Why ``section`` is absent when the verb that wrote the folder does not compute it."""
    if section in res.metrics:
        return None
    return f"{_STAGES.get(section, section)}: not computed by the '{res.metrics.get('verb', '?')}' verb"


def _skipped(res: TrialResults) -> tuple[str, ...]:
    out = [str(n) for n in res.metrics.get("notes", [])]
    out += [why for s in _STAGES if (why := not_run_by_verb(res, s)) is not None]
    if "locomotion" in res.metrics and not res.section("locomotion").get("by_source"):
        out.append("no locomotion figures from any head source")
    if "estimate" in res.metrics and not res.section("estimate").get("evaluation"):
        out.append("estimate not scored: the log has no reference (mocap or simulated truth)")
    if "contacts" in res.metrics and "score" not in res.section("contacts"):
        out.append("contacts not scored: the log has no contact truth")
    return tuple(out)


def _facts(res: TrialResults) -> tuple[Fact, ...]:
    h = res.headline
    src = str(res.section("locomotion").get("pose_source", "-"))
    cycles = res.table("cycles")
    run = next((t for s in RUN_SOURCES if (t := res.table(f"run_{s}", ["t_s"])) is not None), None)
    duration = float(run["t_s"].iloc[-1] - run["t_s"].iloc[0]) if run is not None and len(run) else None
    head = cycles[cycles["pose_source"] == src] if cycles is not None and len(cycles) else None
    distance = float(head["com_advance_m"].sum()) if head is not None else None
    iv = static.t_interval(head["com_advance_m"].to_numpy(np.float64)) if head is not None else None
    ev = res.section("estimate").get("evaluation") or {}
    return (
        Fact("duration of the run", _fmt(duration, ".1f"), "s", "joint states"),
        Fact("whole steady cycles", str(h.get("n_cycles", 0)), "", "segmented from /joint_commands"),
        Fact("distance over the steady cycles", _fmt(distance, ".3f"), "m", f"centre of mass, {src}"),
        Fact("head path length (estimate)", _fmt(res.section("estimate").get("path_length_m"), ".2f"), "m",
             "IMU + VO estimate, whole log"),
        Fact("speed", _fmt(h.get("speed_mps"), ".3f"), "m/s", f"centre of mass, {src}"),
        Fact("advance per cycle", _fmt(h.get("advance_per_cycle_m"), ".3f"), "m",
             f"centre of mass, {src}" + (f"; 95 % t-interval {_fmt(iv.lo, '.3f')} to {_fmt(iv.hi, '.3f')} m "
                                         f"over {iv.n} cycles" if iv is not None else "")),
        Fact("head advance per cycle (Fig. D quantity)", _fmt(h.get("head_advance_per_cycle_m"), ".3f"), "m", src),
        Fact("cost of transport, mechanical", _fmt(h.get("cot_mech_j_per_kg_m"), ".2f"), "J/(kg m)",
             "|tau dq| in the gait band"),
        Fact("cost of transport, electrical", _fmt(h.get("cot_elec_j_per_kg_m"), ".2f"), "J/(kg m)",
             "servo model on the logged currents"),
        Fact("mean electrical power", _fmt(h.get("mean_elec_power_w"), ".1f"), "W", "steady cycles"),
        Fact("estimate APE RMSE", _fmt(ev.get("ape_rmse_m"), ".4f"), "m",
             f"{_fmt(ev.get('ape_rmse_percent_of_distance'), '.2f')} % of distance, {ev.get('align', '-')} aligned"
             if ev else "no reference"),
        Fact("contact state F1", _fmt((res.section("contacts").get("score") or {}).get("state_f1"), ".2f"), "",
             "against the log's contact truth"),
    )


def _validation(res: TrialResults) -> tuple[tuple[dict[str, Any], ...], tuple[str, ...], tuple[str, ...],
                                           tuple[str, ...]]:
    v = res.diagnostics.get("validation") or {}
    streams = v.get("streams") or {}
    rows = tuple({"topic": s.get("topic", name), "type": s.get("msgtype", ""), "count": s.get("count", 0),
                  "rate": _fmt(s.get("rate_hz"), ".1f"), "duration": _fmt(s.get("duration_s"), ".1f"),
                  "gaps": s.get("n_gaps", 0), "ooo": s.get("out_of_order", 0), "dup": s.get("duplicates", 0),
                  "nan": s.get("non_finite", 0), "jumps": s.get("clock_jumps", 0),
                  "failed": s.get("decode_failures", 0)}
                 for name, s in streams.items() if isinstance(s, dict))
    losses = tuple(str(x) for x in v.get("losses") or [])
    missing = tuple(str(x) for x in v.get("missing_roles") or [])
    return rows, losses, missing, tuple(str(x) for x in v.get("notes") or [])


def build_trial_page(res: TrialResults) -> TrialPage:
    """The context of one trial's page (see the module docstring)."""
    verdict = res.section("verdict")
    head = res.section("locomotion").get("pose_source")
    others = tuple((str(src), tuple(str(r) for r in v.get("reasons", [])))
                   for src, v in (res.section("locomotion").get("verdict_by_source") or {}).items()
                   if src != head and isinstance(v, dict) and v.get("degraded"))
    rows, losses, missing, notes = _validation(res)
    meta: Mapping[str, Any] = res.section("metadata")
    header = tuple((k, str(res.metrics.get(k))) for k in ("trial_id", "source", "verb", "schema", "t0_ns"))
    header += (("body frame of the estimate", str(res.diagnostics.get("body_frame", "-"))),)
    return TrialPage(trial_id=res.trial_id, degraded=bool(verdict.get("degraded")),
                     reasons=tuple(str(r) for r in verdict.get("reasons", [])), other_verdicts=others,
                     skipped=_skipped(res), replay=replay_status(res),
                     metadata=tuple((str(k), str(v)) for k, v in meta.items()), header=header, facts=_facts(res),
                     sections=trial_sections(res), validation=rows, losses=losses, missing_roles=missing,
                     ingest_notes=notes)
