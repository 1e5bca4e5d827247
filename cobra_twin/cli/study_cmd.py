"""``cobra-twin study crossover``: the mode study (sidewinding against hex-ring tumbling on slopes)."""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path
from typing import Any

from cobra_twin.errors import ConfigError

_HELP = """\
Studies run in the twin over a grid of conditions; each writes a result folder.

  crossover   cost of transport of sidewinding against hex-ring tumbling down a slope,
              and the slope where tumbling becomes cheaper (the paper: near 8 deg)"""

_CROSSOVER_HELP = """\
Cost of transport of sidewinding against hex-ring tumbling as the slope grows, in the twin,
and the slope where tumbling becomes cheaper (the paper, "Simulations": "hex-ring tumbling
is nearly passive and therefore preferable for slopes steeper than 8 deg").

Both modes go DOWN a planar rigid slope (the paper's framing: sidewinding on flat and low
inclines, the passive ring for descending steep ones): the snake laid across the slope
sidewinds down it, the latched ring is released on it and left to roll. Both runs are
measured by the same locomotion code as a field log (energy over whole cycles / (mass x
horizontal advance), J/kg/m); the ring's cycles are its roll turns. A ring that stops
rolling has no steady cost (stalled: infinite). The crossing is the last slope going up the
grid where tumbling turns cheaper (cheaper on every steeper slope: the paper's "preferable
for slopes steeper than"), interpolated in log cost between grid slopes, or, where the ring
stalls on the low side, bracketed and refined by bisection (--refine); --seeds repeats the
grid with per-link friction drawn per seed, and the interval spans the seeds' brackets.

Writes to --out: metrics.json (config, crossing, interval, notes), crossover.parquet and
crossover.json (the curve: one row per run), crossover.png (the figure).

Examples:
  cobra-twin study crossover --out results/crossover
  cobra-twin study crossover --slopes 0:16:2 --seeds 0,1,2 --jobs 2 --out results/crossover
  cobra-twin study crossover --slopes 4,10 --snake-duration 8 --ring-duration 4 --refine 0 --out /tmp/x"""


