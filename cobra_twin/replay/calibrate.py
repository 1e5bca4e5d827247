"""Fit the twin to the hardware: the profile that minimises the replay gap over a set of trials.

Objective. For a parameter vector, every fit trial is replayed (in parallel, one process per
core) and its gap turned into residuals, each divided by a tolerance so that they weigh
alike: per cycle the advance gap (tolerance 2 %), the trial's slip (2 %), per cycle the
heading drift (2 deg), the trial's joint torque RMS error (0.5 N m) and joint angle RMS
error (1 deg). The cost is the mean over trials of the sum of squares. Advance and slip
alone cannot tell play from ground friction (both shorten the stride); the torque and the
joint angles can, which is why they are fitted together, as the issue asks.

Optimiser: scipy's Powell (derivative free, bounded). The replay is deterministic but its
cost is not smooth in the parameters (contacts open and close, the play engages), so a
gradient from differences is unreliable during the search; Powell's line searches tolerate
that and need no gradient. CMA-ES would cope better with the roughness but needs several
times more replays for five parameters, which the 30-minute budget on two cores does not
allow. Parameters are searched on [0, 1] (log-scaled where the range spans decades).

Uncertainty and identifiability. At the optimum the residuals' Jacobian J is taken by
forward differences (one more replay round per parameter, in parallel), for the fitted
parameters and for the candidates held fixed; the fitted parameters' covariance is
s^2 (J^T J)^-1 (s^2 the residual variance), reported as a standard deviation in physical
units. A parameter is identifiable when its standard deviation is under a quarter of its
search range; a held-fixed candidate is reported with its sensitivity (the norm of its
column) and the share of that column the fitted parameters already explain (near 1:
collinear, not separately identifiable from these trials).
"""

from __future__ import annotations

import contextlib
import math
import os
import resource
import time
from collections.abc import Callable, Sequence
from concurrent.futures import Executor, ProcessPoolExecutor
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy.optimize import minimize

from cobra_twin.errors import CobraTwinError, ConfigError, ReplayError
from cobra_twin.replay.profile import NOMINAL, TwinProfile
from cobra_twin.replay.session import ReplayCase, replay_case

F64 = NDArray[np.float64]

#: Tolerances the residuals are divided by (see the module docstring).
TOLERANCES = {"advance_gap": 0.02, "slip": 0.02, "heading_drift_deg": 2.0, "tau_rms_nm": 0.5, "joint_rms_deg": 1.0}
#: The cost of a replay that failed (diverged twin, no cycle): worse than any replay that ran.
FAILED_COST = 1.0e4


@dataclass(frozen=True)
class ParamSpec:
    """One fitted (or probed) twin parameter: its ``TwinParams`` name, search range, log scale,
    and the terrain it belongs to (None: the servo, every trial)."""

    name: str
    low: float
    high: float
    log: bool = False
    terrain: str | None = None

    def value(self, u: float) -> float:
        """Physical value at the normalised coordinate ``u`` in [0, 1]."""
        u = min(max(u, 0.0), 1.0)
        if self.log:
            return float(math.exp(math.log(self.low) + u * (math.log(self.high) - math.log(self.low))))
        return float(self.low + u * (self.high - self.low))

    def coord(self, v: float) -> float:
        """Normalised coordinate of the physical value ``v`` (clipped into the range)."""
        v = min(max(v, self.low), self.high)
        if self.log:
            return (math.log(v) - math.log(self.low)) / (math.log(self.high) - math.log(self.low))
        return (v - self.low) / (self.high - self.low)

    def dvalue_du(self, u: float) -> float:
        if self.log:
            return self.value(u) * (math.log(self.high) - math.log(self.low))
        return self.high - self.low


#: Fitted by default: the servo's play, gear friction, housing compliance and bus delay, and the ground's friction.
FITTED = (ParamSpec("backlash_deg", 0.0, 12.0), ParamSpec("coulomb_nm", 0.02, 0.6, log=True),
          ParamSpec("compliance_nm_per_rad", 50.0, 1000.0, log=True), ParamSpec("lag_s", 0.0, 0.03),
          ParamSpec("rigid_mu", 0.3, 0.8, terrain="rigid"), ParamSpec("sand_zeta", 0.1, 1.0, log=True, terrain="sand"),
          ParamSpec("sand_mu", 0.2, 0.7, terrain="sand"))
