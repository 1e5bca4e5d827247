"""The twin's figures beside the paper's simulation section (issue 2, "Must show" 2).

Runs, all with the gait library's defaults (their choice is documented in
``cobra_twin/sim/gaits.py``) on the twin's default physics, seed 0:

- sidewinding, vertical undulation, lateral rolling on rigid level ground at the paper's
  2 s stride (0.5 Hz), ``--snake-duration`` s each (default 16: 2 s ramp + one settling
  period, then 6 whole cycles in the steady window);
- hex-ring released on a planar 10 deg slope, ``--hex-duration`` s (default 10, the
  paper's "seven cycles cover 12 m in 10 s"), figures from the release on.

Targets (issue 2): sidewinding and lateral-rolling speed within +-35 % of the paper, mean
mechanical power of the three snake gaits within a factor of 2, hex-ring advance per roll
cycle within +-10 %, electrical cost of transport of sidewinding within a factor of 2 of
100 J/kg/m, RMS joint torque under the 8.1 N m continuous rating; the other figures are
printed beside the paper's without a target (``target`` null, ``pass`` null).

Cost of transport: the paper's "roughly 100 J/kg/m" does not follow from its own 22.6 W at
0.23 m/s for 7.11 kg (13.8 J/kg/m); it is 22.6 W / 0.23 m/s = 98 J/m, the mechanical energy
per metre NOT divided by mass. The table prints that figure too (``energy_per_m_j_per_m``).

Usage: ``.venv/bin/python benchmarks/paper_table.py [--snake-duration 16] [--hex-duration 10]
[--dt 0.002 --record-hz 250 --collision crowned --solver-iterations 20] [--before]``: the physics
options set the twin's ``SimConfig`` (default: its defaults); ``--before`` also runs the default
``SimConfig`` and prints both columns with the relative change (the cost in table accuracy of a
cheaper set-up; the JSON's ``before`` holds the default's figures and pass flags).
The last line is one JSON object: every figure with ``_paper``, ``_target`` ([lo, hi] or
null) and ``_pass``; ``pass`` is true when every targeted figure passes; ``notes`` name the
parameter responsible where a target is missed. Wall times on a shared machine are noisy;
the figures themselves are deterministic.
"""

from __future__ import annotations

import argparse
import json
import math
import time
from typing import Any

PAPER_MASS_KG = 7.11

# (figure, paper value, target kind): "pct35" +-35 %, "x2" factor 2, "pct10" +-10 %,
# "max" at most the paper value (a rating), None: printed, no target.
SNAKE_ROWS: dict[str, list[tuple[str, float, str | None]]] = {
    "sidewinding": [
        ("speed_mps", 0.23, "pct35"),
        ("duty_factor", 0.325, None),
        ("peak_normal_force_n", 219.0, None),
        ("mean_mech_power_w", 22.6, "x2"),
        ("cot_mech_j_per_kg_m", 22.6 / (PAPER_MASS_KG * 0.23), None),
        ("energy_per_m_j_per_m", 100.0, None),
        ("cot_elec_j_per_kg_m", 100.0, "x2"),
        ("peak_tau_nm", 10.0, "max"),
        ("rms_tau_nm", 8.1, "max"),
    ],
    "vertical_undulation": [
        ("speed_mps", 0.028, None),
        ("duty_factor", 0.2085, None),
        ("peak_normal_force_n", 196.0, None),
        ("mean_mech_power_w", 4.5, "x2"),
        ("peak_tau_nm", 10.0, "max"),
        ("rms_tau_nm", 8.1, "max"),
    ],
    "lateral_rolling": [
        ("speed_mps", 0.18, "pct35"),
        ("duty_factor", 0.81, None),
        ("peak_normal_force_n", 279.0, None),
        ("mean_mech_power_w", 12.93, "x2"),
        ("peak_tau_nm", 10.0, "max"),
        ("rms_tau_nm", 8.1, "max"),
    ],
}
HEX_ROWS: list[tuple[str, float, str | None]] = [
    ("advance_per_roll_m", 1.687, "pct10"),
    ("mean_speed_mps", 1.2, None),
    ("peak_normal_force_n", 104.0, None),
    ("peak_tau_nm", 8.0, None),  # the paper's impact spikes
    ("rms_tau_nm", 3.0, None),  # the paper's "continuous torques of 3 N m"
]


def _target(kind: str | None, paper: float) -> list[float] | None:
    if kind is None:
        return None
    if kind == "pct35":
        return [paper * 0.65, paper * 1.35]
    if kind == "pct10":
        return [paper * 0.9, paper * 1.1]
    if kind == "x2":
        return [paper / 2.0, paper * 2.0]
    if kind == "max":
        return [0.0, paper]
    raise ValueError(kind)