def register(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    p = sub.add_parser("study", help="studies over a grid of twin runs (crossover: sidewinding vs tumbling)",
                       description=_HELP, formatter_class=argparse.RawDescriptionHelpFormatter)
    studies = p.add_subparsers(dest="study", metavar="STUDY")
    c = studies.add_parser("crossover", help="sidewinding vs hex-ring tumbling cost of transport on slopes",
                           description=_CROSSOVER_HELP, formatter_class=argparse.RawDescriptionHelpFormatter)
    c.add_argument("--out", type=Path, required=True, metavar="DIR", help="result folder (replaced if it exists)")
    c.add_argument("--slopes", default="0:16:2", metavar="GRID",
                   help="downhill slopes, deg: START:STOP:STEP (inclusive) or a comma list (default 0:16:2)")
    c.add_argument("--seeds", default="0", metavar="LIST", help="comma list of seeds, one grid each (default 0)")
    c.add_argument("--friction-spread", type=float, default=0.1, metavar="REL",
                   help="per-link friction spread drawn per seed (default 0.1)")
    c.add_argument("--refine", type=int, default=2, metavar="N",
                   help="bisection steps inside a stall bracket (default 2)")
    c.add_argument("--cot", default="elec", choices=("elec", "mech"),
                   help="which cost of transport decides: electrical (default) or mechanical")
    c.add_argument("--snake-duration", type=float, default=16.0, metavar="S",
                   help="simulated s per sidewinding run (default 16)")
    c.add_argument("--ring-duration", type=float, default=12.0, metavar="S",
                   help="simulated s per hex-ring run (default 12)")
    c.add_argument("--gait", default="sidewinding", metavar="NAME",
                   help="the sidewinding gait (default: the paper's table gait 'sidewinding')")
    c.add_argument("--contact-damping", type=float, default=1.0e3, metavar="NS_PER_M",
                   help="slope contact damping per point, N s/m (default the paper's 1e3)")
    c.add_argument("--profile", default="paper", choices=("paper", "fast"),
                   help="twin speed profile: paper (1 ms step, default) or fast (2 ms step, ~1.8x faster)")
    c.add_argument("--jobs", type=int, default=1, metavar="N", help="worker processes (default 1)")
    c.add_argument("--json", action="store_true", help="print one JSON object instead of the table")
    c.set_defaults(func=run_crossover)
    p.set_defaults(func=lambda args: _no_study(p))


def _no_study(p: argparse.ArgumentParser) -> int:
    p.print_help()
    return 2


def parse_slopes(text: str) -> tuple[float, ...]:
    """``0:16:2`` (inclusive) or ``0,4,8`` -> slopes in degrees.

    Raises
    ------
    ConfigError for anything else.
    """
    try:
        if ":" in text:
            a, b, step = (float(x) for x in text.split(":"))
            if step <= 0:
                raise ValueError("step must be > 0")
            n = int(math.floor((b - a) / step + 1e-9)) + 1
            return tuple(round(a + k * step, 6) for k in range(n))
        return tuple(float(x) for x in text.split(",") if x.strip())
    except ValueError as err:
        raise ConfigError(f"--slopes {text!r}: give START:STOP:STEP or a comma list of degrees ({err})") from None


def _seeds(text: str) -> tuple[int, ...]:
    try:
        return tuple(int(x) for x in text.split(",") if x.strip())
    except ValueError:
        raise ConfigError(f"--seeds {text!r}: give a comma list of integers") from None


def run_crossover(args: argparse.Namespace) -> int:
    from tqdm import tqdm

    from cobra_twin.pipeline.results import check_out_dir
    from cobra_twin.sim.crossover import CrossoverConfig, n_runs, run_study

    check_out_dir(args.out)
    if args.jobs < 1:
        raise ConfigError(f"--jobs is {args.jobs}; give 1 or more")
    cfg = CrossoverConfig(slopes_deg=parse_slopes(args.slopes), seeds=_seeds(args.seeds),
                          friction_spread=args.friction_spread, snake_gait=args.gait,
                          snake_duration_s=args.snake_duration, ring_duration_s=args.ring_duration,
                          refine=args.refine, contact_damping_ns_per_m=args.contact_damping,
                          profile=args.profile)
    with tqdm(total=n_runs(cfg), unit="run", desc="crossover", file=sys.stderr, disable=None,
              leave=False) as bar:
        def progress(label: str) -> None:
            bar.set_postfix_str(label, refresh=False)
            bar.update(1)

        result = run_study(cfg, cot=args.cot, jobs=args.jobs, progress=progress)
    write_crossover(args.out, result)
    if args.json:
        import json

        from cobra_twin.jsonio import to_jsonable

        print(json.dumps({**result.to_dict(), "out": str(args.out)}, default=to_jsonable))
    else:
        print(format_crossover(result))
        print(f"written to {args.out}")
    return 0


def write_crossover(out: Path, result: Any) -> None:
    """The result folder: metrics.json, crossover.parquet / .json (the curve), crossover.png."""
    import json

    import pandas as pd

    from cobra_twin.jsonio import to_jsonable
    from cobra_twin.pipeline.results import ResultWriter
    from cobra_twin.reports.crossover import crossover_figure

    rows = result.table()
    with ResultWriter(out, verb="study crossover", trial_id="crossover", source="twin", t0_ns=None) as w:
        w.json("metrics", {"crossover": result.to_dict()})
        pd.DataFrame(rows).to_parquet(w.file("crossover.parquet"), index=False)
        w.file("crossover.json").write_text(json.dumps(rows, indent=1, default=to_jsonable), encoding="utf-8")
        crossover_figure(w.file("crossover.png"), result)


def format_crossover(result: Any) -> str:
    """The curve (slope by slope, both modes, every seed) and the crossing, as text."""
    from cobra_twin.sim.crossover import PAPER_CROSSOVER_DEG, cot_of

    unit = f"cost of transport ({result.cot}), J/kg/m"
    lines = [f"{'slope deg':>9s} {'seed':>4s} {'sidewinding':>12s} {'hex_ring':>10s}  {unit}"]
    by = {(c.mode, c.slope_deg, c.seed): c for c in result.costs}
    for seed in result.config.seeds:
        for s in sorted({c.slope_deg for c in result.costs if c.seed == seed}):
            sw, hr = by.get(("sidewinding", s, seed)), by.get(("hex_ring", s, seed))
            ring = "stalled" if hr is not None and hr.stalled else (f"{cot_of(hr, result.cot):10.2f}" if hr else "-")
            lines.append(f"{s:9.2f} {seed:4d} {cot_of(sw, result.cot) if sw else math.nan:12.2f} {ring:>10s}")
    for c in result.crossings:
        where = "none" if c.slope_deg is None else f"{c.slope_deg:.2f} deg in [{c.lo_deg:.2f}, {c.hi_deg:.2f}]"
        lines.append(f"seed {c.seed}: crossing {where} ({c.how})")
    cross, iv = result.slope_deg, result.interval_deg
    if cross is not None and iv is not None:
        off = cross - PAPER_CROSSOVER_DEG
        lines.append(f"crossover: tumbling cheaper from {cross:.2f} deg (interval {iv[0]:.2f}-{iv[1]:.2f} deg); "
                     f"paper ~{PAPER_CROSSOVER_DEG:g} deg, {off:+.2f} deg")
    else:
        lines.append("crossover: not found on this grid")
    lines += [f"note: {n}" for n in result.notes]
    return "\n".join(lines)