#: Probed for identifiability at the optimum, held at their values.
PROBED = (ParamSpec("rigid_stiffness_n_per_m", 3.0e3, 3.0e4, log=True, terrain="rigid"),
          ParamSpec("rigid_damping_ns_per_m", 3.0e2, 3.0e3, log=True, terrain="rigid"),
          ParamSpec("sand_damping_ratio", 0.3, 3.0, log=True, terrain="sand"),
          ParamSpec("kp", 40.0, 160.0, log=True), ParamSpec("kd", 15.0, 60.0, log=True),
          ParamSpec("viscous_nm_s_per_rad", 0.01, 0.3, log=True), ParamSpec("lag_tau_s", 0.0, 0.04))


@dataclass(frozen=True)
class CalibrationConfig:
    """How a calibration runs: ``fitted`` / ``probed`` parameters (None: the defaults for the
    trials' terrains), ``max_evals`` cost evaluations for the search, ``workers`` processes,
    ``probe_step`` the forward-difference step in normalised units."""

    fitted: tuple[ParamSpec, ...] | None = None
    probed: tuple[ParamSpec, ...] | None = None
    max_evals: int = 80
    workers: int = 2
    probe_step: float = 0.08

    def __post_init__(self) -> None:
        if self.max_evals < 1 or self.workers < 1:
            raise ConfigError(f"max_evals {self.max_evals} and workers {self.workers} must both be >= 1")
        if not 0.0 < self.probe_step < 0.5:
            raise ConfigError(f"probe_step {self.probe_step} must lie in (0, 0.5)")


def residuals(case: ReplayCase, profile: TwinProfile) -> F64:
    """The scaled residuals of one replay (see the module docstring); a failed replay gives large ones."""
    try:
        res = replay_case(case, profile, keep_sim=False)
    except CobraTwinError:
        return np.full(4, math.sqrt(FAILED_COST))
    g, c = res.gap, res.cycles
    parts = [c["advance_gap"].to_numpy(np.float64) / TOLERANCES["advance_gap"],
             np.array([g.slip / TOLERANCES["slip"]]),
             c["heading_drift_deg"].to_numpy(np.float64) / TOLERANCES["heading_drift_deg"],
             np.array([(g.tau_rms_nm or 0.0) / TOLERANCES["tau_rms_nm"], g.joint_rms_deg / TOLERANCES["joint_rms_deg"]])]
    out: F64 = np.nan_to_num(np.concatenate(parts), nan=math.sqrt(FAILED_COST))
    return out


def _replay_summary(case: ReplayCase, profile: TwinProfile) -> dict[str, Any]:
    try:
        g = replay_case(case, profile, keep_sim=False).gap
    except CobraTwinError as err:
        return {"trial_id": case.trial_id, "failed": str(err)}
    return {"trial_id": case.trial_id, "terrain": case.terrain, "advance_gap": g.advance_gap, "slip": g.slip,
            "heading_drift_per_cycle_deg": g.heading_drift_per_cycle_deg, "tau_rms_nm": g.tau_rms_nm,
            "joint_rms_deg": g.joint_rms_deg, "advance_per_cycle_hw_m": g.advance_per_cycle_hw_m,
            "advance_per_cycle_twin_m": g.advance_per_cycle_twin_m}


def _quiet_worker() -> None:
    """Worker start-up: import PyBullet with stdout closed (its banner would end up in the JSON)."""
    with open(os.devnull, "w") as null, contextlib.redirect_stdout(null):
        saved = os.dup(1)
        os.dup2(null.fileno(), 1)
        try:
            import pybullet  # noqa: F401
        finally:
            os.dup2(saved, 1)
            os.close(saved)


def gap_summary(rows: Sequence[dict[str, Any]]) -> dict[str, Any]:
    """Means over trials of |advance gap|, slip, |heading drift|, torque and joint RMS errors."""
    ok = [r for r in rows if "failed" not in r]
    if not ok:
        return {"n_trials": 0, "n_failed": len(rows)}

    def mean(key: str, f: Callable[[float], float] = abs) -> float:
        return float(np.mean([f(float(r[key])) for r in ok if r[key] is not None]))

    return {"n_trials": len(ok), "n_failed": len(rows) - len(ok), "mean_abs_advance_gap": mean("advance_gap"),
            "mean_slip": mean("slip", float), "mean_abs_heading_drift_deg": mean("heading_drift_per_cycle_deg"),
            "mean_tau_rms_nm": mean("tau_rms_nm"), "mean_joint_rms_deg": mean("joint_rms_deg"), "trials": list(rows)}


