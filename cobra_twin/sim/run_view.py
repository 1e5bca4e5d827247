"""A twin run (:class:`~cobra_twin.sim.recording.SimRun`) as the shared run model.

The twin knows its whole-body centre of mass exactly (the link centres PyBullet reports,
weighted by the spec's module masses), applies its torques itself, and its servo model
gives the current each torque needs; so the twin's figures come out of the same
``cobra_twin.locomotion`` code as a field log's.
"""

from __future__ import annotations

import numpy as np
import pandas as pd
from numpy.typing import NDArray

from cobra_twin.contract import NOMINAL_PACK_VOLTAGE_V
from cobra_twin.locomotion.run import Run
from cobra_twin.model.servo import ServoModel
from cobra_twin.sim.recording import SimRun

F64 = NDArray[np.float64]

#: The twin's runs start on this stamp unless told otherwise (2026-01-01T00:00:00Z), like a log's.
DEFAULT_T0_NS = 1_767_225_600_000_000_000


def run_of(sim: SimRun, *, rate_hz: float | None = 100.0, t0_ns: int = DEFAULT_T0_NS,
           servo: ServoModel | None = None, v_bus_v: float = NOMINAL_PACK_VOLTAGE_V,
           name: str | None = None) -> Run:
    """The twin run on the shared run model.

    Parameters
    ----------
    sim : the twin run.
    rate_hz : sample rate of the view (the logs' joint rate, 100 Hz, by default); None keeps
        every recorded sample.
    t0_ns : absolute stamp of the run's t = 0.
    servo : servo model for the current each applied torque needs (nominal XH540 when None).
    v_bus_v : the twin's bus voltage, V.
    """
    t = sim.t_s
    idx = np.arange(t.size)
    if rate_hz is not None and t.size > 1:
        dt = float(np.median(np.diff(t)))
        step = max(int(round(1.0 / (rate_hz * dt))), 1)
        idx = idx[::step]
    spec = sim.spec
    jn = [n.split("_")[1] for n in spec.joint_names]
    ln = [n.split("_")[1] for n in spec.link_names]
    j, h, lk = sim.joints, sim.head, sim.links

    def cols(df: pd.DataFrame, fmt: str, ids: list[str]) -> F64:
        out: F64 = df[[fmt.format(i) for i in ids]].to_numpy(np.float64)[idx]
        return out

    q, dq = cols(j, "q_{}_rad", jn), cols(j, "dq_{}_radps", jn)
    tau, qcmd = cols(j, "tau_{}_nm", jn), cols(j, "qcmd_{}_rad", jn)
    links = np.stack([cols(lk, f"{a}_{{}}_m", ln) for a in "xyz"], axis=-1)
    m = np.asarray(spec.module_masses_kg, dtype=np.float64)
    com = np.einsum("nlk,l->nk", links, m / m.sum())
    sm = servo if servo is not None else ServoModel()
    v = np.full(idx.size, v_bus_v)
    t_ns = t0_ns + np.rint(t[idx] * 1e9).astype(np.int64)
    return Run(name=name or f"twin:{sim.gait_name}@{sim.terrain_name}", t_ns=t_ns, t0_ns=t0_ns,
               q_rad=q, dq_radps=dq, qcmd_rad=qcmd, tau_nm=tau,
               i_a=sm.current_from_torque(tau, dq, v[:, None]), v_pack_v=v,
               head_p_m=h[["x_m", "y_m", "z_m"]].to_numpy(np.float64)[idx],
               head_quat_xyzw=h[["qx", "qy", "qz", "qw"]].to_numpy(np.float64)[idx],
               com_m=com, link_p_m=links, pose_source="twin", com_source="exact",
               mass_kg=float(m.sum()), spec_source="twin spec")

