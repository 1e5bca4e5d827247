"""What a sand member's estimate gets wrong, per link-sample, measured with the truth (issue 12).

One member of the stand-in family, decided with its held-out fold's constants (the ``choice``
of a ``contact_accuracy.py --leave-out`` JSON): the estimate's and the truth's duty, and per
class of link-sample (missed stance, false stance, stance, swing at 2 % of the weight) the
quartiles of the true force, the fitted force, the kinematic gap and the true link's lowest
point against the undisturbed sand surface (``estimation/contacts/score_light_touch.py``, whose
docstring has the diagnosis of ``sand_soft_round``). ``--mids``: the same force fit decided at
fixed mid-points (mm); ``--ridges``: the force fit run again with the gap ridge's length (mm,
``IsolationConfig.gap_scale_m``) and decided with the fold's fusion. Both are diagnostics
(held-out figures of the member).

Usage: ``python benchmarks/sand_light_touch.py sand_soft_round --choice /work/wt/leave_out_s9.json
--mids 30 40 45 --ridges 20 30 --free``. Figures on stderr; the last stdout line is one JSON object.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from dataclasses import replace
from pathlib import Path
from typing import Any

from contact_accuracy import family_logs

WEIGHT_FRACTION = 0.02
#: fixed mid-points' sigmoid scale, as a fraction of the mid-point (the study's 30 mm / 9 mm)
SCALE_OF_MID = 0.3


def member_fit(run: Any, choice: dict[str, Any], ridge_m: float | None = None) -> tuple[Any, dict[str, Any]]:
    """The member's force fit with its fold's constants (and the gap ridge's length ``ridge_m`` if
    given), and the keyword arguments ``score_family.detect`` takes with it."""
    from cobra_twin.estimation.contacts import score_family as sf
    from cobra_twin.estimation.contacts.isolate import IsolationConfig

    if ridge_m is not None:
        run.params["isolation"] = replace(run.params.get("isolation") or IsolationConfig(), gap_scale_m=ridge_m)
    pf, bl = sf.play_fraction_for(choice, run), sf.blend_for(choice, run)
    pfit, guard = sf.play_fit_for(choice, run), sf.play_fit_guard_for(choice, run)
    first = sf.force_fit(run, pf, bl)
    fit = sf.force_fit(run, pf, bl, play_fit=pfit, first=first) if pfit is not None else first
    return fit, {"play_fraction": pf, "blend_periods": bl, "play_fit": pfit, "play_fit_guard": guard}


def decide(run: Any, fusion: Any, fit: Any, kw: dict[str, Any]) -> tuple[Any, dict[str, float]]:
    """The estimate decided from ``fit`` with ``fusion``, and its figures at 2 % of the weight."""
    from cobra_twin.estimation.contacts import score_family as sf

    est, _ = sf.detect(run, "observer", fusion, kw["play_fraction"], fit, kw["blend_periods"], kw["play_fit"],
                       kw["play_fit_guard"])
    r = sf.scores(run, est, 1.0)
    return est, {"state_f1": r["state_f1_2pct"], "onset_f1_5pct": r["onset_f1_5pct_2pct"],
                 "duty_error": r["duty_error_2pct"], "first_liftoff_ms": 1e3 * r["first_liftoff_error_s"],
                 "objective": sf.objective(r)}


def figures_line(label: str, f: dict[str, float]) -> str:
    return (f"{label}: state F1 {f['state_f1']:.3f} onset F1 5% {f['onset_f1_5pct']:.2f} duty err "
            f"{f['duty_error']:.3f} first lift-off {f['first_liftoff_ms']:+.0f} ms objective {f['objective']:.3f}")


def main(argv: list[str] | None = None) -> int:
    import numpy as np

    from cobra_twin.estimation.contacts import score_family as sf
    from cobra_twin.estimation.contacts import score_light_touch as lt
    from cobra_twin.estimation.contacts.score_stance import StanceRule, clean_phases, true_stance

    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("member")
    ap.add_argument("--choice", type=Path, required=True, help="a contact_accuracy.py --leave-out JSON (stdout)")
    ap.add_argument("--cache", type=Path, default=Path.home() / ".cache" / "cobra-twin" / "contact_family")
    ap.add_argument("--mids", type=float, nargs="*", default=[], metavar="MM")
    ap.add_argument("--ridges", type=float, nargs="*", default=[], metavar="MM")
    ap.add_argument("--free", action="store_true",
                    help="also the breakdown with the prior-free fit's forces (depth.free_fit, every 2nd sample)")
    args = ap.parse_args(argv)
    c0 = time.process_time()
    logs = {m.name: m for m in family_logs(args.cache)}
    if args.member not in logs:
        raise SystemExit(f"member {args.member!r}; choose one of {', '.join(logs)}")
    study = json.loads(args.choice.read_text(encoding="utf-8").strip().splitlines()[-1])
    run = sf.read_member(logs[args.member])
    choice = {run.params["ground"]: study["choice"][args.member]}
    fusion = sf.fusion_for(choice, run)
    fit, kw = member_fit(run, choice)
    est, fold = decide(run, fusion, fit, kw)
    weight = run.mass_kg * 9.81
    t = est.t_s
    if t.shape != run.motion.t_s.shape:
        raise SystemExit(f"{args.member}: the estimate's {t.size} stamps are not the motion's {run.motion.t_s.size}")
    tf = run.truth.forces_whole()
    true_fn = np.stack([np.interp(t, run.truth.t_s, tf[:, j]) for j in range(tf.shape[1])], axis=1)
    truth = true_stance(run.truth, t, weight, StanceRule(WEIGHT_FRACTION))
    rows = t > float(est.thresholds["still_start_end_s"]) + 0.2
    low = lt.true_lowest_m(run)
    b = lt.breakdown(est.state, truth, true_fn, fit.forces.fn_n, fit.forces.gap_m, low, weight, rows)
    print(figures_line(f"{args.member} fold constants {fusion}", fold), file=sys.stderr)
    print("\n".join(lt.breakdown_lines(b)), file=sys.stderr)
    sw = lt.short_swings(est.state, clean_phases(truth, t, StanceRule(WEIGHT_FRACTION)), t, rows)
    print(f"true swings < 0.5 s: {sw.n}; the estimate holds {sw.held_down} down (lengths "
          f"{', '.join(f'{x:.2f}' for x in sw.held_lengths_s)} s); of the rest {sw.swing_through_stance} sit in "
          "swing through the whole true stance before or after", file=sys.stderr)
    free = None
    if args.free:
        from cobra_twin.estimation.contacts.depth import STRIDE
        from cobra_twin.estimation.contacts.score_depth import member_free_fit

        ff, k = member_free_fit(run, fit), slice(None, None, STRIDE)
        free = lt.breakdown(est.state[k], truth[k], true_fn[k], ff.fn_n, fit.forces.gap_m[k], low[k], weight, rows[k])
        print("with the prior-free fit's forces as 'fitted':\n" + "\n".join(lt.breakdown_lines(free)), file=sys.stderr)
    mids = {}
    for mm in args.mids:
        fu = replace(fusion, gap_mid_m=mm * 1e-3, gap_scale_m=SCALE_OF_MID * mm * 1e-3, depth_fraction=None)
        mids[mm] = decide(run, fu, fit, kw)[1]
        print(figures_line(f"fixed mid-point {mm:.0f} mm", mids[mm]), file=sys.stderr)
    ridges = {}
    for mm in args.ridges:
        ridges[mm] = decide(run, fusion, *member_fit(run, choice, mm * 1e-3))[1]
        print(figures_line(f"gap ridge {mm:.0f} mm", ridges[mm]), file=sys.stderr)
    print(json.dumps({"member": args.member, "fold": fold, "breakdown": lt.figures_json(b), "short_swings": sw._asdict(),
                      "free": lt.figures_json(free) if free else None,
                      "mids_mm": mids,
                      "ridges_mm": ridges, "cpu_s": time.process_time() - c0}, default=float))
    return 0


if __name__ == "__main__":
    sys.exit(main())