def _run(gait_name: str, terrain_name: str, duration_s: float, sim: dict[str, Any],
         **terrain: Any) -> tuple[Any, Any, float]:
    from cobra_twin.sim.gaits import make_gait
    from cobra_twin.sim.metrics import summarize
    from cobra_twin.sim.terrain import make_terrain
    from cobra_twin.sim.twin import SimConfig, Twin

    gait = make_gait(gait_name)
    t0 = time.perf_counter()
    run = Twin(terrain=make_terrain(terrain_name, **terrain), config=SimConfig(seed=0, **sim)).run(gait, duration_s)
    wall = time.perf_counter() - t0
    m = summarize(run, settle_s=0.0) if gait.latched else summarize(run)
    return run, m, wall


def _figures(m: Any) -> dict[str, float]:
    d = m.to_dict()
    d["energy_per_m_j_per_m"] = m.mean_mech_power_w / m.speed_mps if m.speed_mps > 0 else math.inf
    d["advance_per_roll_m"] = m.displacement_per_cycle_m
    d["mean_speed_mps"] = m.speed_mps
    return d


def _hull_perimeter_m() -> float:
    """No-slip advance per turn of the hex-ring rolling on its shells' flat faces."""
    from cobra_twin.model.spec import COBRA

    d = COBRA.radius_m - COBRA.flat_bottom_cut_m  # flat face's distance from the joint axis
    n = len(COBRA.pitch_joint_indices())
    corner = 2.0 * math.pi / n
    return COBRA.n_modules * COBRA.module_length_m + n * 2.0 * d * math.sin(corner / 2.0)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--snake-duration", type=float, default=16.0, help="s per snake gait (default 16)")
    ap.add_argument("--hex-duration", type=float, default=10.0, help="s of hex-ring descent (default 10)")
    ap.add_argument("--dt", type=float, default=None, help="physics step, s (default SimConfig's 1e-3)")
    ap.add_argument("--record-hz", type=float, default=None, help="table rate, Hz (must divide 1/dt)")
    ap.add_argument("--collision", default=None, choices=("shell", "crowned"))
    ap.add_argument("--solver-iterations", type=int, default=None)
    ap.add_argument("--before", action="store_true", help="also run the default SimConfig, print both")
    args = ap.parse_args(argv)
    sim = {k: v for k, v in (("dt_s", args.dt), ("record_hz", args.record_hz), ("collision", args.collision),
                             ("solver_iterations", args.solver_iterations)) if v is not None}

    out, rows, walls, metrics = _table(args.snake_duration, args.hex_duration, sim)
    notes = _notes(out, metrics)
    before = _table(args.snake_duration, args.hex_duration, {}) if args.before and sim else None
    _print_table(rows, walls, notes, before[1] if before else None, sim)
    targeted = [ok for *_, ok in rows if ok is not None]
    out["pass"] = bool(all(targeted))
    out["n_targets"] = len(targeted)
    out["n_pass"] = int(sum(targeted))
    out["sim_config"] = sim
    out["wall_s"] = {k: round(v, 2) for k, v in walls.items()}
    if before is not None:
        b_rows = before[1]
        out["before"] = {key: {"value": round(v, 4), "pass": ok} for key, v, _, _, ok in b_rows}
        out["before"]["n_pass"] = int(sum(ok for *_, ok in b_rows if ok is not None))
        out["before"]["wall_s"] = {k: round(v, 2) for k, v in before[2].items()}
        out["max_rel_change_targeted"] = round(max(
            abs(v / bv - 1.0) for (_, v, _, t, _), (_, bv, *_) in zip(rows, b_rows) if t is not None and bv), 4)
    out["notes"] = notes
    print(json.dumps(out))
    return 0


Row = tuple[str, float, float, list[float] | None, bool | None]


def _table(snake_s: float, hex_s: float, sim: dict[str, Any]) -> tuple[dict[str, Any], list[Row],
                                                                        dict[str, float], dict[str, Any]]:
    """Every figure of the table on the twin with ``SimConfig(seed=0, **sim)``."""
    out: dict[str, Any] = {}
    rows: list[Row] = []
    walls: dict[str, float] = {}
    metrics: dict[str, Any] = {}

    def record(prefix: str, figs: dict[str, float], spec: list[tuple[str, float, str | None]]) -> None:
        for name, paper, kind in spec:
            key = f"{prefix}_{name}"
            value = float(figs[name])
            tgt = _target(kind, paper)
            ok = None if tgt is None else bool(tgt[0] <= value <= tgt[1])
            out[key], out[f"{key}_paper"], out[f"{key}_target"], out[f"{key}_pass"] = (
                round(value, 4), round(paper, 4), tgt and [round(x, 4) for x in tgt], ok)
            rows.append((key, value, paper, tgt, ok))

    for gait, spec in SNAKE_ROWS.items():
        _, m, walls[gait] = _run(gait, "rigid", snake_s, sim)
        metrics[gait] = m
        record(gait, _figures(m), spec)
    _, m_hex, walls["hex_ring"] = _run("hex_ring", "slope", hex_s, sim, angle_deg=10.0)
    metrics["hex_ring"] = m_hex
    record("hex_ring", _figures(m_hex), HEX_ROWS)
    return out, rows, walls, metrics


