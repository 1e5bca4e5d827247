"""Which agreement identifies a sand trial's stance depth, cross-validated (issue 12).

The residual detector reads a sand trial's stance depth as the gap threshold that agrees best
with the links a prior-free force fit finds loaded (``estimation/contacts/depth.py``), scored
by F1; on ``sand_soft_round`` F1 keeps rising to the search's top (most link-samples are
loaded, and F1 favours counting every link down), so no depth is found. This study offers the
other criteria of ``depth.CRITERIA`` (macro-F1 of both classes, balanced accuracy, the gap
quantile at the loaded fraction) in its place, each chosen and scored by the leave-out study's
own folds (``estimation/contacts/score_depth.py``): under ``--protocol leave-one-out`` (the
default) each sand member is scored with constants chosen on the other four.

Per member and criterion: its depth, the mid-point it decided at, the held-out figures (stance
F1, onset and lift-off F1 within 5 % of the period, duty error at 2 % of the weight, first
lift-off after the still start), their objective, the issue's targets it misses; per criterion:
the mean held-out objective and the worst duty error. Each criterion is offered with the
leave-out study's depth fractions (``/study``; ``f1/study`` is the shipped choice) and with a
wider set (``/wide``).

Usage: ``python benchmarks/sand_depth_study.py`` (the family's logs from the cache of
``contact_accuracy.py --leave-out``). The last stdout line is one JSON object.
"""

from __future__ import annotations

import sys
import time
from typing import Any

from contact_accuracy import sand_study_main

from cobra_twin.estimation.contacts import score_depth as sd
from cobra_twin.estimation.contacts import score_family as sf
from cobra_twin.estimation.contacts.depth import CRITERIA


def _line(name: str, label: str, r: dict[str, Any]) -> str:
    return (f"{name:16s} {label:15s} depth {100 * r['depth_m']:5.2f} cm mid {100 * r['decided_mid_m']:5.2f} cm "
            f"stance F1 {r['state_f1_2pct']:.3f} onset 5% {r['onset_f1_5pct_2pct']:.2f} lift-off 5% "
            f"{r['liftoff_f1_5pct_2pct']:.2f} duty err {r['duty_error_2pct']:.3f} first lift-off "
            f"{1000 * r['first_liftoff_error_s']:+.0f} ms objective {r['objective']:.3f} misses {r['misses']}")


def study(runs: list[sf.MemberRun], protocol: str) -> dict[str, Any]:
    """Every criterion's folds and the CPU time (JSON-able)."""
    c0 = time.process_time()
    rows = sd.DepthRows(runs)
    out = {}
    for grid in sd.GRIDS:
        for criterion in CRITERIA:
            label = f"{criterion}/{grid}"
            out[label] = r = sd.criterion_study(criterion, runs, rows, grid, protocol)
            for name, m in r["members"].items():
                print(_line(name, label, m), file=sys.stderr)
            print(f"{label}: mean held-out objective {r['held_out_mean_objective']:.3f}, hold objective "
                  f"{r['held_out_mean_hold_objective']:.3f}, worst duty error {r['duty_error_max']:.3f}", file=sys.stderr)
    means = {c: r["held_out_mean_objective"] for c, r in out.items()}
    return {"study": "sand stance depth criteria", "protocol": protocol, "members": [r.member.name for r in runs],
            "criteria": out, "held_out_mean_objective": means,
            "held_out_mean_objective_minus_shipped": {c: v - means["f1/study"] for c, v in means.items()},
            "wide_fractions": sd.WIDE_FRACTIONS,
            "cpu_s": {"study_s": time.process_time() - c0, "fits_s": rows.cpu_s}}


def main(argv: list[str] | None = None) -> int:
    return sand_study_main(argv, __doc__, study)


if __name__ == "__main__":
    raise SystemExit(main())
