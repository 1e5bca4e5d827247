"""Is the stance-onset error a per-link kinematic-gap bias the trial's loaded samples show? (issue 12)

For every member of the stand-in family (logs cached in ``--cache``; ``--member`` for some),
the shipped detector's force fit on the measured and on the true link angles: the gap at the
true stance onsets per link (its spread over the cycles, its spread across links), how well
truth-free per-link statistics of the gap (over the loaded samples, at the fit's force
up-crossings) and oracle ones (over true stance, its first 150 ms) track it, the gap's error
about the onsets, and the shipped detector deciding with a per-link constant taken out of the
gaps (see ``estimation/contacts/score_link_bias.py``, whose doc holds the figures). With
``--choices-from`` (the JSON of a ``contact_accuracy.py --leave-out`` run, leave-one-out) every
member's detector is its fold's (constants chosen on the other members): held-out figures. Run:
``.venv/bin/python benchmarks/link_bias.py``; one stderr line per member, the last stdout line
is one JSON object.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path
from typing import Any


def fold_choices(path: Path) -> dict[str, dict[str, Any]]:
    """Per member, its fold's choice in a leave-one-out ``--leave-out`` run's JSON (last line), as
    ``score_family.fusion_for`` reads it: kind of ground -> ``{"chosen": ...}``."""
    lines = path.read_text(encoding="utf-8").strip().splitlines()
    out = json.loads(lines[-1]).get("choice") if lines else None
    if not out or "ground" not in next(iter(out.values())):
        raise SystemExit(f"{path}: no per-member choice in its last line; give the JSON of a --leave-out run "
                         "(leave-one-out protocol)")
    return {name: {c["ground"]: c} for name, c in out.items()}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--cache", type=Path, default=Path.home() / ".cache" / "cobra-twin" / "contact_family")
    ap.add_argument("--member", action="append", default=None, metavar="NAME",
                    help="diagnose only this member (repeatable; default: every member)")
    ap.add_argument("--choices-from", type=Path, default=None, metavar="JSON",
                    help="each member's detector as its fold chose it in this --leave-out run's JSON (its last "
                         "line; leave-one-out) in place of the shipped one")
    args = ap.parse_args(argv)
    sys.path.insert(0, str(Path(__file__).resolve().parent))
    from contact_accuracy import family_logs

    from cobra_twin.estimation.contacts.score_link_bias import diagnose_member, diagnosis_line

    c0 = time.process_time()
    members = [m for m in family_logs(args.cache) if args.member is None or m.name in args.member]
    if not members:
        raise SystemExit(f"no member named {args.member} in the family; see standin_family.family()")
    choices = fold_choices(args.choices_from) if args.choices_from is not None else {}
    diagnoses = [diagnose_member(m, choices.get(m.name)) for m in members]
    print("\n".join(diagnosis_line(d) for d in diagnoses), file=sys.stderr)
    print(json.dumps({"members": [d.to_dict() for d in diagnoses], "choices_from": str(args.choices_from or "shipped"),
                      "cpu_s": time.process_time() - c0}, default=float))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
