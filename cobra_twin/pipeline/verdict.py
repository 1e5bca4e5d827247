"""Was a trial's headline computed from degraded input? The reasons, in words a person can act on.

A figure is marked degraded when any input it rests on was damaged or missing:

- ingest found defects in a stream the figures use (gaps, non-finite rows, decode failures,
  clock jumps, lost messages or lost parts of the file), what ``cobra-twin inspect`` shows;
  a loss ingest could not pin on a topic (a cut file, an unreadable chunk) counts for all;
- the head estimate was unaided (IMU dead reckoning) for longer than ``max_unaided_s``
  inside the measured cycles: no VO step and no accepted position or velocity update
  (contacts, odometry, mocap) covered it, because VO lost track, the cameras stopped, or
  no aiding sensor was chosen at all;
- VO, where chosen, lost track inside the measured cycles even if another sensor aided;
- the IMU itself had gaps inside the measured cycles;
- a transform the estimate needs was missing and identity was assumed;
- no locomotion figure could be computed at all.

The verdict travels with the figures to the table, the JSON, the figure and, under
``--strict``, the exit code.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from cobra_twin.estimation.pipeline import EstimateResult
from cobra_twin.ingest import Loss, StreamStats, Trial
from cobra_twin.locomotion import Locomotion

#: Roles whose streams every locomotion figure rests on, and those only some rest on.
_ALWAYS = ("joint_states", "joint_commands")
_FOR_ESTIMATE = ("imu",)
_FOR_VO = ("left_image", "right_image")

#: Filter updates that bound the drift of position (VO's relative poses are counted from its
#: own steps, which span the interval they measure); an orientation (``ahrs``) does not.
_AIDING_UPDATES = ("abs_pose", "body_velocity", "contact_kinematics")
_AIDING_SENSORS = ("vo", "contacts", "odom", "mocap")

Span = tuple[float, float]


@dataclass(frozen=True)
class Verdict:
    """``degraded`` with its ``reasons`` (empty when the input was whole)."""

    degraded: bool
    reasons: tuple[str, ...] = ()

    def to_dict(self) -> dict[str, object]:
        return {"degraded": self.degraded, "reasons": list(self.reasons)}


def _roles_used(pose_source: str, sensors: Sequence[str]) -> list[str]:
    roles = list(_ALWAYS) + list(_FOR_ESTIMATE) + (list(_FOR_VO) if "vo" in sensors else [])
    return roles + (["mocap"] if pose_source == "mocap" else [])


def _stream_defect(role: str, s: StreamStats, t0_ns: int | None) -> str | None:
    found = [f"{n} {what}" for n, what in ((s.n_gaps, "gap(s)"), (s.non_finite, "non-finite row(s)"),
                                            (s.decode_failures, "undecodable message(s)"),
                                            (s.clock_jumps, "clock jump(s)")) if n]
    if not found:
        return None
    if s.gaps:
        a, b = max(s.gaps, key=lambda g: g[1] - g[0])
        at = f" at t={(a - t0_ns) * 1e-9:.2f} s" if t0_ns is not None else ""
        found[0] += f" (longest {(b - a) * 1e-9:.2f} s{at})"
    return f"{role} ({s.topic}): {', '.join(found)}"


def _loss_reason(loss: Loss) -> str:
    where = "the file" if loss.topic in ("", "*") else loss.topic
    if loss.count < 0:
        return f"lost part of the file: {loss.reason}" if where == "the file" else \
            f"lost part of {where}: {loss.reason}"
    return f"lost {loss.count} message(s) of {where}: {loss.reason}"


def _stream_defects(trial: Trial, roles: Sequence[str]) -> list[str]:
    streams = trial.report.streams
    js = streams.get(trial.roles.get("joint_states", ""))
    t0_ns = js.t_first_ns if js is not None else None
    out = []
    for role in roles:
        s = streams.get(trial.roles.get(role, ""))
        if s is not None and (d := _stream_defect(role, s, t0_ns)):
            out.append(d)
    used_topics = {trial.roles[r] for r in roles if r in trial.roles}
    # "*", "<channel 3>", "<connection 3>": ingest could not say which stream lost it
    out += [_loss_reason(loss) for loss in trial.report.losses
            if loss.topic in used_topics or not loss.topic or loss.topic[0] in "*<("]
    return out


def _uncovered(spans: Sequence[Span], window: Span) -> list[Span]:
    """Stretches of ``window`` that no span covers (a zero-length span marks an instant)."""
    out, cursor = [], window[0]
    for a, b in sorted(spans):
        if b < cursor:
            continue
        if a > cursor:
            out.append((cursor, min(a, window[1])))
        cursor = max(cursor, b)
        if cursor >= window[1]:
            break
    if cursor < window[1]:
        out.append((cursor, window[1]))
    return [(a, b) for a, b in out if b > a]


def _vo_spans(est: EstimateResult, t0_s: float) -> list[Span]:
    return [] if est.vo is None else [(t0_s + s.t_from_s, t0_s + s.t_s) for s in est.vo.steps]


def _update_spans(est: EstimateResult, t0_s: float) -> list[Span]:
    """Accepted position/velocity updates of the filter, as instants (absolute s)."""
    if est.eskf is None:
        return []
    u = est.eskf.updates
    t = u.loc[u["accepted"].astype(bool) & u["kind"].isin(_AIDING_UPDATES), "t_s"].to_numpy(np.float64)
    return [(t0_s + x, t0_s + x) for x in t]


def _imu_t0_s(trial: Trial) -> float:
    return float(trial.table("imu")["t_ns"].min()) * 1e-9


def _describe(gaps: Sequence[Span], window: Span) -> str:
    total = sum(b - a for a, b in gaps)
    a, b = max(gaps, key=lambda g: g[1] - g[0])
    return (f"for {total:.1f} s of the {window[1] - window[0]:.1f} s measured, longest {b - a:.1f} s "
            f"from t={a - window[0]:+.1f} s into the cycles")


def _aiding_defects(est: EstimateResult, t0: float, window: Span, max_unaided_s: float,
                    sensors: Sequence[str]) -> list[str]:
    aiding = [s for s in sensors if s in _AIDING_SENSORS]
    vo = _vo_spans(est, t0)
    unaided = [g for g in _uncovered(vo + _update_spans(est, t0), window) if g[1] - g[0] > max_unaided_s]
    lost_vo = [g for g in _uncovered(vo, window) if g[1] - g[0] > max_unaided_s] if "vo" in sensors else []
    if not aiding:
        why = f"no aiding sensor among {'+'.join(sensors)}: add vo, contacts or odom to the sensors"
    elif aiding == ["vo"]:
        why = "VO lost track or the cameras stopped"
    else:
        why = f"no step or accepted update from {'+'.join(aiding)}"
    out = [f"head estimate unaided (IMU dead reckoning) {_describe(unaided, window)} ({why})"] if unaided else []
    if lost_vo and (not unaided or aiding != ["vo"]):
        out.append(f"VO: no visual odometry {_describe(lost_vo, window)} (VO lost track or the cameras stopped)")
    return out


def _estimate_defects(trial: Trial, est: EstimateResult, window: Span,
                      max_unaided_s: float, sensors: Sequence[str]) -> list[str]:
    out = [f"estimate: {n}" for n in est.notes if "identity used" in n]
    t0 = _imu_t0_s(trial)
    out += _aiding_defects(est, t0, window, max_unaided_s, sensors)
    if est.eskf is not None:
        inside = [(a + t0, b + t0) for a, b in est.eskf.imu_gaps if b + t0 > window[0] and a + t0 < window[1]]
        if inside:
            out.append(f"IMU: {len(inside)} gap(s) inside the measured cycles, longest "
                       f"{max(b - a for a, b in inside):.2f} s")
    return out


def assess(trial: Trial, est: EstimateResult, pose_source: str, loc: Locomotion | None,
           max_unaided_s: float, sensors: Sequence[str], why_no_figures: str = "") -> Verdict:
    """The verdict on the figures from one head source (see the module docstring).

    ``why_no_figures``: what stopped the locomotion stage, when ``loc`` is None.
    """
    reasons = _stream_defects(trial, _roles_used(pose_source, sensors))
    if loc is None:
        reasons.append("no locomotion figures: " + (why_no_figures or "the gait could not be segmented or measured"))
    elif pose_source == "estimate":
        b = loc.segmentation.cycle_bounds_s
        t0 = float(trial.table("joint_states")["t_ns"].min()) * 1e-9
        reasons += _estimate_defects(trial, est, (t0 + float(b[0]), t0 + float(b[-1])), max_unaided_s, sensors)
    reasons = list(dict.fromkeys(reasons))
    return Verdict(bool(reasons), tuple(reasons))


def input_verdict(trial: Trial, roles: Sequence[str]) -> Verdict:
    """The verdict on figures that rest on ``roles`` alone: what ingest found wrong in them.

    For the verbs that run one stage (``estimate``, ``contacts``); :func:`assess` judges a
    whole analysis.
    """
    reasons = list(dict.fromkeys(_stream_defects(trial, roles)))
    return Verdict(bool(reasons), tuple(reasons))
