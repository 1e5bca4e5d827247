"""What the report of a set of trials shows, from the folder ``analyze`` wrote them into.

The sand-versus-rigid table with its intervals (``summary.json``), one row per trial with
a link to its page, Fig. D across gaits and frequencies, cost of transport bars, the twin
gap before and after calibration where a replay ran, and the trials that failed with their
one-line reasons. Strings from the folder are data for the template, which escapes them.
"""

from __future__ import annotations

import json
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any
from urllib.parse import quote

import numpy as np

from cobra_twin.errors import ReportError
from cobra_twin.reports import static
from cobra_twin.reports.folder import TrialResults, is_result_folder
from cobra_twin.reports.trial_page import replay_reason
from cobra_twin.reports.trial_sections import Section


@dataclass(frozen=True)
class TrialRow:
    """One trial of the set: ``label`` (T1, T2, ...: the figures' name for it) and its figures."""

    label: str
    trial_id: str
    href: str
    terrain: str
    gait: str
    freq: str
    advance: str
    n_cycles: str
    source: str
    speed: str
    cot_mech: str
    cot_elec: str
    degraded: bool
    reasons: tuple[str, ...]
    replay: str


@dataclass(frozen=True)
class SetPage:
    """The context of ``set.html.j2``."""

    title: str
    trials: tuple[TrialRow, ...]
    comparisons: tuple[dict[str, str], ...]
    failed: tuple[dict[str, str], ...]
    sections: tuple[Section, ...]
    twin_gap: tuple[tuple[str, str, str], ...]


def trial_folders(out: Path) -> list[Path]:
    """The complete trial result folders directly inside ``out``, by name."""
    return sorted(p for p in out.iterdir() if p.is_dir() and is_result_folder(p)) if out.is_dir() else []


def _summary(out: Path) -> dict[str, Any]:
    p = out / "summary.json"
    if not p.is_file():
        return {}
    try:
        doc = json.loads(p.read_text(encoding="utf-8"))
    except (OSError, ValueError) as err:
        raise ReportError(f"cannot read {p}: {err}; rerun analyze") from err
    return doc if isinstance(doc, dict) else {}


def _f(v: Any, spec: str, scale: float = 1.0) -> str:
    try:
        x = float(v) * scale
    except (TypeError, ValueError):
        return "-"
    return format(x, spec) if np.isfinite(x) else "-"


def _ci(ci: Any, spec: str, scale: float = 1.0) -> str:
    if not isinstance(ci, list | tuple) or len(ci) != 2:
        return "-"
    return f"{_f(ci[0], spec, scale)} to {_f(ci[1], spec, scale)}"


def _row(k: int, folder: Path, res: TrialResults) -> TrialRow:
    h, m, v = res.headline, res.metrics, res.section("verdict")
    return TrialRow(label=f"T{k + 1}", trial_id=res.trial_id, href=f"./{quote(folder.name)}/report.html",
                    terrain=str(m.get("terrain")), gait=str(m.get("gait")), freq=_f(m.get("freq_hz"), ".2f"),
                    advance=_f(h.get("advance_per_cycle_m"), ".3f"), n_cycles=str(h.get("n_cycles", 0)),
                    source=str(res.section("locomotion").get("pose_source", "-")), speed=_f(h.get("speed_mps"), ".3f"),
                    cot_mech=_f(h.get("cot_mech_j_per_kg_m"), ".2f"), cot_elec=_f(h.get("cot_elec_j_per_kg_m"), ".2f"),
                    degraded=bool(v.get("degraded")), reasons=tuple(str(r) for r in v.get("reasons", [])),
                    replay=_replay(res))


def _replay(res: TrialResults) -> str:
    why = replay_reason(res)
    return "run" if why is None else f"not run: {why}" if why else "not run"


def _comparison(c: Mapping[str, Any]) -> dict[str, str]:
    n_t, n_c = c.get("n_trials") or {}, c.get("n_cycles") or {}
    return {"gait": str(c.get("gait")), "freq": _f(c.get("freq_hz"), "g"),
            "rigid": _f(c.get("rigid_advance_m"), ".3f"), "sand": _f(c.get("sand_advance_m"), ".3f"),
            "loss": _f(c.get("loss_fraction"), ".1f", 100.0), "loss_ci": _ci(c.get("loss_ci"), ".1f", 100.0),
            "cot_elec": _f(c.get("cot_ratio_elec"), ".2f"), "cot_elec_ci": _ci(c.get("cot_ratio_elec_ci"), ".2f"),
            "cot_mech": _f(c.get("cot_ratio_mech"), ".2f"), "cot_mech_ci": _ci(c.get("cot_ratio_mech_ci"), ".2f"),
            "n": (f"{n_t.get('rigid', 0)}+{n_t.get('sand', 0)} trials, "
                  f"{n_c.get('rigid', 0)}+{n_c.get('sand', 0)} cycles"),
            "degraded": ", ".join(str(t) for t in c.get("degraded_trials") or [])}