@dataclass(frozen=True)
class ParamFit:
    """One parameter after the fit: start and fitted values, standard deviation (None where the
    Jacobian is singular), identifiability, and for a probed one its sensitivity and collinearity."""

    name: str
    fitted: bool
    start: float
    value: float
    std: float | None
    identifiable: bool
    sensitivity: float
    collinearity: float | None = None


@dataclass(frozen=True)
class Calibration:
    """What :func:`calibrate` found (the profile carries the same in its ``fit`` section)."""

    profile: TwinProfile
    params: tuple[ParamFit, ...]
    cost_start: float
    cost_end: float
    n_evals: int
    wall_s: float
    workers_cpu_s: float
    workers: int
    gap_before: dict[str, Any] = field(default_factory=dict)
    gap_after: dict[str, Any] = field(default_factory=dict)
    holdout_before: dict[str, Any] = field(default_factory=dict)
    holdout_after: dict[str, Any] = field(default_factory=dict)

class _Objective:
    """The cost over the fit trials, replayed in parallel; counts its evaluations."""

    def __init__(self, cases: Sequence[ReplayCase], base: TwinProfile, specs: Sequence[ParamSpec],
                 pool: Executor, progress: Any) -> None:
        self.cases, self.base, self.specs, self.pool, self.progress = list(cases), base, list(specs), pool, progress
        self.n_evals = 0

    def profile(self, u: F64, extra: Sequence[tuple[ParamSpec, float]] = ()) -> TwinProfile:
        values = {s.name: s.value(float(x)) for s, x in zip(self.specs, u, strict=True)}
        values.update({s.name: s.value(x) for s, x in extra})
        return self.base.with_params(**values)

    def residuals(self, profiles: Sequence[TwinProfile]) -> list[F64]:
        """One residual vector per profile (every fit trial, concatenated), all replays in parallel."""
        jobs = [(k, c) for k in range(len(profiles)) for c in self.cases]
        parts = list(self.pool.map(residuals, [c for _, c in jobs], [profiles[k] for k, _ in jobs]))
        out = [np.concatenate([r for (k, _), r in zip(jobs, parts, strict=True) if k == i])
               for i in range(len(profiles))]
        self.n_evals += len(profiles)
        if self.progress is not None:
            self.progress.update(len(profiles))
        return out

    def __call__(self, u: F64) -> float:
        r = self.residuals([self.profile(u)])[0]
        return float(np.sum(r ** 2)) / len(self.cases)


def default_specs(terrains: set[str], table: Sequence[ParamSpec]) -> tuple[ParamSpec, ...]:
    """The specs of ``table`` that apply to trials on ``terrains``."""
    return tuple(s for s in table if s.terrain is None or s.terrain in terrains)


def _uncertainty(obj: _Objective, u: F64, probed: Sequence[ParamSpec], step: float) -> tuple[ParamFit, ...]:
    """Forward-difference Jacobian at ``u`` for fitted and probed parameters (see module docstring)."""
    params = obj.base.params
    probe_u = [s.coord(getattr(params, s.name)) for s in probed]
    shifted = []
    for k in range(len(u)):
        v = u.copy()
        v[k] = v[k] + step if v[k] + step <= 1.0 else v[k] - step
        shifted.append(v)
    profiles = [obj.profile(u)] + [obj.profile(v) for v in shifted]
    profiles += [obj.profile(u, [(s, pu + step if pu + step <= 1.0 else pu - step)]) for s, pu in zip(probed, probe_u)]
    rs = obj.residuals(profiles)
    r0 = rs[0]
    du = [v[k] - u[k] for k, v in enumerate(shifted)] + [step if pu + step <= 1.0 else -step for pu in probe_u]
    J = np.column_stack([(r - r0) / d for r, d in zip(rs[1:], du, strict=True)])
    n = len(u)
    Jf = J[:, :n]
    dof = max(r0.size - n, 1)
    s2 = float(np.sum(r0 ** 2)) / dof
    cov = s2 * np.linalg.pinv(Jf.T @ Jf)
    out = []
    for k, s in enumerate(obj.specs):
        var = float(cov[k, k])
        std_u = math.sqrt(var) if var > 0 and np.linalg.matrix_rank(Jf) == n else None
        std = None if std_u is None else std_u * abs(s.dvalue_du(float(u[k])))
        out.append(ParamFit(s.name, True, getattr(params, s.name), s.value(float(u[k])), std,
                            std_u is not None and std_u < 0.25, float(np.linalg.norm(Jf[:, k]))))
    for j, s in enumerate(probed):
        col = J[:, n + j]
        norm = float(np.linalg.norm(col))
        coef, *_ = np.linalg.lstsq(Jf, col, rcond=None)
        explained = float(np.linalg.norm(Jf @ coef) / norm) if norm > 0 else None
        out.append(ParamFit(s.name, False, getattr(params, s.name), getattr(params, s.name), None, False, norm,
                            explained))
    return tuple(out)