def _notes(out: dict[str, Any], metrics: dict[str, Any]) -> list[str]:
    notes = [
        "paper CoT: 22.6 W / (7.11 kg x 0.23 m/s) = 13.8 J/kg/m; its '100 J/kg/m' matches "
        "22.6 W / 0.23 m/s = 98 J/m, mechanical energy per metre not divided by mass "
        "(twin: sidewinding_energy_per_m_j_per_m)",
        "peak torque: the twin's PID saturates at the 10 N m peak, so peak_tau_nm <= 10 holds "
        "by construction; rms_tau_nm against the 8.1 N m continuous rating is the real check",
    ]
    if out.get("sidewinding_cot_elec_j_per_kg_m_pass") is False:
        sw = metrics["sidewinding"]
        ratio = sw.mean_elec_power_w / sw.mean_mech_power_w
        need = 100.0 * PAPER_MASS_KG * 0.23
        notes.append(
            f"sidewinding electrical CoT {sw.cot_elec_j_per_kg_m:.1f} J/kg/m: the servo model "
            f"(cobra_twin/model/servo.py: R, kt, friction; no idle/electronics power) puts the "
            f"electrical input at {ratio:.2f}x the mechanical power; 100 J/kg/m at the paper's "
            f"0.23 m/s would need {need:.0f} W electrical, {need / 22.6:.1f}x its 22.6 W mechanical. "
            f"No gait that matches the paper's speed and power gets there (the sweep in the "
            f"gaits' docstrings); it is the servo loss parameters, or the paper's figure is "
            f"not electrical (see the CoT note)")
    if out.get("hex_ring_advance_per_roll_m_pass") is False:
        notes.append(
            f"hex-ring advance per roll {metrics['hex_ring'].displacement_per_cycle_m:.3f} m: the "
            f"ring rolls on its shells' flat faces, radius_m - flat_bottom_cut_m = 0.04 m outside "
            f"the joint axes (cobra_twin/model/spec.py), whose hull perimeter "
            f"{_hull_perimeter_m():.3f} m is the no-slip advance per turn; the paper's 1.687 m is "
            f"the joint-axis hexagon's 1.7 m. No gait parameter changes it (the corner angles are "
            f"fixed by closing the ring)")
    for gait in SNAKE_ROWS:
        for fig in ("speed_mps", "mean_mech_power_w"):
            if out.get(f"{gait}_{fig}_pass") is False:
                notes.append(f"{gait} {fig} {out[f'{gait}_{fig}']} misses "
                             f"{out[f'{gait}_{fig}_target']}: gait amplitudes (cobra_twin/sim/gaits.py)")
    return notes


def _print_table(rows: list[Row], walls: dict[str, float], notes: list[str], before: list[Row] | None,
                 sim: dict[str, Any]) -> None:
    if before is None:
        print(f"{'figure':44s} {'twin':>10s} {'paper':>10s} {'target':>22s}  pass")
    else:
        print(f"twin with {sim} (after) against the default SimConfig (before)")
        print(f"{'figure':44s} {'before':>10s} {'after':>10s} {'change':>8s} {'paper':>10s} {'target':>22s}  pass b/a")
    for k, (key, value, paper, tgt, ok) in enumerate(rows):
        t = "-" if tgt is None else f"[{tgt[0]:.4g}, {tgt[1]:.4g}]"
        flag = "-" if ok is None else ("yes" if ok else "NO")
        if before is None:
            print(f"{key:44s} {value:10.4g} {paper:10.4g} {t:>22s}  {flag}")
            continue
        bv, bok = before[k][1], before[k][4]
        bflag = "-" if bok is None else ("yes" if bok else "NO")
        change = f"{(value / bv - 1.0) * 100:+.1f}%" if bv else "-"
        print(f"{key:44s} {bv:10.4g} {value:10.4g} {change:>8s} {paper:10.4g} {t:>22s}  {bflag}/{flag}")
    print("wall s: " + ", ".join(f"{k} {v:.1f}" for k, v in walls.items()))
    for n in notes:
        print(f"note: {n}")


if __name__ == "__main__":
    raise SystemExit(main())
