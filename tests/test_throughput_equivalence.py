"""The analysis's figures are those of the slower code it replaced (issue 16, "Must show" 1).

``tests/golden/throughput_rigid_fixture.json`` holds the figures of :func:`rigid_analysis`
(the session's 10 s gait1 rigid trial, seed 11) as the code computed them before the
throughput work (the commit is named in the file). Each figure is compared at the last
digit that matters: advance per cycle (every cycle and the mean, both head sources) to
0.1 mm, APE to 0.1 mm, contact F1 to 0.001; counts exactly; energies and RPE to 0.1 %.

Re-record (only on purpose, with the reason in the commit and in the file's ``note``):
``PYTHONPATH=. python tests/test_throughput_equivalence.py --record "why"``.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest

GOLDEN = Path(__file__).parent / "golden" / "throughput_rigid_fixture.json"

MM_01 = 1e-4  # m: 0.1 mm
F1_TOL = 1e-3
REL = 1e-3


def figures(a: Any) -> dict[str, Any]:
    """The figures of a :class:`~cobra_twin.pipeline.TrialAnalysis` this test holds fixed."""
    out: dict[str, Any] = {"pose_source": a.pose_source, "sources": {}}
    for src, loc in sorted(a.by_source.items()):
        s = loc.summary
        out["sources"][src] = {
            "n_cycles": int(s.n_cycles),
            "advance_per_cycle_m": float(s.advance_per_cycle_m),
            "head_advance_per_cycle_m": float(s.head_advance_per_cycle_m),
            "cycle_com_advance_m": [float(v) for v in loc.cycles["com_advance_m"]],
            "elec_energy_j": [float(v) for v in loc.cycles["elec_energy_j"]],
            "mech_energy_j": [float(v) for v in loc.cycles["mech_energy_j"]],
        }
    ev = a.evaluation
    out["ape_rmse_m"] = None if ev is None else float(ev.ape_rmse_m)
    out["ape_max_m"] = None if ev is None else float(ev.ape_max_m)
    out["rpe_per_cycle_rmse_m"] = None if ev is None or ev.rpe_per_cycle_rmse_m is None else float(
        ev.rpe_per_cycle_rmse_m)
    sc = a.contact_score
    out["contact_state_f1"] = None if sc is None else float(sc.state_f1)
    out["contact_onset_f1"] = None if sc is None else float(sc.onset_f1)
    out["contact_state_f1_per_link"] = None if sc is None else [float(v) for v in sc.state_f1_per_link]
    vo = a.estimate.vo
    out["vo_steps"] = None if vo is None else len(vo.steps)
    out["vo_gaps"] = None if vo is None else len(vo.gaps)
    out["verdict_degraded"] = bool(a.verdict.degraded)
    return out


def _close(got: float | None, want: float | None, tol: float, what: str) -> None:
    assert (got is None) == (want is None), f"{what}: {got} vs golden {want}"
    if got is not None and want is not None:
        assert abs(got - want) <= tol, f"{what}: {got!r} vs golden {want!r} (tolerance {tol})"


def _close_list(got: list[float], want: list[float], tol: float, what: str, rel: bool = False) -> None:
    assert len(got) == len(want), f"{what}: {len(got)} values vs golden {len(want)}"
    for k, (g, w) in enumerate(zip(got, want, strict=True)):
        _close(g, w, tol * max(abs(w), 1.0) if rel else tol, f"{what}[{k}]")


def compare(got: dict[str, Any], want: dict[str, Any]) -> None:
    """Assert ``got`` matches the golden ``want`` at the tolerances of the module docstring."""
    assert got["pose_source"] == want["pose_source"]
    assert sorted(got["sources"]) == sorted(want["sources"])
    for src, w in want["sources"].items():
        g = got["sources"][src]
        assert g["n_cycles"] == w["n_cycles"], src
        _close(g["advance_per_cycle_m"], w["advance_per_cycle_m"], MM_01, f"{src} advance per cycle")
        _close(g["head_advance_per_cycle_m"], w["head_advance_per_cycle_m"], MM_01, f"{src} head advance")
        _close_list(g["cycle_com_advance_m"], w["cycle_com_advance_m"], MM_01, f"{src} cycle advance")
        _close_list(g["elec_energy_j"], w["elec_energy_j"], REL, f"{src} electrical energy", rel=True)
        _close_list(g["mech_energy_j"], w["mech_energy_j"], REL, f"{src} mechanical energy", rel=True)
    _close(got["ape_rmse_m"], want["ape_rmse_m"], MM_01, "APE RMSE")
    _close(got["ape_max_m"], want["ape_max_m"], MM_01, "APE max")
    _close(got["rpe_per_cycle_rmse_m"], want["rpe_per_cycle_rmse_m"], MM_01, "RPE per cycle")
    _close(got["contact_state_f1"], want["contact_state_f1"], F1_TOL, "contact state F1")
    _close(got["contact_onset_f1"], want["contact_onset_f1"], F1_TOL, "contact onset F1")
    _close_list(got["contact_state_f1_per_link"], want["contact_state_f1_per_link"], F1_TOL, "link F1")
    assert got["vo_steps"] == want["vo_steps"] and got["vo_gaps"] == want["vo_gaps"]
    assert got["verdict_degraded"] == want["verdict_degraded"]


def test_figures_match_the_golden_of_the_slower_code(rigid_analysis: Any) -> None:
    want = json.loads(GOLDEN.read_text())
    compare(figures(rigid_analysis), want["figures"])


def test_a_changed_figure_is_caught() -> None:
    want = json.loads(GOLDEN.read_text())["figures"]
    src = want["pose_source"]
    bad = json.loads(json.dumps(want))
    bad["sources"][src]["advance_per_cycle_m"] += 2 * MM_01
    with pytest.raises(AssertionError, match="advance per cycle"):
        compare(bad, want)
    bad = json.loads(json.dumps(want))
    bad["contact_state_f1"] += 2 * F1_TOL
    with pytest.raises(AssertionError, match="F1"):
        compare(bad, want)


def _record(note: str) -> None:
    import tempfile

    sys.path.insert(0, str(Path(__file__).parent))
    from conftest import _generate  # the session fixture's own trial

    from cobra_twin.pipeline import analyze_trial

    with tempfile.TemporaryDirectory() as tmp:
        a = analyze_trial(_generate(Path(tmp), "rigid", 11))
    commit = subprocess.run(["git", "rev-parse", "HEAD"], capture_output=True, text=True,
                            cwd=Path(__file__).parent).stdout.strip()
    GOLDEN.parent.mkdir(exist_ok=True)
    GOLDEN.write_text(json.dumps({"trial": "tests/conftest.py rigid_trial (gait1 rigid 0.4 Hz, 10 s, seed 11)",
                                  "recorded_at_commit": commit, "note": note, "figures": figures(a)},
                                 indent=1) + "\n")
    print(f"wrote {GOLDEN} at {commit}")


if __name__ == "__main__":
    if sys.argv[1:2] == ["--record"] and len(sys.argv) == 3:
        _record(sys.argv[2])
    else:
        raise SystemExit(__doc__)