def calibrate(fit_cases: Sequence[ReplayCase], holdout_cases: Sequence[ReplayCase] = (), *,
              config: CalibrationConfig | None = None, start: TwinProfile | None = None,
              before: TwinProfile = NOMINAL, name: str = "calibrated", progress: Any = None) -> Calibration:
    """Fit a geared-servo profile to ``fit_cases`` and report the gap before and after.

    Parameters
    ----------
    fit_cases : trials the fit sees; holdout_cases : trials it does not (gap before/after only).
    start : the search's starting profile (default: the geared servo at the nominal values:
        no play, stiff housing, no delay, the servo model's gear friction, the paper's ground).
    before : the profile the "before" gaps are measured with (the nominal twin).
    progress : a tqdm-like object (``update(n)``) counting replays rounds, or None.

    Raises
    ------
    ReplayError if there is no fit trial; ConfigError for bad parameter specs.
    """
    cfg = config or CalibrationConfig()
    if not fit_cases:
        raise ReplayError("calibration needs at least one trial to fit")
    terrains = {c.terrain for c in fit_cases}
    specs = cfg.fitted if cfg.fitted is not None else default_specs(terrains, FITTED)
    probed = cfg.probed if cfg.probed is not None else default_specs(terrains, PROBED)
    base = start or TwinProfile(name=name, servo="geared")
    t0 = time.perf_counter()
    cpu0 = resource.getrusage(resource.RUSAGE_CHILDREN)
    with ProcessPoolExecutor(max_workers=cfg.workers, initializer=_quiet_worker) as pool:
        obj = _Objective(fit_cases, base, specs, pool, progress)
        u0 = np.array([s.coord(getattr(base.params, s.name)) for s in specs])
        cost0 = obj(u0)
        res = minimize(obj, u0, method="Powell", bounds=[(0.0, 1.0)] * len(specs),
                       options={"maxfev": cfg.max_evals, "xtol": 0.05, "ftol": 1e-3})
        u = np.clip(np.asarray(res.x, np.float64), 0.0, 1.0)
        fits = _uncertainty(obj, u, probed, cfg.probe_step)
        fitted = obj.profile(u)
        summaries = {}
        for key, prof, cases in (("gap_before", before, fit_cases), ("gap_after", fitted, fit_cases),
                                 ("holdout_before", before, holdout_cases), ("holdout_after", fitted, holdout_cases)):
            summaries[key] = gap_summary(list(pool.map(_replay_summary, cases, [prof] * len(cases))))
    wall = time.perf_counter() - t0
    cpu1 = resource.getrusage(resource.RUSAGE_CHILDREN)  # the workers, reaped when the pool closed
    cpu = (cpu1.ru_utime + cpu1.ru_stime) - (cpu0.ru_utime + cpu0.ru_stime)
    doc = {"trials": [c.trial_id for c in fit_cases], "holdout": [c.trial_id for c in holdout_cases],
           "cost_start": cost0, "cost_end": float(res.fun), "n_evals": obj.n_evals, "wall_s": wall,
           "workers_cpu_s": cpu, "workers": cfg.workers, "params": [p.__dict__ for p in fits], **summaries}
    profile = TwinProfile(name=name, version=base.version, servo="geared", params=fitted.params, fit=doc)
    return Calibration(profile, fits, cost0, float(res.fun), obj.n_evals, wall, cpu, cfg.workers, **summaries)
