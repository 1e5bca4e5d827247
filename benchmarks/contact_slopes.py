"""The contact detector on inclined rigid ground: stand-in members on slopes of 0, 5 and 10 deg.

The stand-in family's grounds are all level (``cobra_twin.datasets.standin_family``), and the
contact constraint of ``estimation/contacts/play_fit.py`` puts the loaded links onto a plane
LEVEL in the head attitude's world frame. The paper's COBRA sidewinds on "flat or low inclined
surfaces"; this benchmark measures what an incline does. Members: the default robot (flat
shell, backlash 2-10 deg drawn per joint, as ``rigid_nominal``) on ``SlopeTerrain`` (a rigid
plane descending toward world +x, friction ``--mu``, contact stiffness 1e4 N/m and damping
1e3 N s/m per link as ``rigid_nominal``), at each slope of ``SLOPES_DEG`` and four trial seeds
whose drawn start heading lays the body across the fall line (:data:`HEADING_SEEDS`: seeds 22
and 19 head -100 and -79 deg from +x, seeds 7 and 9 +100 deg), so that the sidewinding travel,
about normal to the body, runs up the slope (``a``, ``c``) or down it (``b``, ``d``; the measured
travel is in the output: ``travel_downhill_m``, ``rise_m``). They are NOT members of the family
(the leave-out study is unchanged); their logs are cached beside the family's
(``standin_family.member_log``, ``--cache``).

Each member is scored as the study scores the shipped detector (``score_study.score_shipped``:
the built-in fusion constants, every figure of ``score_family.scores``: stance state F1 at 1 /
2 / 5 % of the weight, onset and lift-off F1 within 5 % of the gait period, duty error, the
first lift-off after the still start), in these variants:

- ``shipped``: as ``analyze`` ran it on these logs before the play fit shipped, whose metadata
  names the terrain ``slope``: no kind of ground (``detect.GROUND_OF_TERRAIN``), so the force
  alone decides, on the torque-sign model's link angles (``shipped+fit guard`` below is how
  ``analyze`` runs it now: ``detect.shipped_play_fit``);
- ``rigid``: the log taken as rigid ground (``ground="rigid"``: force and kinematic gap fused
  with the rigid constants), as on the family's rigid members and as a field log of an
  inclined rigid ground labelled ``rigid`` would be read;
- ``+fit``: each of those with the contact constraint's link angles (``play_fit_gap_m`` 5 mm,
  as ``contact_accuracy.py --shipped-play-fit 0.005``), the plane level;
- ``+fit tilt``: the same with the plane tilted as the trial's loaded links show
  (``play_fit_plane="trial"``, see ``play_fit.plane_tilt``), and ``+fit joint`` with that tilt
  fitted together with the play offsets (``play_fit_plane="joint"``);
- ``+fit guard``: ``+fit`` with the guard at :data:`PLAY_FIT_GUARD` m (back to the first pass
  where the loaded links lie further off one plane through the still start: ``play_fit_guard.still_misfit``).

Beside the scores, from the truth (evaluation only): the still start's creep (the centre of
mass's displacement from 0.5 s to the end of the still start, mm: the robot must not slide
off), the travel after it (displacement along the fall line +x, m, and its rise, m), and the
plane tilt each tilted plane finds (deg, and the direction it falls toward, deg from the
filter's +x).
Run: ``PYTHONPATH=. .venv/bin/python benchmarks/contact_slopes.py [--family]`` (about 1.5 min of CPU;
``--family``: also the tilts found on the family); the last line is one JSON object. The measured
table and what it shows are in ``estimation/contacts/play_fit.py``'s module doc.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

SLOPES_DEG = (0.0, 5.0, 10.0)
#: trial seeds whose drawn start heading lays the body across the fall line (world +x):
#: 22 -> -100.2, 7 -> +99.5, 19 -> -78.8, 9 -> +100.4 deg (``TrialConfig.seeds_of``: the trial draws its heading)
HEADING_SEEDS = {"a": 22, "b": 7, "c": 19, "d": 9}
PLAY_FIT_GAP_M = 0.005
#: the play fit's guard of the ``+fit guard`` variants (m; ``play_fit_guard.still_misfit``, ``falls_back``)
PLAY_FIT_GUARD = 0.012
#: (label, kind of ground in place of the log's, play fit gap scatter m, play fit plane, guard)
VARIANTS = (("shipped", None, None, "level", None), ("shipped+fit", None, PLAY_FIT_GAP_M, "level", None),
            ("shipped+fit guard", None, PLAY_FIT_GAP_M, "level", PLAY_FIT_GUARD),
            ("shipped+fit tilt", None, PLAY_FIT_GAP_M, "trial", None),
            ("shipped+fit joint", None, PLAY_FIT_GAP_M, "joint", None),
            ("rigid", "rigid", None, "level", None), ("rigid+fit", "rigid", PLAY_FIT_GAP_M, "level", None),
            ("rigid+fit guard", "rigid", PLAY_FIT_GAP_M, "level", PLAY_FIT_GUARD),
            ("rigid+fit tilt", "rigid", PLAY_FIT_GAP_M, "trial", None),
            ("rigid+fit joint", "rigid", PLAY_FIT_GAP_M, "joint", None))
#: the still start's first part, settling from the start pose, not counted in its creep (s)
SETTLE_S = 0.5


def members(mu: float = 0.5) -> list[Any]:
    """The slope members (``standin_family.Member``), per heading seed and slope."""
    from cobra_twin.datasets.standin_family import Member

    return [Member(f"slope{a:g}_{side}", terrain="slope",
                   terrain_params=(("angle_deg", a), ("mu", mu), ("stiffness_n_per_m", 1.0e4),
                                   ("damping_ns_per_m", 1.0e3)), seed=seed)
            for side, seed in HEADING_SEEDS.items() for a in SLOPES_DEG]


def motion_truth(path: Path, still_s: float) -> dict[str, float]:
    """From the log's true centre of mass: the still start's creep (mm) and the travel after it."""
    from cobra_twin.ingest import open_trial

    com = open_trial(path).table("groundtruth_com")
    t = (com["t_ns"].to_numpy(np.int64) - int(com["t_ns"].iloc[0])) * 1e-9
    p = com[["x_m", "y_m", "z_m"]].to_numpy(float)
    a, b = p[int(np.searchsorted(t, SETTLE_S))], p[min(int(np.searchsorted(t, still_s)), len(p) - 1)]
    return {"still_creep_mm": 1000.0 * float(np.linalg.norm(b - a)), "travel_downhill_m": float(p[-1, 0] - b[0]),
            "travel_across_m": float(p[-1, 1] - b[1]), "rise_m": float(p[-1, 2] - b[2])}


def plane_found(run: Any, plane: str = "trial") -> dict[str, float]:
    """The plane the trial fit finds on a member (a log without a kind of ground read as rigid
    ground): its tilt (deg) and the direction it falls toward (deg from +x, the head attitude's
    world frame)."""
    from cobra_twin.estimation.contacts.detect import make_detector
    from cobra_twin.estimation.contacts.score_family import MAIN

    det = make_detector(MAIN, run.model, **{**run.params, "ground": run.params.get("ground") or "rigid", "play_fit_gap_m": PLAY_FIT_GAP_M,
                                            "play_fit_plane": plane})
    gx, gy = det.detect(run.motion, run.period_s).thresholds["play_fit_tilt"]
    return {"tilt_deg": math.degrees(math.atan(math.hypot(gx, gy))),
            "fall_dir_deg": math.degrees(math.atan2(-gy, -gx))}


def score_variants(runs: list[Any], planes: tuple[str, ...]) -> dict[str, Any]:
    """Every variant of :data:`VARIANTS` on every run (``score_shipped``'s per-member figures)."""
    from cobra_twin.estimation.contacts.score_study import score_shipped

    out: dict[str, Any] = {}
    for label, ground, gap_m, plane, guard in VARIANTS:
        if plane != "level" and plane not in planes:
            continue
        print(f"-- {label}", file=sys.stderr)
        over = {**({} if ground is None else {"ground": ground}),
                **({} if plane == "level" else {"play_fit_plane": plane})}
        shaped = [replace(r, params={**r.params, **over}) for r in runs]
        out[label] = score_shipped(shaped, {}, play_fit=gap_m, play_fit_guard=guard)["per_member"]
    return out


def table(scored: dict[str, Any]) -> str:
    """One line per member and variant: the study's figures."""
    lines = [f"{'member':12s} {'variant':17s} F1 1/2/5 %          onset  liftoff  duty   first lift-off"]
    for name in next(iter(scored.values())):
        for label, per in scored.items():
            r = per[name]
            lines.append(f"{name:12s} {label:17s} {r['state_f1_1pct']:.3f} {r['state_f1_2pct']:.3f} "
                         f"{r['state_f1_5pct']:.3f}  {r['onset_f1_5pct_2pct']:.2f}   {r['liftoff_f1_5pct_2pct']:.2f}     "
                         f"{r['duty_error_2pct']:.3f}  {1000 * r['first_liftoff_error_s']:+.0f} ms")
    return "\n".join(lines)


def family_planes(cache: Path, planes: tuple[str, ...]) -> dict[str, dict[str, dict[str, float]]]:
    """:func:`plane_found` on every member of the stand-in family (their grounds are level)."""
    from cobra_twin.datasets.standin_family import STILL_S, family, member_log
    from cobra_twin.estimation.contacts import score_family as sf

    out = {}
    for m in family():
        run = sf.read_member(sf.FamilyLog(m.name, m.ground, m.freq_hz, STILL_S, False, member_log(m, cache),
                                          m.describe()))
        if run.params.get("backlash_rad"):  # without play there is no play fit
            out[m.name] = {plane: plane_found(run, plane) for plane in planes}
            print(f"{m.name}: planes {out[m.name]}", file=sys.stderr)
    return out


def main(argv: list[str] | None = None) -> int:
    from cobra_twin.datasets.standin_family import STILL_S, member_log
    from cobra_twin.estimation.contacts import score_family as sf

    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--cache", type=Path, default=Path.home() / ".cache" / "cobra-twin" / "contact_family")
    ap.add_argument("--mu", type=float, default=0.5, help="the slope's friction coefficient")
    ap.add_argument("--planes", default="trial,joint",
                    help="the tilted planes of the play fit scored beside the level one (comma-separated, of "
                         "play_fit.PLANES; 'none' for none)")
    ap.add_argument("--family", action="store_true",
                    help="also the plane tilt the trial fit finds on every member of the stand-in family (level grounds)")
    args = ap.parse_args(argv)
    c0, t0 = time.process_time(), time.perf_counter()
    runs, truth = [], {}
    for m in members(args.mu):
        log = member_log(m, args.cache)
        runs.append(sf.read_member(sf.FamilyLog(m.name, m.ground, m.freq_hz, STILL_S, False, log, m.describe())))
        truth[m.name] = {"log": log.name, "angle_deg": dict(m.terrain_params)["angle_deg"], "seed": m.seed,
                         **motion_truth(log, STILL_S)}
        print(f"{m.name}: {log.name} {truth[m.name]}", file=sys.stderr)
    planes = tuple(p for p in args.planes.split(",") if p and p != "none")
    for r in runs:
        for plane in planes:
            truth[r.member.name][f"plane_found_{plane}"] = found = plane_found(r, plane)
            print(f"{r.member.name}: {plane} plane {found}", file=sys.stderr)
    family = family_planes(args.cache, planes) if args.family else None
    scored = score_variants(runs, planes)
    print(table(scored), file=sys.stderr)
    print(json.dumps({"members": truth, "mu": args.mu, "play_fit_gap_m": PLAY_FIT_GAP_M, "scores": scored, "family_planes": family,
                      "cpu_s": time.process_time() - c0, "wall_s": time.perf_counter() - t0}, default=float))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
