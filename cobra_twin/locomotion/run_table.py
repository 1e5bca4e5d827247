"""A :class:`Run` as a flat table and back, so that saved results can be re-read without the log.

One table for a hardware run and a twin run alike (``run_<source>.parquet`` in a result
folder): reports, the viewer and the campaign catalog read the runs from the folder, and a
replay writes the twin's run in the same columns, so both sides stay in one model.

Columns (J joints, L links; ``NN`` counts from 01)::

    t_ns                               int64, ns on the log's clock
    t_s                                seconds since the run's t0 (read back from t_ns)
    q_NN_rad, dq_NN_radps              joint angle and rate
    qcmd_NN_rad, tau_NN_nm, i_NN_a     command, torque, current (absent when the run lacks them)
    v_pack_v                           pack voltage (absent when the run lacks it)
    head_x_m .. head_z_m               head position, world frame
    head_qx .. head_qw                 head orientation, xyzw (head -> world)
    com_x_m .. com_z_m                 whole-body centre of mass, world frame
    link_NN_x_m .. link_NN_z_m         link centres, world frame

The scalars of the run (name, ``t0_ns``, sources, mass) are :func:`run_header`, written
beside the table (``metrics.json`` section ``runs``).
"""

from __future__ import annotations

from collections.abc import Iterator, Mapping
from typing import Any

import numpy as np
import pandas as pd

from cobra_twin.errors import LocomotionError
from cobra_twin.locomotion.run import F64, Run

_XYZ = ("x", "y", "z")
_QUAT = ("qx", "qy", "qz", "qw")
# optional (N, J) signals: Run attribute -> column name format
_JOINT_SIGNALS = {"q_rad": "q_{:02d}_rad", "dq_radps": "dq_{:02d}_radps", "qcmd_rad": "qcmd_{:02d}_rad",
                  "tau_nm": "tau_{:02d}_nm", "i_a": "i_{:02d}_a"}


def _columns(fmt: str, n: int) -> list[str]:
    return [fmt.format(k + 1) for k in range(n)]


def run_table(run: Run, rows: slice = slice(None)) -> pd.DataFrame:
    """The run as one row per sample (see the module docstring for the columns); ``rows``: of
    those samples only (the table's rows ``rows``, value for value)."""
    t_ns = run.t_ns[rows]
    cols: dict[str, Any] = {"t_ns": t_ns.astype(np.int64), "t_s": (t_ns - run.t0_ns).astype(np.float64) * 1e-9}
    for attr, fmt in _JOINT_SIGNALS.items():
        arr = getattr(run, attr)
        if arr is not None:
            cols.update(zip(_columns(fmt, run.n_joints), np.asarray(arr[rows], np.float64).T, strict=True))
    if run.v_pack_v is not None:
        cols["v_pack_v"] = run.v_pack_v[rows]
    cols.update(zip((f"head_{a}_m" for a in _XYZ), run.head_p_m[rows].T, strict=True))
    cols.update(zip((f"head_{a}" for a in _QUAT), run.head_quat_xyzw[rows].T, strict=True))
    cols.update(zip((f"com_{a}_m" for a in _XYZ), run.com_m[rows].T, strict=True))
    for k in range(run.link_p_m.shape[1]):
        cols.update(zip((f"link_{k + 1:02d}_{a}_m" for a in _XYZ), run.link_p_m[rows, k, :].T, strict=True))
    return pd.DataFrame(cols)


def run_table_blocks(run: Run, n_rows: int) -> Iterator[pd.DataFrame]:
    """:func:`run_table` ``n_rows`` samples at a time, in order (their concatenation is the table):
    for a writer that writes a long run's table a block at a time."""
    if n_rows < 1:
        raise LocomotionError(f"run table blocks of {n_rows} rows; give at least 1")
    for start in range(0, len(run.t_ns), n_rows):
        yield run_table(run, slice(start, start + n_rows))


def run_header(run: Run) -> dict[str, Any]:
    """The run's scalars, JSON-ready (what :func:`run_from_table` needs beside the table)."""
    return {"name": run.name, "t0_ns": int(run.t0_ns), "pose_source": run.pose_source,
            "com_source": run.com_source, "mass_kg": float(run.mass_kg), "spec_source": run.spec_source,
            "n_joints": run.n_joints, "n_links": int(run.link_p_m.shape[1]), "notes": list(run.notes)}


def _optional(df: pd.DataFrame, names: list[str]) -> F64 | None:
    if any(c not in df.columns for c in names):
        return None
    block: F64 = df[names].to_numpy(np.float64)
    return block


def _required(df: pd.DataFrame, names: list[str], what: str) -> F64:
    block = _optional(df, names)
    if block is None:
        missing = [c for c in names if c not in df.columns]
        raise LocomotionError(f"run table lacks the {what} columns {missing[:3]}"
                              f"{' ...' if len(missing) > 3 else ''}; was it written by run_table?")
    return block


def run_from_table(df: pd.DataFrame, header: Mapping[str, Any]) -> Run:
    """The :class:`Run` that :func:`run_table` and :func:`run_header` wrote.

    Raises
    ------
    LocomotionError
        A required column or header field is missing, or the arrays disagree in shape.
    """
    try:
        j, n_links = int(header["n_joints"]), int(header["n_links"])
        name, t0 = str(header["name"]), int(header["t0_ns"])
    except (KeyError, TypeError, ValueError) as err:
        raise LocomotionError(f"run header lacks or mangles {err}; expected the fields of run_header") from err
    if "t_ns" not in df.columns:
        raise LocomotionError("run table lacks its t_ns column")
    joint = {attr: _optional(df, _columns(fmt, j)) for attr, fmt in _JOINT_SIGNALS.items()}
    q = _required(df, _columns(_JOINT_SIGNALS["q_rad"], j), "joint angle")
    dq = _required(df, _columns(_JOINT_SIGNALS["dq_radps"], j), "joint rate")
    links = _required(df, [f"link_{k + 1:02d}_{a}_m" for k in range(n_links) for a in _XYZ], "link")
    head_p = _required(df, [f"head_{a}_m" for a in _XYZ], "head position")
    head_q = _required(df, [f"head_{a}" for a in _QUAT], "head orientation")
    com = _required(df, [f"com_{a}_m" for a in _XYZ], "centre of mass")
    return Run(name=name, t_ns=df["t_ns"].to_numpy(np.int64), t0_ns=t0, q_rad=q, dq_radps=dq,
               qcmd_rad=joint["qcmd_rad"], tau_nm=joint["tau_nm"], i_a=joint["i_a"],
               v_pack_v=df["v_pack_v"].to_numpy(np.float64) if "v_pack_v" in df.columns else None,
               head_p_m=head_p, head_quat_xyzw=head_q, com_m=com,
               link_p_m=links.reshape(len(df), n_links, 3), pose_source=str(header.get("pose_source", "unknown")),
               com_source=str(header.get("com_source", "unknown")), mass_kg=float(header.get("mass_kg", np.nan)),
               spec_source=str(header.get("spec_source", "unknown")), notes=tuple(header.get("notes", ())))
