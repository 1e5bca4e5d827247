"""The play fit's guard statistic on the stand-in family and on the slope members.

The contact constraint (``estimation/contacts/play_fit.py``) puts the loaded links onto one
level plane. Its guard (``ResidualDetector.play_fit_guard``) falls back to the first pass's
torque-sign angles where the loaded links lie further off one level plane through the straight
still start (``play_fit_guard.still_misfit``, m: the robust RMS of the loaded link-samples' heights
about each sample's plane height, on the still start's play operator's angles, which are exact
while the robot lies straight and still). Beside it this script prints the fit's own misfit
(``play_fit.plane_misfit``: over the whole trial, on the torque-sign angles before the fit and
on the fitted ones after it, mm; the statistic ``after`` in units of the gap scatter and the
ratio after / before), per member with gear play and per gap scatter of
``score_family.PLAY_FITS``: figures of the log alone (no truth is read), from the detector's
own first force fit and play fit as the stage reads the log (the slope members, whose logs name
no kind of ground, decoded as rigid ground; their loaded links are the same either way).

Run: ``PYTHONPATH=. .venv/bin/python benchmarks/play_fit_guard.py [--no-slopes]`` (about 1 min
of CPU; the family's and slopes' logs cached by ``contact_accuracy.py`` and ``contact_slopes.py``);
the last line is one JSON object. The measured table is in ``play_fit.py``'s module doc.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parent))


def misfits(run: Any, gaps: tuple[float, ...]) -> dict[str, dict[str, float]]:
    """The play fit's plane misfit on one member (``score_family.MemberRun``) at each gap scatter."""
    from cobra_twin.estimation.contacts.detect import ResidualDetector, make_detector
    from cobra_twin.estimation.contacts.play_fit import guard_statistic
    from cobra_twin.estimation.contacts.score_family import MAIN

    params = {**run.params, "ground": run.params.get("ground") or "rigid"}
    first = make_detector(MAIN, run.model, **params)
    if not isinstance(first, ResidualDetector):  # pragma: no cover - MAIN is a residual detector
        raise SystemExit(f"{MAIN} is not a residual detector")
    out_first = first.fit(run.motion)
    out = {}
    for gap in gaps:
        det = make_detector(MAIN, run.model, **{**params, "play_fit_gap_m": gap})
        assert isinstance(det, ResidualDetector)
        fitted = det._play_fit(run.motion, det._link_angles(run.motion), out_first)
        m = fitted.misfit
        assert m is not None
        out[f"{gap:g}"] = {"still_misfit_mm": 1000 * fitted.still_misfit_m,
                           "before_mm": 1000 * m.before_m, "after_mm": 1000 * m.after_m,
                           "statistic": float(guard_statistic(fitted) or float("nan")),
                           "ratio": m.statistic("ratio", gap), "link_samples": m.n_samples}
    return out


def main(argv: list[str] | None = None) -> int:
    from cobra_twin.datasets.standin_family import STILL_S, family, member_log
    from cobra_twin.estimation.contacts import score_family as sf

    import contact_slopes

    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--cache", type=Path, default=Path.home() / ".cache" / "cobra-twin" / "contact_family")
    ap.add_argument("--no-slopes", action="store_true", help="the family's members only")
    args = ap.parse_args(argv)
    c0 = time.process_time()
    gaps = tuple(float(g) for g in sf.PLAY_FITS if g is not None)
    members = list(family()) + ([] if args.no_slopes else contact_slopes.members())
    table: dict[str, Any] = {}
    for m in members:
        run = sf.read_member(sf.FamilyLog(m.name, m.ground, m.freq_hz, STILL_S, False, member_log(m, args.cache),
                                          m.describe()))
        if not run.params.get("backlash_rad"):
            continue  # without play there is no play fit
        table[m.name] = misfits(run, gaps)
        for gap, r in table[m.name].items():
            print(f"{m.name:20s} fit {gap:6s} still start misfit {r['still_misfit_mm']:5.2f} mm | misfit before {r['before_mm']:5.2f} mm after {r['after_mm']:5.2f} mm "
                  f"statistic {r['statistic']:.2f} ratio {r['ratio']:.3f}", file=sys.stderr)
    print(json.dumps({"members": table, "cpu_s": time.process_time() - c0}, default=float))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
