"""Where stance starts on sand: per-trial gap mid-points compared on the stand-in family (issue 12).

On deformable ground the residual detector's gap fusion puts its mid-point at a fraction of
one per-trial length. This study compares three such lengths on the family's sand members,
each with its constants (fraction, scale ratio, switch cost, force term) chosen ONLY on the
training members (``standin_family.TRAIN``) by the leave-out study's own objective
(``score_family.objective``, then its still-start hold), every figure then measured on the
held-out sand members:

- ``depth``: the trial's agreement stance depth (``contacts.depth``): the detector's default,
  chosen by ``score_family.choose`` exactly as ``contact_accuracy.py --leave-out`` does;
- ``surface``: the sand surface's height above the plane under the body, per sample, from the
  support stiffness fitted to the trial's forces and gaps (``contacts.surface``): the gaps are
  handed to the fusion in units of that level;
- ``events``: the median gap at the estimated force's stance events (``surface.event_gap``).

Beside them, per member, the ``oracle``: the fixed mid-point, scale and switch cost best on
that member's OWN truth (a ceiling of any one-number-per-trial mid-point, not a detector).

Usage: ``python benchmarks/sand_surface_study.py`` (the family's logs from the cache of
``contact_accuracy.py``). The last stdout line is one JSON object.
"""

from __future__ import annotations

import argparse
import itertools
import json
import sys
import time
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

from contact_accuracy import family_logs
from cobra_twin.contract import GRAVITY_MPS2
from cobra_twin.estimation.contacts import score_family as sf
from cobra_twin.estimation.contacts.detect import ForceFit, ResidualDetector, make_detector
from cobra_twin.estimation.contacts.events import GapFusion
from cobra_twin.estimation.contacts.still import PLAY_FRACTION, find_still_start
from cobra_twin.estimation.contacts.surface import event_gap, fit_compliance

#: the candidates' grids: fraction of the per-trial length, scale as a fraction of the mid-point
FRACTIONS = {"surface": (0.6, 0.8, 1.0, 1.25, 1.5, 2.0), "events": (1.5, 2.0, 2.5, 3.0, 3.5, 4.0)}
SCALES = (0.15, 0.3, 0.6)
COSTS = (5.0, 10.0, 20.0)
FIGURES = ("state_f1_2pct", "onset_f1_5pct_2pct", "liftoff_f1_5pct_2pct", "duty_error_2pct", "first_liftoff_error_s")


def _detector(run: sf.MemberRun) -> ResidualDetector:
    det = make_detector(sf.MAIN, run.model, **run.params)
    assert isinstance(det, ResidualDetector)
    return det


def lengths(run: sf.MemberRun, fit: ForceFit) -> dict[str, Any]:
    """The member's per-trial lengths: stance depth (m), fitted stiffness (N/m), the surface level
    (N,) (m) and the gap at the force's stance events (m)."""
    det = _detector(run)
    still = find_still_start(run.motion.t_s, run.motion.q_rad, play_rad=det.backlash_rad,
                             play_fraction=det.still_play_fraction)
    use = run.motion.t_s >= still.end_s
    weight = run.model.total_mass_kg * GRAVITY_MPS2
    surf = fit_compliance(fit.forces.fn_n, fit.forces.gap_m, weight,
                          len(run.model.link_names) * 2.0 * run.model.radius_m, use)
    off = max(det.hysteresis.f_off_n, 0.02 * weight)  # the stance threshold of the force term
    ev = event_gap(fit.forces.fn_n, fit.forces.gap_m, run.motion.t_s, off, det.hysteresis.min_dwell_s, use)
    depth = fit.depth.depth_m if fit.depth is not None else float("nan")
    return {"depth_m": depth, "stiffness_n_per_m": surf.stiffness_n_per_m, "level_m": surf.level_m,
            "event_gap_m": ev}


def in_units(fit: ForceFit, unit_m: float | np.ndarray) -> ForceFit:
    """The force fit with its gaps divided by ``unit_m`` (a length, or one per sample (N,))."""
    u = np.asarray(unit_m, float)
    return replace(fit, forces=replace(fit.forces, gap_m=fit.forces.gap_m / (u[:, None] if u.ndim else u)))


def candidate_fits(kind: str, run: sf.MemberRun, fit: ForceFit, lens: dict[str, Any]) -> ForceFit | None:
    """The force fit a candidate decides from (gaps in units of its length); None if the length is missing."""
    unit = lens["level_m"] if kind == "surface" else lens["event_gap_m"]
    return in_units(fit, unit) if np.all(np.isfinite(unit)) else None


def fusions(kind: str) -> list[GapFusion]:
    """The candidate's grid (mid-point in units of its length)."""
    return [GapFusion(gap_mid_m=f, gap_scale_m=sc * f, switch_cost=c, force_weight_fraction=fw, gap_clip_on=cap)
            for f, sc, c, (fw, cap) in itertools.product(FRACTIONS[kind], SCALES, COSTS,
                                                          itertools.product((None, 0.02), (None, 1.0)))]


