"""A twin profile: the named, versioned set of ground and actuator parameters a replay runs with.

The nominal profile is the twin as built from the paper (``sim``): the paper's PID servo
(Kp 80, Kd 30, Ki 10 at 1 kHz, 10 N m), no play, no gear friction, the paper's ground
(mu 0.5, k_n 1e4 N/m, d_n 1e3 N s/m per contact point on rigid ground; the RFT sand of
``sim.sand``). A calibrated profile (``cobra-twin calibrate``) switches the servo to the
``geared`` model (the output shaft with reflected inertia, gear friction, play and housing
compliance, the goal through a bus delay and filter; one value for all joints) and gives the
fitted values. Profiles are YAML files::

    profile: cobra-twin/twin-profile/1
    name: lab-2026-12
    version: 1
    servo: geared
    params: {backlash_deg: 5.8, coulomb_nm: 0.2, ...}
    fit: {...}            # what calibrate found (trials, gap before/after, uncertainty)
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field, fields, replace
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from cobra_twin.datasets.hardware import HardwareConfig, HardwareDraw, PerturbedServo
from cobra_twin.errors import ConfigError
from cobra_twin.model.spec import COBRA, CobraSpec, PidGains
from cobra_twin.sim.servo_emulation import PidServo, ServoEmulator
from cobra_twin.sim.terrain import Terrain, make_terrain
from cobra_twin.sim.twin import SPEED_PROFILES

PROFILE_SCHEMA = "cobra-twin/twin-profile/1"
SERVO_KINDS = ("pid", "geared")


@dataclass(frozen=True)
class TwinParams:
    """Every parameter a profile may set (SI units; angles in degrees only where named ``_deg``).

    Ground: ``rigid_mu``, ``rigid_stiffness_n_per_m``, ``rigid_damping_ns_per_m`` (per contact
    point); ``sand_zeta`` (RFT material factor), ``sand_mu``, ``sand_damping_ratio``,
    ``sand_drag_scale``. Servo: ``kp``, ``kd``, ``ki`` (the PID), ``tau_limit_nm``; the geared
    servo's ``backlash_deg`` (total play), ``compliance_nm_per_rad``, ``coulomb_nm``,
    ``viscous_nm_s_per_rad``, ``rotor_inertia_kgm2``, ``lag_s`` (bus delay), ``lag_tau_s``
    (goal filter).
    """

    rigid_mu: float = 0.5
    rigid_stiffness_n_per_m: float = 1.0e4
    rigid_damping_ns_per_m: float = 1.0e3
    sand_zeta: float = 0.3
    sand_mu: float = 0.4
    sand_damping_ratio: float = 1.0
    sand_drag_scale: float = 1.0
    kp: float = 80.0
    kd: float = 30.0
    ki: float = 10.0
    tau_limit_nm: float = COBRA.tau_peak_nm
    backlash_deg: float = 0.0
    compliance_nm_per_rad: float = 1.0e3
    coulomb_nm: float = 0.15
    viscous_nm_s_per_rad: float = 0.05
    rotor_inertia_kgm2: float = 5.0e-3
    lag_s: float = 0.0
    lag_tau_s: float = 0.0

    def __post_init__(self) -> None:
        for f in fields(self):
            v = getattr(self, f.name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v >= 0):
                raise ConfigError(f"twin parameter {f.name}={v!r} must be a finite number >= 0")
        for name in ("rigid_mu", "rigid_stiffness_n_per_m", "rigid_damping_ns_per_m", "sand_zeta", "sand_mu",
                     "sand_damping_ratio", "kp", "tau_limit_nm", "compliance_nm_per_rad", "rotor_inertia_kgm2"):
            if not getattr(self, name) > 0:
                raise ConfigError(f"twin parameter {name} must be > 0, got {getattr(self, name)}")
        if self.backlash_deg > 20.0:
            raise ConfigError(f"backlash_deg {self.backlash_deg} > 20 deg; the paper reports up to 10")


@dataclass(frozen=True)
class TwinProfile:
    """A named, versioned twin set-up (see the module docstring)."""

    name: str = "nominal"
    version: int = 1
    servo: str = "pid"
    params: TwinParams = field(default_factory=TwinParams)
    fit: Mapping[str, Any] = field(default_factory=dict)
    #: the twin's simulation set-up (``sim.twin.SPEED_PROFILES``): ``paper`` (1 ms, as the paper
    #: simulated) or ``fast`` (a 2 ms step; its cost in the paper table is in the README)
    speed: str = "paper"

    def __post_init__(self) -> None:
        if self.servo not in SERVO_KINDS:
            raise ConfigError(f"profile {self.name}: servo {self.servo!r} is not one of {SERVO_KINDS}")
        if self.speed not in SPEED_PROFILES:
            raise ConfigError(f"profile {self.name}: speed {self.speed!r} is not one of {sorted(SPEED_PROFILES)}")
        if not self.name:
            raise ConfigError("a twin profile needs a name")

    def with_params(self, **values: float) -> TwinProfile:
        """The same profile with some parameters changed (raises ConfigError on unknown names)."""
        known = {f.name for f in fields(TwinParams)}
        bad = sorted(set(values) - known)
        if bad:
            raise ConfigError(f"unknown twin parameters {bad}; known: {sorted(known)}")
        return replace(self, params=replace(self.params, **{k: float(v) for k, v in values.items()}))

    def terrain(self, name: str) -> Terrain:
        """The terrain ``name`` (``rigid``, ``sand``; others at their defaults) with this profile's ground."""
        p = self.params
        if name == "rigid":
            return make_terrain("rigid", mu=p.rigid_mu, stiffness_n_per_m=p.rigid_stiffness_n_per_m,
                                damping_ns_per_m=p.rigid_damping_ns_per_m)
        if name == "sand":
            return make_terrain("sand", zeta=p.sand_zeta, mu=p.sand_mu, damping_ratio=p.sand_damping_ratio,
                                drag_scale=p.sand_drag_scale)
        return make_terrain(name)

    def gains(self) -> PidGains:
        p = self.params
        return PidGains(kp=p.kp, kd=p.kd, ki=p.ki)

    def servo_emulator(self, spec: CobraSpec = COBRA) -> ServoEmulator:
        """A fresh servo emulator for one run (the twin resets it)."""
        p = self.params
        if self.servo == "pid":
            return PidServo(self.gains(), p.tau_limit_nm)
        j, m = spec.n_joints, spec.n_modules
        hw = HardwareConfig(backlash_min_deg=p.backlash_deg, backlash_max_deg=p.backlash_deg,
                            compliance_nm_per_rad=p.compliance_nm_per_rad, compliance_spread=0.0,
                            friction_spread=0.0, coulomb_nm=p.coulomb_nm, viscous_nm_s_per_rad=p.viscous_nm_s_per_rad,
                            rotor_inertia_kgm2=p.rotor_inertia_kgm2, lag_s=p.lag_s, lag_tau_s=p.lag_tau_s,
                            command_rate_hz=0.0, latch_offset_m=0.0, latch_offset_deg=0.0, mass_spread=0.0,
                            ground_friction_spread=0.0, tau_limit_nm=p.tau_limit_nm)
        draw = HardwareDraw(np.full(j, math.radians(p.backlash_deg)), np.full(j, p.compliance_nm_per_rad),
                            np.full(j, p.coulomb_nm), np.full(j, p.viscous_nm_s_per_rad), np.ones(m), np.ones(m),
                            (0.0, 0.0, 0.0), (0.0, 0.0, 0.0))
        return PerturbedServo(hw, draw, gains=self.gains())

    def to_dict(self) -> dict[str, Any]:
        return {"profile": PROFILE_SCHEMA, "name": self.name, "version": self.version, "servo": self.servo,
                "speed": self.speed, "params": {f.name: float(getattr(self.params, f.name)) for f in fields(TwinParams)},
                "fit": dict(self.fit)}


