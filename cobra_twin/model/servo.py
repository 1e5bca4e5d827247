"""Dynamixel XH540-W270-R joint servo: present current <-> output torque, limits and power.

A brushed/coreless DC motor behind a 272.5:1 gearbox, written at the OUTPUT shaft:

    v_applied = R * i + ke * dq                      (winding resistance, back-EMF)
    tau_out   = kt * i - coulomb * s(dq) - viscous * dq,   s(dq) = tanh(dq / dq_eps)

with ``kt`` the output torque per ampere (gear efficiency folded in) and ``ke`` the
back-EMF constant at the output (``kt = eta * ke``, ``eta`` < 1 the gear efficiency).
The applied voltage is bounded by the bus voltage (PWM duty <= 100 %) and the current by the
servo's current limit, so the torque available at speed falls with speed and with bus voltage.

Sources (numbers the defaults are built from):
- the COBRA paper / field-log contract "Robot facts": gear 272.5:1, stall 12.9 N m at
  14.8 V and 5.5 A (kt = 12.9 / 5.5 = 2.345 N m/A), present-current LSB 2.69 mA;
- ROBOTIS e-manual (``ROBOTIS-GIT/emanual``, X-series summary table and the XH540-W270
  control table): no-load speed 46 rev/min at 14.8 V, current limit 2047 x 2.69 mA = 5.5 A.
  Note: the current e-manual lists the XH540-W270 stall as 11.7 N m at 5.9 A; the paper's
  12.9 N m / 5.5 A are the XM540-W270 figures. The paper's figures are used (they are what
  the contract says the logs assume); ``kt`` is a per-joint parameter to calibrate anyway.
Derived: R = 14.8 V / 5.5 A = 2.69 ohm (stall: all voltage across the winding);
ke = 14.8 V / (46 rev/min in rad/s) = 3.07 V s/rad; eta = kt / ke = 0.76.
Friction: not published; defaults 0.15 N m Coulomb and 0.05 N m s/rad viscous at the
output (about 1 % and 0.4 % of stall), placeholders for calibration from logs.
Standby: 40 mA per servo (the ROBOTIS e-manual's standby current for the XM540-W270; the
XH540-V270 lists 36 mA), 0.6 W at 14.8 V, 6.5 W for the 11 joints: reported on its own by
``standby_power_w`` and NOT inside ``electrical_power_w`` (which is the motor's I^2 R +
back-EMF power), so that a cost of transport can say whether it counts it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields

import numpy as np
from numpy.typing import ArrayLike, NDArray

from cobra_twin.errors import ModelError

N_JOINTS_DEFAULT = 11
_RPM_TO_RADPS = 2.0 * math.pi / 60.0

STALL_TORQUE_NM = 12.9
STALL_CURRENT_A = 5.5
RATED_VOLTAGE_V = 14.8
NO_LOAD_SPEED_RPM = 46.0
GEAR_RATIO = 272.5
CURRENT_LSB_A = 2.69e-3


def _per_joint(value: float | ArrayLike, n: int, name: str) -> NDArray[np.float64]:
    arr = np.asarray(value, dtype=np.float64)
    if arr.ndim == 0:
        arr = np.full(n, float(arr))
    if arr.shape != (n,):
        raise ModelError(f"servo parameter {name} has shape {arr.shape}; give a scalar or ({n},)")
    if not np.all(np.isfinite(arr)):
        raise ModelError(f"servo parameter {name} has non-finite values: {arr}")
    return arr


@dataclass(frozen=True)
class ServoParams:
    """Parameters of the 11 joint servos, at the output shaft, SI units.

    Every field accepts a scalar (same for all joints) or one value per joint; they are
    stored as read-only arrays of shape (n_joints,).
    """

    n_joints: int = N_JOINTS_DEFAULT
    kt_nm_per_a: float | ArrayLike = STALL_TORQUE_NM / STALL_CURRENT_A
    r_ohm: float | ArrayLike = RATED_VOLTAGE_V / STALL_CURRENT_A
    ke_v_s_per_rad: float | ArrayLike = RATED_VOLTAGE_V / (NO_LOAD_SPEED_RPM * _RPM_TO_RADPS)
    coulomb_nm: float | ArrayLike = 0.15
    viscous_nm_s_per_rad: float | ArrayLike = 0.05
    current_limit_a: float | ArrayLike = 2047 * CURRENT_LSB_A
    standby_current_a: float = 0.040
    dq_eps_radps: float = 0.02  # width of the smooth sign(dq) in the Coulomb term
    current_lsb_a: float = CURRENT_LSB_A
    gear_ratio: float = GEAR_RATIO
    v_nominal_v: float = RATED_VOLTAGE_V
    _arrays: dict[str, NDArray[np.float64]] = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        if self.n_joints < 1:
            raise ModelError(f"n_joints is {self.n_joints}; need at least 1")
        if not self.standby_current_a >= 0:
            raise ModelError(f"standby_current_a must be >= 0, got {self.standby_current_a}")
        if self.dq_eps_radps <= 0:
            raise ModelError(f"dq_eps_radps must be > 0, got {self.dq_eps_radps}")
        arrays = {}
        for f in fields(self):
            if f.name in ("kt_nm_per_a", "r_ohm", "ke_v_s_per_rad", "coulomb_nm",
                          "viscous_nm_s_per_rad", "current_limit_a"):
                arr = _per_joint(getattr(self, f.name), self.n_joints, f.name)
                arr.setflags(write=False)
                arrays[f.name] = arr
        for name in ("kt_nm_per_a", "r_ohm", "ke_v_s_per_rad", "current_limit_a"):
            if np.any(arrays[name] <= 0):
                raise ModelError(f"servo parameter {name} must be > 0, got {arrays[name]}")
        for name in ("coulomb_nm", "viscous_nm_s_per_rad"):
            if np.any(arrays[name] < 0):
                raise ModelError(f"servo parameter {name} must be >= 0, got {arrays[name]}")
        object.__setattr__(self, "_arrays", arrays)

    def array(self, name: str) -> NDArray[np.float64]:
        """The per-joint parameter ``name`` as a read-only (n_joints,) array."""
        return self._arrays[name]

    @property
    def gear_efficiency(self) -> NDArray[np.float64]:
        """kt / ke per joint: the fraction of electromagnetic torque reaching the output."""
        return self._arrays["kt_nm_per_a"] / self._arrays["ke_v_s_per_rad"]


class ServoModel:
    """Current <-> torque, torque limits and electrical power for the joint servos.

    All methods broadcast over leading axes: inputs of shape (..., n_joints) (for example
    (N, 11) samples x joints) give outputs of the same shape. ``v_bus_v`` broadcasts too
    (a scalar, (N, 1) per sample, or (N, 11) per module pack).
    """

    def __init__(self, params: ServoParams | None = None) -> None:
        self.params = params if params is not None else ServoParams()
        p = self.params
        self._kt = p.array("kt_nm_per_a")
        self._r = p.array("r_ohm")
        self._ke = p.array("ke_v_s_per_rad")
        self._fc = p.array("coulomb_nm")
        self._fv = p.array("viscous_nm_s_per_rad")
        self._ilim = p.array("current_limit_a")

    def friction_nm(self, dq_radps: ArrayLike) -> NDArray[np.float64]:
        """Gearbox friction torque (N m) opposing motion: Coulomb (smoothed) + viscous."""
        dq = np.asarray(dq_radps, dtype=np.float64)
        return self._fc * np.tanh(dq / self.params.dq_eps_radps) + self._fv * dq

    def torque_from_current(self, i_a: ArrayLike, dq_radps: ArrayLike,
                            v_bus_v: ArrayLike = RATED_VOLTAGE_V) -> NDArray[np.float64]:
        """Output torque (N m) from present current (A) at joint speed dq (rad/s).

        The current is first bounded by what the bus can drive at this speed
        (``available_current_a``), then ``tau = kt i - friction(dq)``.
        """
        i = self.clip_current(i_a, dq_radps, v_bus_v)
        return self._kt * i - self.friction_nm(dq_radps)

    def current_from_torque(self, tau_nm: ArrayLike, dq_radps: ArrayLike,
                            v_bus_v: ArrayLike = RATED_VOLTAGE_V) -> NDArray[np.float64]:
        """Present current (A) needed for output torque tau (N m) at speed dq (rad/s).

        Inverse of ``torque_from_current`` inside the limits; outside them the current is
        clipped to the available range (so the round trip then returns the limit torque).
        """
        i = (np.asarray(tau_nm, dtype=np.float64) + self.friction_nm(dq_radps)) / self._kt
        return self.clip_current(i, dq_radps, v_bus_v)

    def available_current_a(self, dq_radps: ArrayLike, v_bus_v: ArrayLike = RATED_VOLTAGE_V
                            ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """(i_min, i_max) in A reachable at speed dq with the bus voltage (PWM in [-1, 1])."""
        dq = np.asarray(dq_radps, dtype=np.float64)
        v = np.asarray(v_bus_v, dtype=np.float64)
        emf = self._ke * dq
        i_max = np.minimum((v - emf) / self._r, self._ilim)
        i_min = np.maximum((-v - emf) / self._r, -self._ilim)
        return i_min, i_max

    def clip_current(self, i_a: ArrayLike, dq_radps: ArrayLike,
                     v_bus_v: ArrayLike = RATED_VOLTAGE_V) -> NDArray[np.float64]:
        """Current bounded to what the servo can drive at this speed and voltage."""
        i_min, i_max = self.available_current_a(dq_radps, v_bus_v)
        # Beyond no-load speed i_min > i_max cannot happen for |dq| < v/ke; past it the
        # motor is being back-driven and the bound collapses to the nearer limit.
        return np.clip(np.asarray(i_a, dtype=np.float64), np.minimum(i_min, i_max), i_max)

    def torque_limits_nm(self, dq_radps: ArrayLike, v_bus_v: ArrayLike = RATED_VOLTAGE_V
                         ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """(tau_min, tau_max) in N m the servo can deliver at speed dq (torque-speed line)."""
        i_min, i_max = self.available_current_a(dq_radps, v_bus_v)
        fr = self.friction_nm(dq_radps)
        return self._kt * np.minimum(i_min, i_max) - fr, self._kt * i_max - fr

    def applied_voltage_v(self, i_a: ArrayLike, dq_radps: ArrayLike) -> NDArray[np.float64]:
        """Winding terminal voltage (V): R i + ke dq."""
        result: NDArray[np.float64] = self._r * np.asarray(i_a, dtype=np.float64) + self._ke * np.asarray(dq_radps)
        return result

    def electrical_power_w(self, tau_nm: ArrayLike, dq_radps: ArrayLike,
                           v_bus_v: ArrayLike = RATED_VOLTAGE_V, *,
                           regen: bool = False) -> NDArray[np.float64]:
        """Electrical power (W) drawn per joint: I^2 R (copper loss) + ke dq I (back-EMF work).

        With ``regen=False`` (default) a joint that is being back-driven returns no energy
        to the pack: negative values are clipped to 0 (the usual convention for cost of
        transport; the Dynamixel driver does not report regeneration). The gear friction
        is inside the current, so mechanical output + friction + copper = electrical.
        """
        i = self.current_from_torque(tau_nm, dq_radps, v_bus_v)
        p = self._r * i * i + self._ke * np.asarray(dq_radps, dtype=np.float64) * i
        return p if regen else np.maximum(p, 0.0)

    def standby_power_w(self, v_bus_v: ArrayLike = RATED_VOLTAGE_V) -> NDArray[np.float64]:
        """Power (W) each servo's electronics draw whatever the motor does, (..., n_joints)."""
        v = np.asarray(v_bus_v, dtype=np.float64)
        return np.broadcast_to(v * self.params.standby_current_a,
                               np.broadcast_shapes(v.shape, (self.params.n_joints,))).copy()

    def current_to_counts(self, i_a: ArrayLike) -> NDArray[np.int64]:
        """Present-current register value (LSB 2.69 mA), rounded."""
        return np.rint(np.asarray(i_a, dtype=np.float64) / self.params.current_lsb_a).astype(np.int64)

    def counts_to_current(self, counts: ArrayLike) -> NDArray[np.float64]:
        """Current (A) from a present-current register value."""
        return np.asarray(counts, dtype=np.float64) * self.params.current_lsb_a

    def no_load_speed_radps(self, v_bus_v: ArrayLike = RATED_VOLTAGE_V) -> NDArray[np.float64]:
        """Speed (rad/s) at which the available torque reaches zero (friction included)."""
        # kt (v - ke w)/R = fc + fv w  (for w >> dq_eps) -> w = (kt v / R - fc) / (kt ke / R + fv)
        v = np.asarray(v_bus_v, dtype=np.float64)
        return (self._kt * v / self._r - self._fc) / (self._kt * self._ke / self._r + self._fv)