def row(run: sf.MemberRun, fit: ForceFit, fusion: GapFusion, play: float | None = None) -> dict[str, Any]:
    return sf.scores(run, *sf.detect(run, sf.MAIN, fusion, play, fit=fit))


def choose_candidate(kind: str, train: list[tuple[sf.MemberRun, ForceFit, dict[str, Any]]]) -> tuple[GapFusion, float]:
    """The candidate's grid point with the best mean objective on the training members, then its hold."""
    fits = [(r, candidate_fits(kind, r, f, lens)) for r, f, lens in train]
    ok = [(r, f) for r, f in fits if f is not None]
    best = max(fusions(kind), key=lambda fu: float(np.mean([sf.objective(row(r, f, fu)) for r, f in ok])))
    holds = {p: float(np.mean([sf.hold_objective(row(r, f, best, p)) for r, f in ok]))
             for p in sf.GRID["still_play_fraction"] if p is not None}
    top = max(holds.values())
    play = PLAY_FRACTION if holds.get(PLAY_FRACTION) == top else next(p for p, v in holds.items() if v == top)
    return best, float(play)


def oracle(run: sf.MemberRun, fit: ForceFit) -> dict[str, Any]:
    """The fixed mid-point grid point best on the member's own truth (a ceiling)."""
    cands = [GapFusion(gap_mid_m=m, gap_scale_m=m * sc, switch_cost=c, force_weight_fraction=0.02)
             for m, sc, c in itertools.product((0.015, 0.02, 0.025, 0.03, 0.035, 0.04, 0.05, 0.06, 0.07),
                                               SCALES, COSTS)]
    rows = [(row(run, fit, fu), fu) for fu in cands]
    best, fu = max(rows, key=lambda rf: sf.objective(rf[0]))
    return {**{k: best[k] for k in FIGURES}, "objective": sf.objective(best), "gap_mid_m": fu.gap_mid_m,
            "gap_scale_m": fu.gap_scale_m, "switch_cost": fu.switch_cost}


def _summary(r: dict[str, Any]) -> dict[str, float]:
    return {**{k: float(r[k]) for k in FIGURES}, "objective": sf.objective(r)}


def _line(name: str, kind: str, r: dict[str, float]) -> str:
    return (f"{name:16s} {kind:8s} stance F1 {r['state_f1_2pct']:.3f} onset 5% {r['onset_f1_5pct_2pct']:.2f} "
            f"lift-off 5% {r['liftoff_f1_5pct_2pct']:.2f} duty err {r['duty_error_2pct']:.3f} first lift-off "
            f"{1000 * r['first_liftoff_error_s']:+.0f} ms objective {r['objective']:.2f}")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--cache", type=Path, default=Path.home() / ".cache" / "cobra-twin" / "contact_family")
    args = ap.parse_args(argv)
    t0 = time.perf_counter()
    logs = [m for m in family_logs(args.cache) if m.ground == "sand"]
    runs = [sf.read_member(m) for m in logs]
    data = [(r, sf.force_fit(r)) for r in runs]
    data3 = [(r, f, lengths(r, f)) for r, f in data]
    train = [d for d in data3 if d[0].member.train]
    choice = sf.choose([r for r, _, _ in train])
    chosen = {k: choose_candidate(k, train) for k in ("surface", "events")}
    out: dict[str, Any] = {"study": "sand surface", "train": [r.member.name for r, _, _ in train],
                           "chosen": {k: {"gap_mid_fraction": fu.gap_mid_m, "scale_fraction": fu.gap_scale_m / fu.gap_mid_m,
                                          "switch_cost": fu.switch_cost, "force_weight_fraction": fu.force_weight_fraction,
                                          "gap_clip_on": fu.gap_clip_on, "still_play_fraction": p}
                                      for k, (fu, p) in chosen.items()},
                           "depth_choice": choice["deformable"]["chosen"], "members": {}}
    for r, fit, lens in data3:
        rows = {"depth": _summary(row(r, fit, sf.fusion_for(choice, r) or GapFusion(0.04, 0.024),
                                      sf.play_fraction_for(choice, r)))}
        for kind, (fu, play) in chosen.items():
            cf = candidate_fits(kind, r, fit, lens)
            if cf is not None:
                rows[kind] = _summary(row(r, cf, fu, play))
        rows["oracle"] = oracle(r, fit)
        for kind, v in rows.items():
            print(_line(r.member.name, kind, v), file=sys.stderr)
        out["members"][r.member.name] = {
            "held_out": not r.member.train, **rows,
            "lengths": {"depth_m": lens["depth_m"], "stiffness_n_per_m": lens["stiffness_n_per_m"],
                        "level_median_m": float(np.nanmedian(lens["level_m"])) if np.isfinite(lens["level_m"]).any()
                        else float("nan"), "event_gap_m": lens["event_gap_m"]}}
    held = [v for v in out["members"].values() if v["held_out"]]
    out["held_out_mean_objective"] = {k: float(np.mean([v[k]["objective"] for v in held if k in v]))
                                      for k in ("depth", "surface", "events", "oracle")}
    out["wall_s"] = time.perf_counter() - t0
    print(json.dumps(out, default=float))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
