"""Was a trial's headline computed from degraded input? The reasons, in words a person can act on.

A figure is marked degraded when any input it rests on was damaged or missing:

- ingest found defects in a stream the figures use (gaps, non-finite rows, decode failures,
  clock jumps, lost messages or lost parts of the file), what ``cobra-twin inspect`` shows;
- the head estimate was unaided (IMU dead reckoning) for longer than ``max_unaided_s``
  inside the measured cycles: VO lost track, or the cameras stopped;
- the IMU itself had gaps inside the measured cycles;
- a transform the estimate needs was missing and identity was assumed;
- no locomotion figure could be computed at all.

The verdict travels with the figures to the table, the JSON, the figure and, under
``--strict``, the exit code.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

from cobra_twin.estimation.pipeline import EstimateResult
from cobra_twin.ingest import Trial
from cobra_twin.locomotion import Locomotion

#: Roles whose streams every locomotion figure rests on, and those only some rest on.
_ALWAYS = ("joint_states", "joint_commands")
_FOR_ESTIMATE = ("imu",)
_FOR_VO = ("left_image", "right_image")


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


def _stream_defects(trial: Trial, roles: Sequence[str]) -> list[str]:
    out = []
    streams = trial.report.streams
    for role in roles:
        topic = trial.roles.get(role)
        if topic is None or topic not in streams:
            continue
        s = streams[topic]
        found = [f"{n} {what}" for n, what in ((s.n_gaps, "gap(s)"), (s.non_finite, "non-finite row(s)"),
                                                (s.decode_failures, "undecodable message(s)"),
                                                (s.clock_jumps, "clock jump(s)")) if n]
        if found:
            out.append(f"{role} ({topic}): {', '.join(found)}")
    used_topics = {trial.roles[r] for r in roles if r in trial.roles}
    for loss in trial.report.losses:
        if loss.topic in used_topics or not loss.topic or loss.topic.startswith("("):
            what = "messages" if loss.count >= 0 else "part of the file"
            n = f"{loss.count} " if loss.count >= 0 else ""
            out.append(f"lost {n}{what} of {loss.topic or 'the file'}: {loss.reason}")
    return out


def _unaided(est: EstimateResult, t0_s: float, window: tuple[float, float]) -> list[tuple[float, float]]:
    """Stretches of ``window`` (absolute s) with no VO step covering them."""
    if est.vo is None:
        return [window]
    spans = sorted((t0_s + s.t_from_s, t0_s + s.t_s) for s in est.vo.steps)
    out, cursor = [], window[0]
    for a, b in spans:
        if b <= cursor:
            continue
        if a > cursor:
            out.append((cursor, min(a, window[1])))
        cursor = max(cursor, b)
        if cursor >= window[1]:
            break
    if cursor < window[1]:
        out.append((cursor, window[1]))
    return [(a, b) for a, b in out if b > a]


def _imu_t0_s(trial: Trial) -> float:
    return float(trial.table("imu")["t_ns"].min()) * 1e-9


def _estimate_defects(trial: Trial, est: EstimateResult, window: tuple[float, float],
                      max_unaided_s: float, sensors: Sequence[str]) -> list[str]:
    out = [f"estimate: {n}" for n in est.notes if "identity used" in n]
    t0 = _imu_t0_s(trial)
    if "vo" in sensors:
        gaps = [(a, b) for a, b in _unaided(est, t0, window) if b - a > max_unaided_s]
        if gaps:
            total = sum(b - a for a, b in gaps)
            a, b = max(gaps, key=lambda g: g[1] - g[0])
            out.append(f"head estimate unaided (IMU dead reckoning) for {total:.1f} s of the "
                       f"{window[1] - window[0]:.1f} s measured, longest {b - a:.1f} s from "
                       f"t={a - window[0]:+.1f} s into the cycles (VO lost track or the cameras stopped)")
    if est.eskf is not None:
        inside = [(a + t0, b + t0) for a, b in est.eskf.imu_gaps if b + t0 > window[0] and a + t0 < window[1]]
        if inside:
            out.append(f"IMU: {len(inside)} gap(s) inside the measured cycles, longest "
                       f"{max(b - a for a, b in inside):.2f} s")
    return out


def assess(trial: Trial, est: EstimateResult, pose_source: str, loc: Locomotion | None,
           max_unaided_s: float, sensors: Sequence[str]) -> Verdict:
    """The verdict on a trial's headline figures (see the module docstring)."""
    reasons = _stream_defects(trial, _roles_used(pose_source, sensors))
    if loc is None:
        reasons.append("no locomotion figures: the gait could not be segmented or measured (see notes)")
    elif pose_source == "estimate":
        b = loc.segmentation.cycle_bounds_s
        t0 = float(trial.table("joint_states")["t_ns"].min()) * 1e-9
        reasons += _estimate_defects(trial, est, (t0 + float(b[0]), t0 + float(b[-1])), max_unaided_s, sensors)
    reasons = list(dict.fromkeys(reasons))
    return Verdict(bool(reasons), tuple(reasons))

