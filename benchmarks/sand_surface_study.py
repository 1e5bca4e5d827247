"""Where stance starts on sand, cross-validated: gap mid-points from per-trial lengths (issue 12).

On deformable ground the residual detector's gap fusion puts its mid-point at a fraction of
one per-trial length. This study compares, on the stand-in family's sand members, four
families of candidates (``estimation/contacts/score_surface.py``): the trial's stance depth
(``depth``: the leave-out study's own sand grid), the sand surface's level from the support
stiffness fitted to the trial (``surface``), the gap at the estimated force's stance events
(``events``), and the three offered together (``all``). Every family's constants are chosen
by the leave-out study's own fold machinery (``score_folds.choose_fold``, its objective, then
the still start's hold): under ``--protocol leave-one-out`` (the default) each sand member is
scored with constants chosen on the other four; ``single-train`` chooses on ``sand_nominal``
alone (the protocol of the first version of this study). Beside them, per member, the
``oracle``: the fixed mid-point best on that member's OWN truth (a ceiling, not held out), and
per family its ``ceiling``: the family's candidate best on the member's own truth.

Per member and family: its fold's choice and which length it follows (``mid_point``), the
held-out figures (stance F1, onset and lift-off F1 within 5 % of the period, duty error at 2 %
of the weight, first lift-off after the still start), their objective and hold objective, the
issue's targets it misses; per family: the mean held-out objective, the folds' stability, and
the study's CPU time (force fits and lengths per member, choosing, scoring).

Usage: ``python benchmarks/sand_surface_study.py`` (the family's logs from the cache of
``contact_accuracy.py --leave-out``). The last stdout line is one JSON object.
"""

from __future__ import annotations

import sys
import time
from typing import Any

from contact_accuracy import sand_study_main

from cobra_twin.estimation.contacts import score_family as sf
from cobra_twin.estimation.contacts import score_surface as su


def _line(name: str, family: str, r: dict[str, Any]) -> str:
    return (f"{name:16s} {family:7s} {r.get('mid_point', 'fixed'):7s} stance F1 {r['state_f1_2pct']:.3f} onset 5% "
            f"{r['onset_f1_5pct_2pct']:.2f} lift-off 5% {r['liftoff_f1_5pct_2pct']:.2f} duty err "
            f"{r['duty_error_2pct']:.3f} first lift-off {1000 * r['first_liftoff_error_s']:+.0f} ms objective "
            f"{r['objective']:.3f}")


def study(runs: list[sf.MemberRun], protocol: str) -> dict[str, Any]:
    """Every family's folds, the oracle, the per-member lengths and the CPU time (JSON-able)."""
    c0 = time.process_time()
    rows = su.FamilyRows(runs)
    families = {}
    for family in su.FAMILIES:
        families[family] = su.family_study(family, runs, rows, protocol)
        for name, m in families[family]["members"].items():
            print(_line(name, family, m) + f" | chosen on {len(m['chosen_on'])}: {m['chosen']}", file=sys.stderr)
        for name, m in families[family]["ceiling"].items():
            print(_line(name, "ceiling", m) + f" | {family} best on its own truth: {m['chosen']}", file=sys.stderr)
        print(f"{family}: mean held-out objective {families[family]['held_out_mean_objective']:.3f} (ceiling "
              f"{families[family]['ceiling_mean_objective']:.3f}), hold "
              f"objective {families[family]['held_out_mean_hold_objective']:.3f}; mid-points chosen "
              f"{families[family]['mid_points_chosen']}", file=sys.stderr)
    c_oracle = time.process_time()
    oracles = {r.member.name: su.oracle(rows, r) for r in runs}
    for name, o in oracles.items():
        print(_line(name, "oracle", o) + f" | mid {o['gap_mid_m']} m", file=sys.stderr)
    lengths = {r.member.name: {**rows.lengths(r.member.name).to_dict(), "fit_cpu_s": rows.fit_cpu_s[r.member.name],
                               "duration_s": r.motion.duration_s} for r in runs}
    means = {f: families[f]["held_out_mean_objective"] for f in su.FAMILIES}
    means["oracle"] = sum(o["objective"] for o in oracles.values()) / len(oracles)
    return {"study": "sand mid-points", "protocol": protocol, "members": [r.member.name for r in runs],
            "families": families, "oracle": oracles, "lengths": lengths, "held_out_mean_objective": means,
            "held_out_mean_objective_minus_depth": {f: v - means["depth"] for f, v in means.items()},
            "grid": {"base": sf.GRID, "unit_fractions": su.UNIT_FRACTIONS, "oracle": su.ORACLE_GRID},
            "cpu_s": {"study_s": time.process_time() - c0, "rows_s": rows.cpu_s, "candidate_rows": rows.rows,
                      "oracle_s": time.process_time() - c_oracle,
                      "force_fits_s": sum(rows.fit_cpu_s.values()),
                      "lengths_s": sum(v["cpu_s"] for v in lengths.values())}}


def main(argv: list[str] | None = None) -> int:
    return sand_study_main(argv, __doc__, study)


if __name__ == "__main__":
    raise SystemExit(main())
