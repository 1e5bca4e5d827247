"""Is the stance-onset error a per-link kinematic-gap bias the trial's loaded samples show? (issue 12)

For every member of the stand-in family (logs cached in ``--cache``; ``--member`` for some),
the shipped detector's force fit on the measured and on the true link angles: the gap at the
true stance onsets per link (its spread over the cycles, its spread across links), how well
truth-free per-link statistics of the gap (over the loaded samples, at the fit's force
up-crossings) and oracle ones (over true stance, its first 150 ms) track it, the gap's error
about the onsets, and the shipped detector deciding with a per-link constant taken out of the
gaps (see ``estimation/contacts/score_link_bias.py``, whose doc holds the figures). Run:
``.venv/bin/python benchmarks/link_bias.py``; one stderr line per member, the last stdout line
is one JSON object.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--cache", type=Path, default=Path.home() / ".cache" / "cobra-twin" / "contact_family")
    ap.add_argument("--member", action="append", default=None, metavar="NAME",
                    help="diagnose only this member (repeatable; default: every member)")
    args = ap.parse_args(argv)
    sys.path.insert(0, str(Path(__file__).resolve().parent))
    from contact_accuracy import family_logs

    from cobra_twin.estimation.contacts.score_link_bias import diagnose_member, diagnosis_line

    c0 = time.process_time()
    members = [m for m in family_logs(args.cache) if args.member is None or m.name in args.member]
    if not members:
        raise SystemExit(f"no member named {args.member} in the family; see standin_family.family()")
    diagnoses = [diagnose_member(m) for m in members]
    print("\n".join(diagnosis_line(d) for d in diagnoses), file=sys.stderr)
    print(json.dumps({"members": [d.to_dict() for d in diagnoses], "cpu_s": time.process_time() - c0}, default=float))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