NOMINAL = TwinProfile()
#: Named profiles replay knows without a file: the paper's twin, and the same at a 2 ms step.
PROFILES: dict[str, TwinProfile] = {"nominal": NOMINAL, "fast": TwinProfile(name="fast", speed="fast")}


def profile_from_dict(doc: Mapping[str, Any], where: str = "profile") -> TwinProfile:
    """The profile a :meth:`TwinProfile.to_dict` document describes.

    Raises
    ------
    ConfigError
        Wrong schema, unknown servo or parameter, or a value out of range.
    """
    if doc.get("profile") != PROFILE_SCHEMA:
        raise ConfigError(f"{where}: 'profile: {doc.get('profile')}' is not {PROFILE_SCHEMA!r}; "
                          f"write it with cobra-twin calibrate")
    params = doc.get("params") or {}
    if not isinstance(params, Mapping):
        raise ConfigError(f"{where}: 'params' must be a mapping of parameter: value")
    try:
        version = int(doc.get("version", 1))
    except (TypeError, ValueError) as err:
        raise ConfigError(f"{where}: version {doc.get('version')!r} is not an integer") from err
    base = TwinProfile(name=str(doc.get("name") or Path(where).stem), version=version,
                       servo=str(doc.get("servo", "pid")), fit=dict(doc.get("fit") or {}),
                       speed=str(doc.get("speed", "paper")))
    try:
        return base.with_params(**{str(k): float(v) for k, v in params.items()})
    except (TypeError, ValueError) as err:
        raise ConfigError(f"{where}: a parameter is not a number: {err}") from err


def load_profile(name_or_file: str | Path) -> TwinProfile:
    """A named profile (``nominal``) or a profile YAML file.

    Raises
    ------
    ConfigError
        Neither a known name nor a readable profile file.
    """
    key = str(name_or_file)
    if key in PROFILES:
        return PROFILES[key]
    path = Path(key)
    if not path.is_file():
        raise ConfigError(f"twin profile {key!r} is neither a known name ({sorted(PROFILES)}) nor a file; "
                          f"make one with cobra-twin calibrate TRIALS --out FILE.yaml")
    try:
        doc = yaml.safe_load(path.read_text(encoding="utf-8"))
    except (OSError, yaml.YAMLError) as err:
        raise ConfigError(f"twin profile {path}: cannot read it as YAML: {err}") from err
    if not isinstance(doc, Mapping):
        raise ConfigError(f"twin profile {path}: expected a mapping, got {type(doc).__name__}")
    return profile_from_dict(doc, str(path))


def save_profile(profile: TwinProfile, path: str | Path) -> Path:
    """Write ``profile`` as YAML (parents created); returns the path."""
    out = Path(path)
    try:
        out.parent.mkdir(parents=True, exist_ok=True)
        out.write_text(yaml.safe_dump(profile.to_dict(), sort_keys=False), encoding="utf-8")
    except OSError as err:
        raise ConfigError(f"cannot write the twin profile {out}: {err}") from err
    return out
