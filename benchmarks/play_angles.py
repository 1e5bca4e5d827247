"""Link angles behind the gear play: the RMS error of each model against the truth (issue 12).

For every member of the stand-in family with play (logs cached in ``--cache``), the link
angles of the torque-sign model (``inputs.backlash_corrected``) and the play operator over the
whole trial (``estimation/contacts/still.py``), the first also with the rotor's inertia taken out
of the torque, are compared with the true link angles over the gait after the still start's
hand-over, overall and within 0.3 s of the true stance onsets, raw and low-passed as the detector
conditions them (see
``estimation/contacts/score_play.py``). With ``--play-fit``: the torque-sign model against the
contact constraint's link angles at several gap scatters (``estimation/contacts/play_fit.py``),
in angle and in the kinematic gaps the decoder reads (``estimation/contacts/score_play_fit.py``).
Run: ``.venv/bin/python benchmarks/play_angles.py [--play-fit]``; the last line is one JSON object.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path


def main(argv: list[str] | None = None) -> int:
    sys.path.insert(0, str(Path(__file__).resolve().parent))
    from contact_accuracy import family_logs

    from cobra_twin.estimation.contacts.score_play import angle_errors
    from cobra_twin.estimation.contacts.score_play_fit import play_fit_errors

    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--cache", type=Path, default=Path.home() / ".cache" / "cobra-twin" / "contact_family")
    ap.add_argument("--play-fit", action="store_true",
                    help="the contact constraint's link angles and gaps against the torque-sign model's")
    args = ap.parse_args(argv)
    c0, out = time.process_time(), []
    for member in family_logs(args.cache):
        r = play_fit_errors(member) if args.play_fit else angle_errors(member)
        out.append(r)
        for name, v in r["models"].items():
            if args.play_fit:
                print(f"{member.name:20s} play {r['play_deg']:4.1f} deg {name:12s} angles (low-passed) RMS "
                      f"{v['rms_deg']:.2f} / near onsets {v['near_onset_rms_deg']:.2f}, pitch joints "
                      f"{v['pitch_rms_deg']:.2f} / {v['pitch_near_onset_rms_deg']:.2f} deg | gaps RMS "
                      f"{v['gap_rms_mm']:.1f}, before onsets {v['gap_pre_onset_rms_mm']:.1f} (bias "
                      f"{v['gap_pre_onset_bias_mm']:+.1f}) mm", file=sys.stderr)
                continue
            print(f"{member.name:20s} play {r['play_deg']:4.1f} deg {name:20s} RMS {v['rms_deg']:.2f} deg, near onsets "
                  f"{v['near_onset_rms_deg']:.2f} | low-passed {v['lowpass_rms_deg']:.2f} / "
                  f"{v['lowpass_near_onset_rms_deg']:.2f}", file=sys.stderr)
    print(json.dumps({"members": out, "cpu_s": time.process_time() - c0}, default=float))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
