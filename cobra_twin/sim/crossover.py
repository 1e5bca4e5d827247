"""Mode study: cost of transport of sidewinding against hex-ring tumbling down a slope.

The paper ("Simulations", "Results"): sidewinding costs roughly the same on flat and gently
inclined ground, "whereas hex-ring tumbling is nearly passive and therefore preferable for
slopes steeper than 8 deg". Its framing is descent: COBRA sidewinds on the flat and on low
inclines, and forms the ring to tumble DOWN steep ones (the ring is passive; it cannot
climb). So both modes here go downhill on a planar rigid slope (``SlopeTerrain``, descending
toward +x), on a grid of slope angles:

- sidewinding: the body laid across the slope (``heading_deg`` 90: its axis along world y,
  so that the sidewinding motion, roughly normal to the body axis, heads down the slope);
- hex-ring: the latched ring released on the slope as the twin always releases it (standing,
  tipped past its downhill corner, ``placement``), then left to roll.

Both runs are measured by the same code as a field log: ``run_of`` puts the twin run on the
shared run model and ``cobra_twin.locomotion`` measures it. Sidewinding's cycles come from
its commands (``segment_gait``); the ring's commands are a constant posture, so its cycles
are its roll turns (:func:`roll_segmentation`: the head's turn about the ring's axis), after
``settle_rolls`` turns of release transient. The cost of transport is the locomotion
summary's: energy over whole cycles / (mass x horizontal centre-of-mass advance), J/kg/m,
electrical (servo model, standby included: what the pack pays) and mechanical.

A ring that does not keep rolling (it stops on a shallow slope once the energy of its
release is spent: a passive hexagon needs the slope to pay for each impact) has no steady
cost: it is marked ``stalled`` and its cost of transport is infinite. The crossover is where
``cot_ring - cot_snake`` changes sign going up the grid; with a stall on the low side the
sign change is bracketed by two slopes and refined by bisection (``refine`` steps, each one
pair of runs), and the reported slope is the middle of the last bracket, with the bracket as
its interval; where both sides are finite, log cost is interpolated linearly. Repeated over
``seeds`` (each draws the per-link friction spread ``friction_spread``), the crossings' range
is the seed interval.

Measured (``cobra-twin study crossover --slopes 0:16:2 --seeds 0,1,2 --refine 3``): rolling,
the ring costs 3.5-4.4 J/kg/m electrical against sidewinding's 19-25 (mechanical 0.2-1.4
against 8-10), so the crossing is the slope where the passive ring stops stalling: 7.1 deg
(seeds 6.4-7.1, brackets 6.25-7.25 deg), against the paper's ~8 deg. What moves it is what the
ring loses at each impact: with the slope's contact damping per point d_n at 500 / 1000 /
2000 N s/m (seed 0; 1 deg grid over 5-11 deg for 500 and 2000) the crossing is 5.9 / 7.1 /
8.1 deg, and at 2000 the ring rolls on 6 and 7 deg but stalls on 8; the 2 ms step of the
``fast`` profile gives 6.4 deg.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, field, replace

import numpy as np
from numpy.typing import NDArray
from scipy.spatial.transform import Rotation

from cobra_twin.errors import ConfigError, LocomotionError
from cobra_twin.locomotion import Run, Segmentation, cycle_table, measure, summarize
from cobra_twin.model.servo import ServoModel
from cobra_twin.sim.gaits import make_gait
from cobra_twin.sim.run_view import run_of
from cobra_twin.sim.terrain import SlopeTerrain
from cobra_twin.sim.twin import SPEED_PROFILES, SimConfig, Twin

F64 = NDArray[np.float64]
PAPER_CROSSOVER_DEG = 8.0
MODES = ("sidewinding", "hex_ring")
TURNING_RADPS = 0.5  # a ring turning slower than this at the end of its run has stopped (rolling: ~3 rad/s)


@dataclass(frozen=True)
class CrossoverConfig:
    """What the study runs (angles in degrees at this edge, as the CLI takes them).

    Attributes
    ----------
    slopes_deg : the grid of downhill slope angles, deg, increasing.
    seeds : one repeat of the grid per seed.
    friction_spread : per-link friction spread drawn per seed (``SimConfig.friction_spread``).
    snake_gait : the sidewinding gait (registry name; the paper's table gait by default).
    snake_duration_s, ring_duration_s : simulated time of each run, s.
    heading_deg : the snake's start heading (90: body axis across the slope).
    settle_rolls : roll turns after release left out of the ring's cycles.
    min_rolls : whole turns the ring must make after settling to count as rolling.
    refine : bisection steps inside a crossover bracket (0: grid only).
    contact_damping_ns_per_m, contact_stiffness_n_per_m : the slope's contact law per point
        (the paper's d_n 1e3 N s/m and k_n 1e4 N/m by default).
    profile : the twin's speed profile (``twin.SPEED_PROFILES``: ``paper`` 1 ms, ``fast`` 2 ms).
    """

    slopes_deg: tuple[float, ...] = (0.0, 2.0, 4.0, 6.0, 8.0, 10.0, 12.0, 14.0, 16.0)
    seeds: tuple[int, ...] = (0,)
    friction_spread: float = 0.1
    snake_gait: str = "sidewinding"
    snake_duration_s: float = 16.0
    ring_duration_s: float = 12.0
    heading_deg: float = 90.0
    settle_rolls: int = 1
    min_rolls: int = 2
    refine: int = 2
    contact_damping_ns_per_m: float = 1.0e3
    contact_stiffness_n_per_m: float = 1.0e4
    profile: str = "paper"

    def __post_init__(self) -> None:
        if self.profile not in SPEED_PROFILES:
            raise ConfigError(f"profile {self.profile!r}: use one of {sorted(SPEED_PROFILES)}")
        s = np.asarray(self.slopes_deg, dtype=np.float64)
        if s.size < 2 or np.any(np.diff(s) <= 0) or s.min() < 0 or s.max() >= 45:
            raise ConfigError(f"slopes_deg {self.slopes_deg}: give two or more increasing angles in [0, 45) deg")
        if not self.seeds:
            raise ConfigError("seeds is empty; give at least one seed")
        if self.snake_duration_s < 6 or self.ring_duration_s < 2:
            raise ConfigError(f"durations {self.snake_duration_s} / {self.ring_duration_s} s are too short: "
                              f"sidewinding needs >= 6 s (ramp, settling, a cycle), the ring >= 2 s")
        if not (isinstance(self.refine, int) and 0 <= self.refine <= 8):
            raise ConfigError(f"refine is {self.refine}; use an integer in 0..8")
        if self.settle_rolls < 0 or self.min_rolls < 1:
            raise ConfigError(f"settle_rolls {self.settle_rolls} must be >= 0 and min_rolls {self.min_rolls} >= 1")


@dataclass(frozen=True)
class ModeCost:
    """One mode on one slope with one seed: its figures over whole steady cycles.

    ``cot_*`` are inf for a stalled ring (no steady rolling); ``downhill_frac`` is the share
    of the horizontal advance that points down the slope (+x).
    """

    mode: str
    slope_deg: float
    seed: int
    cot_elec_j_per_kg_m: float
    cot_mech_j_per_kg_m: float
    speed_mps: float
    advance_per_cycle_m: float
    n_cycles: int
    downhill_frac: float
    stalled: bool
    note: str = ""


@dataclass(frozen=True)
class Crossing:
    """Where tumbling becomes cheaper for one seed, deg; None when it does not on the grid.

    ``lo_deg``, ``hi_deg``: the bracket it lies in (equal to ``slope_deg`` when interpolated
    between finite costs).
    """

    seed: int
    slope_deg: float | None
    lo_deg: float | None
    hi_deg: float | None
    how: str


@dataclass(frozen=True)
class CrossoverResult:
    """The study: every run's cost, the crossing per seed and over seeds."""

    config: CrossoverConfig
    costs: tuple[ModeCost, ...]
    crossings: tuple[Crossing, ...]
    cot: str = "elec"
    notes: tuple[str, ...] = field(default=())

    @property
    def slope_deg(self) -> float | None:
        """Median crossing over the seeds that cross, deg (None if none does)."""
        vals = [c.slope_deg for c in self.crossings if c.slope_deg is not None]
        return float(np.median(vals)) if vals else None

    @property
    def interval_deg(self) -> tuple[float, float] | None:
        """(low, high): the union of the seeds' brackets, deg."""
        los = [c.lo_deg for c in self.crossings if c.lo_deg is not None]
        his = [c.hi_deg for c in self.crossings if c.hi_deg is not None]
        return (float(min(los)), float(max(his))) if los and his else None

    def table(self) -> list[dict[str, object]]:
        """One row per run (the curve as data), in grid order."""
        return [asdict(c) for c in sorted(self.costs, key=lambda c: (c.seed, c.mode, c.slope_deg))]

    def to_dict(self) -> dict[str, object]:
        return {"config": asdict(self.config), "cot": self.cot, "crossover_deg": self.slope_deg,
                "crossover_interval_deg": self.interval_deg, "paper_crossover_deg": PAPER_CROSSOVER_DEG,
                "crossings": [asdict(c) for c in self.crossings], "notes": list(self.notes)}


# ----------------------------------------------------------------------------- one run


def _twin(cfg: CrossoverConfig, slope_deg: float, seed: int, heading_deg: float) -> Twin:
    terrain = SlopeTerrain(angle_deg=slope_deg, stiffness_n_per_m=cfg.contact_stiffness_n_per_m,
                           damping_ns_per_m=cfg.contact_damping_ns_per_m)
    sim = SimConfig.profile(cfg.profile, seed=seed, friction_spread=cfg.friction_spread,
                            start_heading_rad=math.radians(heading_deg))
    return Twin(terrain=terrain, config=sim)


def _downhill_frac(run: Run, t_from_s: float, t_to_s: float) -> float:
    t = run.t_s
    a = np.array([np.interp(x, t, run.com_m[:, k]) for x in (t_from_s, t_to_s) for k in (0, 1)])
    d = a[2:] - a[:2]
    return float(d[0] / max(float(np.hypot(d[0], d[1])), 1e-12))


def sidewinding_cost(cfg: CrossoverConfig, slope_deg: float, seed: int) -> ModeCost:
    """Sidewinding down ``slope_deg``, measured over its whole steady cycles."""
    sim = _twin(cfg, slope_deg, seed, cfg.heading_deg).run(make_gait(cfg.snake_gait), cfg.snake_duration_s)
    run = run_of(sim)
    loco = measure(run, servo=ServoModel())
    s, b = loco.summary, loco.segmentation.cycle_bounds_s
    return ModeCost("sidewinding", slope_deg, seed, _inf(s.cot_elec_j_per_kg_m), _inf(s.cot_mech_j_per_kg_m),
                    s.speed_mps, s.advance_per_cycle_m, s.n_cycles, _downhill_frac(run, b[0], b[-1]), False)


def _inf(x: float | None) -> float:
    return math.inf if x is None else float(x)


def roll_angle_rad(run: Run) -> F64:
    """(N,) unwrapped turn of the head about the ring's axis since the first sample, rad, >= 0 on
    average (the sign of the roll is taken out).

    The axis is the mean of the head's y axis (the pitch joints' axis, normal to the ring's
    plane); the angle is that of the head's x axis projected on the ring's plane.
    """
    R = Rotation.from_quat(run.head_quat_xyzw).as_matrix()  # scipy takes xyzw, as the run does
    x_ax, y_ax = R[:, :, 0], R[:, :, 1]
    n = y_ax.mean(axis=0)
    n /= max(float(np.linalg.norm(n)), 1e-12)
    ref = np.cross(n, [0.0, 0.0, 1.0]) if abs(n[2]) < 0.9 else np.cross(n, [1.0, 0.0, 0.0])
    ref /= np.linalg.norm(ref)
    ang = np.unwrap(np.arctan2(x_ax @ np.cross(n, ref), x_ax @ ref))
    ang = ang - ang[0]
    out: F64 = ang if ang[-1] >= 0 else -ang
    return out


def roll_segmentation(run: Run, settle_rolls: int = 1) -> Segmentation:
    """The ring's cycles: the instants its head completes whole turns, after ``settle_rolls``.

    Raises
    ------
    LocomotionError when the ring makes fewer than ``settle_rolls`` + 1 whole turns.
    """
    t, ang = run.t_s, np.maximum.accumulate(roll_angle_rad(run))
    turns = int(math.floor(ang[-1] / (2.0 * math.pi)))
    if turns < settle_rolls + 1:
        raise LocomotionError(f"run {run.name}: the ring made {ang[-1] / (2 * math.pi):.2f} turns; "
                              f"{settle_rolls + 1} are needed for one steady roll cycle")
    bounds = np.interp(2.0 * math.pi * np.arange(settle_rolls, turns + 1), ang, t)
    period = float(np.mean(np.diff(bounds)))
    return Segmentation(freq_hz=1.0 / period, freq_source="roll turns", move_from_s=float(t[0]),
                        move_to_s=float(t[-1]), steady_from_s=float(bounds[0]), steady_to_s=float(t[-1]),
                        steady_source="roll turns", cycle_bounds_s=bounds, phase_ref_s=float(bounds[0]),
                        amplitude_rad=0.0)


def _still_rolling(run: Run, seg: Segmentation) -> bool:
    """True when the ring turns over its last period at least half as fast as over its cycles."""
    t, ang = run.t_s, roll_angle_rad(run)
    b = seg.cycle_bounds_s
    rate = 2.0 * math.pi / seg.period_s
    t_from = max(float(t[-1]) - seg.period_s, float(b[0]))
    late = (ang[-1] - np.interp(t_from, t, ang)) / max(float(t[-1]) - t_from, 1e-9)
    return bool(late >= 0.5 * rate)


def _turning_at_end(run: Run, span_s: float = 0.5) -> bool:
    """True when the head still turns faster than ``TURNING_RADPS`` over the run's last ``span_s``."""
    t, ang = run.t_s, roll_angle_rad(run)
    t_from = max(float(t[-1]) - span_s, float(t[0]))
    return bool(abs(ang[-1] - np.interp(t_from, t, ang)) / max(float(t[-1]) - t_from, 1e-9) > TURNING_RADPS)


def tumbling_cost(cfg: CrossoverConfig, slope_deg: float, seed: int) -> ModeCost:
    """The hex-ring released on ``slope_deg``, measured over its whole roll turns after settling.

    Raises
    ------
    ConfigError when the run ends with the ring still rolling but too few turns made to tell a
    steady roll from the release (give a longer ``ring_duration_s``).
    """
    sim = _twin(cfg, slope_deg, seed, 0.0).run(make_gait("hex_ring"), cfg.ring_duration_s)
    run = run_of(sim)
    try:
        seg = roll_segmentation(run, cfg.settle_rolls)
        why = "" if seg.n_cycles >= cfg.min_rolls else f"{seg.n_cycles} steady turn(s), {cfg.min_rolls} needed"
    except LocomotionError as err:
        seg, why = None, str(err)
    if why and _turning_at_end(run):
        raise ConfigError(f"hex-ring on {slope_deg:g} deg still rolls at the end of its {cfg.ring_duration_s:g} s "
                          f"run ({why}); give a longer ring duration")
    if seg is None or why:
        return _stalled(slope_deg, seed, run, why)
    if not _still_rolling(run, seg):
        return _stalled(slope_deg, seed, run, f"ring slowing to a stop after {seg.n_cycles} steady turn(s)")
    cycles = cycle_table(run, seg, ServoModel())
    s = summarize(run, seg, cycles)
    b = seg.cycle_bounds_s
    return ModeCost("hex_ring", slope_deg, seed, _inf(s.cot_elec_j_per_kg_m), _inf(s.cot_mech_j_per_kg_m),
                    s.speed_mps, s.advance_per_cycle_m, s.n_cycles, _downhill_frac(run, b[0], b[-1]), False)


def _stalled(slope_deg: float, seed: int, run: Run, why: str) -> ModeCost:
    t = run.t_s
    d = run.com_m[-1, :2] - run.com_m[0, :2]
    return ModeCost("hex_ring", slope_deg, seed, math.inf, math.inf, float(np.hypot(*d)) / float(t[-1] - t[0]),
                    math.nan, 0, float(d[0] / max(float(np.hypot(*d)), 1e-12)), True, why)


MODE_COST: dict[str, Callable[[CrossoverConfig, float, int], ModeCost]] = {
    "sidewinding": sidewinding_cost,
    "hex_ring": tumbling_cost,
}


# ----------------------------------------------------------------------------- the study

Task = tuple[str, float, int]  # (mode, slope_deg, seed)
Progress = Callable[[str], None]


def _cost_of(cfg: CrossoverConfig, task: Task) -> ModeCost:
    mode, slope, seed = task
    return MODE_COST[mode](cfg, slope, seed)


def _evaluate(cfg: CrossoverConfig, tasks: Sequence[Task], jobs: int,
              progress: Progress | None) -> list[ModeCost]:
    """Every task's cost, in task order; ``jobs`` > 1 runs them in worker processes (one
    PyBullet client each)."""
    if jobs <= 1 or len(tasks) < 2:
        out = []
        for task in tasks:
            out.append(_cost_of(cfg, task))
            if progress is not None:
                progress(f"{task[0]} {task[1]:.2f} deg seed {task[2]}")
        return out
    from concurrent.futures import ProcessPoolExecutor

    with ProcessPoolExecutor(max_workers=jobs) as pool:
        futures = [pool.submit(_cost_of, cfg, t) for t in tasks]
        results = []
        for task, fut in zip(tasks, futures):
            results.append(fut.result())
            if progress is not None:
                progress(f"{task[0]} {task[1]:.2f} deg seed {task[2]}")
    return results


def cot_of(cost: ModeCost, cot: str) -> float:
    """The cost of transport the study decides on: ``elec`` or ``mech``, J/kg/m."""
    return cost.cot_elec_j_per_kg_m if cot == "elec" else cost.cot_mech_j_per_kg_m


def _cheaper(costs: dict[tuple[str, float], ModeCost], slope: float, cot: str) -> bool:
    return cot_of(costs[("hex_ring", slope)], cot) < cot_of(costs[("sidewinding", slope)], cot)


def _bracket(costs: dict[tuple[str, float], ModeCost], cot: str) -> tuple[str, float, float, int]:
    """(kind, lo, hi, changes): ``bracket`` and the LAST pair of neighbouring slopes where tumbling
    turns cheaper (cheaper on every slope above it: the paper's "preferable for slopes steeper
    than"); ``below`` (cheaper on the whole grid) or ``never``, with the grid's ends. ``changes``
    counts the grid's turns to cheaper: more than one when a ring that rolls on some slope
    stalls again on a steeper one (near its stall slope the passive ring's fate turns on its
    sequence of impacts)."""
    slopes = sorted({s for _, s in costs})
    flags = [_cheaper(costs, s, cot) for s in slopes]
    turns = [i for i in range(len(slopes) - 1) if flags[i + 1] and not flags[i]]
    if not flags[-1]:
        return "never", slopes[0], slopes[-1], len(turns)
    if not turns:
        return "below", slopes[0], slopes[0], 0
    i = turns[-1]
    return "bracket", slopes[i], slopes[i + 1], len(turns)


def _interpolate(costs: dict[tuple[str, float], ModeCost], lo: float, hi: float, cot: str) -> float | None:
    """Root of the log-cost difference, linear between ``lo`` and ``hi``; None with a stall."""
    d = []
    for s in (lo, hi):
        ring, snake = cot_of(costs[("hex_ring", s)], cot), cot_of(costs[("sidewinding", s)], cot)
        if not (math.isfinite(ring) and math.isfinite(snake) and ring > 0 and snake > 0):
            return None
        d.append(math.log(ring) - math.log(snake))
    return lo + (hi - lo) * d[0] / (d[0] - d[1])


def crossing_of(seed: int, costs: dict[tuple[str, float], ModeCost], cot: str) -> Crossing:
    """The crossing for one seed from its costs (grid and bisection points)."""
    kind, lo, hi, changes = _bracket(costs, cot)
    if kind == "never":
        return Crossing(seed, None, None, None, f"tumbling not cheaper at the grid's top ({hi:g} deg)")
    if kind == "below":
        return Crossing(seed, None, None, lo, f"tumbling cheaper on the whole grid (from {lo:g} deg)")
    again = f"; tumbling turned cheaper {changes} times going up the grid (the ring stalls again above " \
            f"a slope it rolls on), this is the last" if changes > 1 else ""
    x = _interpolate(costs, lo, hi, cot)
    if x is not None:
        return Crossing(seed, x, x, x, "log-cost interpolation between finite costs" + again)
    return Crossing(seed, 0.5 * (lo + hi), lo, hi, "bracket: the ring stalls at the low side" + again)


def run_study(cfg: CrossoverConfig, *, cot: str = "elec", jobs: int = 1,
              progress: Progress | None = None) -> CrossoverResult:
    """Run the grid for every seed, bisect each seed's bracket ``cfg.refine`` times, find the crossings.

    Parameters
    ----------
    cfg : what to run.
    cot : ``elec`` (default) or ``mech``: which cost of transport decides.
    jobs : worker processes (1: this process).
    progress : called with a label after every run.

    Raises
    ------
    ConfigError for a bad ``cot``; SimulationError / LocomotionError from a failed sidewinding run.
    """
    if cot not in ("elec", "mech"):
        raise ConfigError(f"cot is {cot!r}; use 'elec' or 'mech'")
    tasks = [(m, float(s), seed) for seed in cfg.seeds for s in cfg.slopes_deg for m in MODES]
    per_seed: dict[int, dict[tuple[str, float], ModeCost]] = {seed: {} for seed in cfg.seeds}
    for c in _evaluate(cfg, tasks, jobs, progress):
        per_seed[c.seed][(c.mode, c.slope_deg)] = c
    for _ in range(cfg.refine):
        mids = {}
        for seed, costs in per_seed.items():
            kind, lo, hi, _ = _bracket(costs, cot)
            if kind == "bracket" and _interpolate(costs, lo, hi, cot) is None:
                mids[seed] = 0.5 * (lo + hi)
        step = [(m, mid, seed) for seed, mid in mids.items() for m in MODES]
        for c in _evaluate(cfg, step, jobs, progress):
            per_seed[c.seed][(c.mode, c.slope_deg)] = c
    crossings = tuple(crossing_of(seed, costs, cot) for seed, costs in per_seed.items())
    every = tuple(c for costs in per_seed.values() for c in costs.values())
    return CrossoverResult(cfg, every, crossings, cot, _notes(every, cfg))


def n_runs(cfg: CrossoverConfig) -> int:
    """Upper bound of the runs ``run_study`` makes (for a progress bar)."""
    return len(cfg.seeds) * (2 * len(cfg.slopes_deg) + 2 * cfg.refine)


def _notes(costs: Sequence[ModeCost], cfg: CrossoverConfig) -> tuple[str, ...]:
    notes = []
    for seed in cfg.seeds:
        ring = [c for c in costs if c.mode == "hex_ring" and c.seed == seed]
        stalled = [c.slope_deg for c in ring if c.stalled]
        rolling = [c.slope_deg for c in ring if not c.stalled]
        notes.append(f"seed {seed}: the ring stalls (stops rolling: no steady cost) at "
                     f"{_degs(stalled)} deg and rolls at {_degs(rolling)} deg")
    snake = [c for c in costs if c.mode == "sidewinding"]
    if snake:
        frac = float(np.mean([c.downhill_frac for c in snake]))
        notes.append(f"sidewinding heads {math.degrees(math.acos(min(max(frac, -1.0), 1.0))):.0f} deg off "
                     f"the fall line on average (start heading {cfg.heading_deg:g} deg); its cost counts "
                     f"the horizontal advance")
    return tuple(notes)


def _degs(slopes: Sequence[float]) -> str:
    return ", ".join(f"{s:g}" for s in sorted(slopes)) or "none of the"


def with_slopes(cfg: CrossoverConfig, slopes_deg: Sequence[float]) -> CrossoverConfig:
    """``cfg`` on another grid."""
    return replace(cfg, slopes_deg=tuple(float(s) for s in slopes_deg))