def _fig_d_curve(row: TrialRow, res: TrialResults) -> static.FigDCurve | None:
    curves = res.table("head_advance")
    if curves is None or not len(curves):
        return None
    part = curves[curves["pose_source"] == row.source]
    if not len(part):
        return None
    mean = part.groupby("phase")["head_advance_m"].mean()
    return static.FigDCurve(f"{row.label}: {row.terrain}, {row.gait} at {row.freq} Hz ({row.source})", row.terrain,
                            row.gait,
                            mean.index.to_numpy(np.float64), mean.to_numpy(np.float64))


def _sections(rows: Sequence[TrialRow], results: Sequence[TrialResults]) -> tuple[Section, ...]:
    curves = [c for r, res in zip(rows, results, strict=True) if (c := _fig_d_curve(r, res)) is not None]
    fig_d = (Section("Fig. D across gaits and frequencies", "Mean head advance along the travel axis over each "
                     "trial's steady cycles against gait phase (labels T1, T2, ... as in the table). Source: "
                     "each trial's head_advance.parquet.", image=static.fig_d_set(curves)) if curves else
             Section("Fig. D across gaits and frequencies", "", missing="no trial has head_advance.parquet"))
    bars = [static.TrialBar(r.label, r.terrain, _num(r.cot_mech), _num(r.cot_elec), r.degraded) for r in rows]
    cot = (Section("Cost of transport", "Per trial over its steady cycles, headline head source; hatched: degraded "
                   "input. Source: each trial's metrics.json.", image=static.cot_bars(bars)) if bars else
           Section("Cost of transport", "", missing="no trial was analysed"))
    return fig_d, cot


def _num(s: str) -> float | None:
    try:
        return float(s)
    except ValueError:
        return None


# the replay figures the set page lists per trial: (metrics.json replay.gap key, label, scale, format)
_GAP_FIGURES = (("advance_per_cycle_hw_m", "advance per cycle, hardware (m)", 1.0, ".3f"),
                ("advance_per_cycle_twin_m", "advance per cycle, twin (m)", 1.0, ".3f"),
                ("advance_gap", "advance gap, twin / hardware - 1 (%)", 100.0, "+.1f"),
                ("slip", "slip, 1 - hardware / twin (%)", 100.0, ".1f"),
                ("heading_drift_per_cycle_deg", "heading drift per cycle (deg)", 1.0, "+.1f"),
                ("joint_rms_deg", "joint tracking RMS (deg)", 1.0, ".2f"),
                ("tau_rms_nm", "joint torque RMS error (N m)", 1.0, ".2f"))


def _twin_gap(rows: Sequence[TrialRow], results: Sequence[TrialResults]) -> tuple[tuple[str, str, str], ...]:
    """(trial label with the twin profile, figure, value) for the gap figures of every trial replayed."""
    out = []
    for r, res in zip(rows, results, strict=True):
        rep = res.section("replay")
        gap = rep.get("gap") if isinstance(rep, dict) else None
        if not isinstance(gap, dict):
            continue
        profile = rep.get("profile")
        label = f"{r.label} ({profile.get('name', '?') if isinstance(profile, dict) else '?'} twin)"
        for key, name, scale, spec in _GAP_FIGURES:
            v = gap.get(key)
            if isinstance(v, int | float) and not isinstance(v, bool):
                out.append((label, name, _f(scale * float(v), spec)))
    return tuple(out)


def build_set_page(out: Path, title: str = "cobra-twin: trials") -> SetPage:
    """The set page's context from ``out`` (see the module docstring).

    Raises
    ------
    ReportError
        ``out`` holds neither a ``summary.json`` nor a trial result folder.
    """
    folders = trial_folders(out)
    summary = _summary(out)
    if not folders and not summary:
        raise ReportError(f"{out} holds no trial result folder and no summary.json; give the --out folder of "
                          f"analyze or demo")
    results = [TrialResults.open(f) for f in folders]
    rows = tuple(_row(k, f, r) for k, (f, r) in enumerate(zip(folders, results, strict=True)))
    comps = tuple(_comparison(c) for c in summary.get("terrain_comparison", []) if isinstance(c, dict))
    failed = tuple({"source": str(f.get("source")), "error": str(f.get("error")), "kind": str(f.get("kind"))}
                   for f in summary.get("failed", []) if isinstance(f, dict))
    return SetPage(title, rows, comps, failed, _sections(rows, results), _twin_gap(rows, results))
