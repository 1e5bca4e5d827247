"""The mode study: sidewinding against hex-ring tumbling down a slope (issue 13, "Must show" 3).

The fast tests check the machinery: the crossing logic on constructed costs (closed form),
and a 2-slope grid with short runs (the ring stalls on 2 deg and rolls on 12 deg; the result
folder is complete). The slow test runs the study's default grid with three seeds and holds
the crossing against the paper's ~8 deg.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import pandas as pd
import pytest

from cobra_twin.errors import ConfigError
from cobra_twin.sim.crossover import (
    PAPER_CROSSOVER_DEG,
    CrossoverConfig,
    ModeCost,
    crossing_of,
    run_study,
)


def _cost(mode: str, slope: float, cot: float) -> ModeCost:
    return ModeCost(mode, slope, 0, cot, cot / 3.0, 0.3, 0.5, 4, 1.0, not math.isfinite(cot))


def _costs(snake: list[float], ring: list[float], slopes: list[float]) -> dict[tuple[str, float], ModeCost]:
    out = {("sidewinding", s): _cost("sidewinding", s, c) for s, c in zip(slopes, snake)}
    out.update({("hex_ring", s): _cost("hex_ring", s, c) for s, c in zip(slopes, ring)})
    return out


def test_crossing_interpolates_log_cost_between_finite_costs() -> None:
    # ring 40 -> 10 against a flat 20 between 4 and 8 deg: log-difference ln2 -> -ln2, root at 6
    c = crossing_of(0, _costs([20.0, 20.0, 20.0], [80.0, 40.0, 10.0], [0.0, 4.0, 8.0]), "elec")
    assert c.slope_deg == pytest.approx(6.0)
    assert c.lo_deg == c.hi_deg == pytest.approx(6.0)


def test_crossing_brackets_a_stall_and_reports_none_or_below() -> None:
    inf = math.inf
    c = crossing_of(0, _costs([20.0, 20.0, 20.0], [inf, inf, 4.0], [0.0, 4.0, 8.0]), "elec")
    assert (c.slope_deg, c.lo_deg, c.hi_deg) == (6.0, 4.0, 8.0)
    never = crossing_of(0, _costs([20.0, 20.0], [inf, 30.0], [0.0, 4.0]), "elec")
    assert never.slope_deg is None and "not cheaper" in never.how
    below = crossing_of(0, _costs([20.0, 20.0], [5.0, 4.0], [2.0, 4.0]), "elec")
    assert below.slope_deg is None and below.hi_deg == 2.0


def test_crossing_is_the_last_turn_when_the_ring_stalls_again_higher_up() -> None:
    # rolls (cheaper) on 6 and 7 deg, stalls on 8, rolls from 9: preferable only above 8
    inf = math.inf
    slopes = [5.0, 6.0, 7.0, 8.0, 9.0, 10.0]
    c = crossing_of(0, _costs([20.0] * 6, [inf, 4.0, 4.0, inf, 4.0, 4.0], slopes), "elec")
    assert (c.slope_deg, c.lo_deg, c.hi_deg) == (8.5, 8.0, 9.0)
    assert "2 times" in c.how


def test_config_refuses_bad_grids() -> None:
    with pytest.raises(ConfigError):
        CrossoverConfig(slopes_deg=(8.0, 4.0))
    with pytest.raises(ConfigError):
        CrossoverConfig(slopes_deg=(4.0,))
    with pytest.raises(ConfigError):
        CrossoverConfig(seeds=())


def test_study_on_two_slopes_with_short_runs(tmp_path: Path) -> None:
    cfg = CrossoverConfig(slopes_deg=(2.0, 12.0), seeds=(0,), snake_duration_s=7.0, ring_duration_s=6.0,
                          min_rolls=1, refine=0)
    labels: list[str] = []
    result = run_study(cfg, progress=labels.append)
    assert len(labels) == 4
    by = {(c.mode, c.slope_deg): c for c in result.costs}
    assert by[("hex_ring", 2.0)].stalled and math.isinf(by[("hex_ring", 2.0)].cot_elec_j_per_kg_m)
    ring = by[("hex_ring", 12.0)]
    assert not ring.stalled
    # a turn of the ring rolls its shells' hull perimeter, 1.94 m, when it does not slip
    assert ring.advance_per_cycle_m == pytest.approx(1.94, rel=0.05)
    for s in (2.0, 12.0):
        snake = by[("sidewinding", s)]
        assert 10.0 < snake.cot_elec_j_per_kg_m < 60.0  # the paper table's sidewinding: ~24 J/kg/m
        assert snake.downhill_frac > 0.8  # laid across the slope, it sidewinds down it
    assert ring.cot_elec_j_per_kg_m < by[("sidewinding", 12.0)].cot_elec_j_per_kg_m / 2.0
    assert result.slope_deg == pytest.approx(7.0)  # the middle of the stall bracket
    assert result.interval_deg == (2.0, 12.0)

    from cobra_twin.cli.study_cmd import format_crossover, write_crossover

    out = tmp_path / "crossover"
    write_crossover(out, result)
    assert (out / ".complete").exists() and (out / "crossover.png").stat().st_size > 10_000
    table = pd.read_parquet(out / "crossover.parquet")
    assert len(table) == 4 and set(table["mode"]) == {"sidewinding", "hex_ring"}
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["verb"] == "study crossover"
    assert metrics["crossover"]["crossover_deg"] == pytest.approx(7.0)
    text = format_crossover(result)
    assert "stalled" in text and "crossover: tumbling cheaper from 7.00 deg" in text


def test_cli_help_and_slope_grid() -> None:
    from cobra_twin.cli import build_parser
    from cobra_twin.cli.study_cmd import parse_slopes

    assert parse_slopes("0:16:2") == (0.0, 2.0, 4.0, 6.0, 8.0, 10.0, 12.0, 14.0, 16.0)
    assert parse_slopes("4,10") == (4.0, 10.0)
    with pytest.raises(ConfigError):
        parse_slopes("0:16:0")
    parser = build_parser()
    args = parser.parse_args(["study", "crossover", "--out", "x", "--seeds", "0,1"])
    assert args.study == "crossover" and args.seeds == "0,1"


@pytest.mark.slow
def test_crossover_near_the_papers_8_deg() -> None:
    result = run_study(CrossoverConfig(seeds=(0, 1, 2), refine=3))
    assert result.slope_deg is not None and result.interval_deg is not None
    assert abs(result.slope_deg - PAPER_CROSSOVER_DEG) <= 3.0
    lo, hi = result.interval_deg
    assert PAPER_CROSSOVER_DEG - 3.0 <= lo <= hi <= PAPER_CROSSOVER_DEG + 3.0
    for seed in (0, 1, 2):  # below the crossing the ring stalls; above it rolls and costs less
        ring = sorted((c for c in result.costs if c.mode == "hex_ring" and c.seed == seed),
                      key=lambda c: c.slope_deg)
        assert ring[0].stalled and not ring[-1].stalled
