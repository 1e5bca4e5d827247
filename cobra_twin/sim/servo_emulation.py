"""Servo emulation plug point: joint goal positions in, joint torques out, every physics step.

The default is the paper's simulator ("Simulations"): a PID with Kp 80 N m/rad,
Kd 30 N m s/rad, Ki 10 N m/(rad s) at 1 kHz, its torque saturated at the peak rating
(10 N m). The derivative acts on the tracking-error rate (goal velocity minus joint
velocity): a derivative on the joint velocity alone would, at Kd = 30, saturate the servo
during any gait (30 N m s/rad x 1 rad/s > 10 N m). The integral is clamped so that Ki
times it never exceeds the torque limit (anti-windup).

Discrete-time stability. At 1 kHz an explicit damper Kd = 30 N m s/rad on a module whose
inertia about its joint is about 4e-3 kg m^2 is unstable (dt Kd / I = 7.5 > 2): the joint
chatters at the torque limit. The paper's ODE3 solver has the same bound, so its servo
must have carried inertia the paper does not list (the rotor's, reflected through 272.5:1).
Here the derivative term is applied implicitly (backward Euler):
tau_D = (I + dt Kd A)^-1 Kd e_dot, with A the joint block (n x n) of the free robot's
inverse inertia (the joints' mobility, base coupling included), which the twin refreshes
every few steps (``set_plant``). For slow modes (dt Kd |A| << 1) this is the paper's Kd;
for the fast, light modes it is the damping a 1 kHz step can apply without chatter.

Datasets plug in perturbed emulators (backlash, lag, compliance, friction) with the same
two methods.
"""

from __future__ import annotations

from typing import Protocol, cast, runtime_checkable

import numpy as np
from numpy.typing import NDArray

from cobra_twin.errors import ConfigError
from cobra_twin.model.spec import PidGains

_F64 = NDArray[np.float64]  # for cast() in set_plant: subscripting NDArray per call costs ~3.4 us


@runtime_checkable
class ServoEmulator(Protocol):
    """A joint-level controller emulating the servos.

    ``reset`` is called once per run before the first step; ``torque_nm`` once per
    physics step with arrays of shape (n_joints,) and returns the torques (n_joints,) N m
    the twin applies. The emulator may keep state between steps (integrators, delay lines).
    """

    def reset(self, n_joints: int, dt_s: float, rng: np.random.Generator) -> None:
        ...

    def torque_nm(self, qcmd_rad: NDArray[np.float64], dqcmd_radps: NDArray[np.float64],
                  q_rad: NDArray[np.float64], dq_radps: NDArray[np.float64]) -> NDArray[np.float64]:
        ...


class PidServo:
    """The paper's PID with torque saturation (see module doc).

    Parameters
    ----------
    gains : Kp, Kd, Ki (``PidGains``, the spec's by default).
    tau_limit_nm : symmetric saturation, N m (the spec's peak torque, 10 N m).
    """

    def __init__(self, gains: PidGains | None = None, tau_limit_nm: float = 10.0) -> None:
        self.gains = gains if gains is not None else PidGains()
        if not tau_limit_nm > 0:
            raise ConfigError(f"tau_limit_nm must be > 0, got {tau_limit_nm}")
        self.tau_limit_nm = float(tau_limit_nm)
        self._integral = np.zeros(0)
        self._dt = 1e-3
        self._i_max = np.inf
        self._kd_mat: NDArray[np.float64] = np.zeros((0, 0))
        self._eye: NDArray[np.float64] = np.zeros((0, 0))
        self._kd_eye: NDArray[np.float64] = np.zeros((0, 0))
        self._kp = float(self.gains.kp)
        self._ki = float(self.gains.ki)

    def set_plant(self, joint_mobility: NDArray[np.float64]) -> None:
        """Refresh A (n_joints, n_joints), 1/(kg m^2), for the implicit derivative term."""
        n = joint_mobility.shape[0]
        if self._eye.shape[0] != n:  # the identity and Kd I are kept: this runs every 20 ms of a run
            self._eye = np.eye(n)
            self._kd_eye = self.gains.kd * self._eye
        # float64 operands give a float64 solution; numpy's stubs only promise floating[Any]
        self._kd_mat = cast(_F64,
                            np.linalg.solve(self._eye + self._dt * self.gains.kd * joint_mobility, self._kd_eye))

    def reset(self, n_joints: int, dt_s: float, rng: np.random.Generator) -> None:
        self._integral = np.zeros(n_joints)
        self._dt = float(dt_s)
        self._i_max = self.tau_limit_nm / self.gains.ki if self.gains.ki > 0 else np.inf
        self._kd_mat = float(self.gains.kd) * np.eye(n_joints)

    def torque_nm(self, qcmd_rad: NDArray[np.float64], dqcmd_radps: NDArray[np.float64],
                  q_rad: NDArray[np.float64], dq_radps: NDArray[np.float64]) -> NDArray[np.float64]:
        # ufunc min/max rather than np.clip, the integral updated in place and ndarray.dot
        # (the same BLAS gemv as @, with less dispatch): this runs 1000 times per simulated second
        err = qcmd_rad - q_rad
        integ = self._integral
        integ += err * self._dt
        np.minimum(integ, self._i_max, out=integ)
        np.maximum(integ, -self._i_max, out=integ)
        tau: NDArray[np.float64] = self._kd_mat.dot(dqcmd_radps - dq_radps)
        tau += self._kp * err
        tau += self._ki * integ
        np.minimum(tau, self.tau_limit_nm, out=tau)
        np.maximum(tau, -self.tau_limit_nm, out=tau)
        return tau
