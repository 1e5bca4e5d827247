"""The parts of the estimate's and the contacts' results that no reader after their stage uses,
let go once their last reader is done with them.

:class:`~cobra_twin.pipeline.analysis.TrialAnalysis` holds the estimate and the contact
estimate to the end of the analysis (the writer, the report and the recording read them), so
every array they hold sat under the replay's peak and under the write, growing with the
trial's length. Of the filter's output the later stages read its stamps (``n_states`` in the
diagnostics), its update table and its IMU gaps (the verdict, the diagnostics), never its
per-state arrays: those (position, velocity, attitude, biases, 1-sigma, covariance) are read
by the contacts stage alone, whose detector is fed the filter's attitude and rates. Of the
contact fit the later stages read the normal forces (the timeline's ``fn_XX_n`` columns, the
detector's ``signal``) and never its world force vectors, gaps or misfit, read by the
detector and the contact scoring alone. Measured at the replay's start on a 120 s trial
(12,000 joint samples, 24,000 filter states): 6.0 MB of filter states and 4.7 MB of contact
fit, about 0.09 MB per log second.

What is let go is left as an array with no rows and the field's other dimensions, so that a
reader that came to need it later fails on its shape rather than reading stale values; the
fields' docstrings (``EskfResult``, ``ForceEstimate``) still describe the whole arrays, as the
estimation and contacts verbs return them.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
from numpy.typing import NDArray

from cobra_twin.estimation.contacts.detect import ContactEstimate
from cobra_twin.estimation.pipeline import EstimateResult

#: the per-state arrays of the filter's output that no reader after the contacts stage uses
FILTER_STATES_LET_GO = ("p_m", "v_mps", "quat_xyzw", "ba_mps2", "bg_radps", "sigma")
#: the fields of the contact fit that no reader after the contact scoring uses
CONTACT_FIT_LET_GO = ("f_world_n", "gap_m", "fit_rms")


def _no_rows(a: NDArray[np.float64]) -> NDArray[np.float64]:
    """An array of ``a``'s dtype and trailing shape with no rows (what stands for ``a`` let go)."""
    return np.empty((0, *a.shape[1:]), a.dtype)


def estimate_past_contacts(est: EstimateResult) -> EstimateResult:
    """``est`` with its filter's per-state arrays (:data:`FILTER_STATES_LET_GO`, and the
    covariance) let go; its head track, stamps, updates, gaps and the rest as they are."""
    if est.eskf is None:
        return est
    f = est.eskf
    return replace(est, eskf=replace(f, p_m=_no_rows(f.p_m), v_mps=_no_rows(f.v_mps), quat_xyzw=_no_rows(f.quat_xyzw),
                                     ba_mps2=_no_rows(f.ba_mps2), bg_radps=_no_rows(f.bg_radps),
                                     sigma=_no_rows(f.sigma), P=None if f.P is None else _no_rows(f.P)))


def contacts_past_scoring(contacts: ContactEstimate) -> ContactEstimate:
    """``contacts`` with its fit's world forces, gaps and misfit (:data:`CONTACT_FIT_LET_GO`)
    let go; its states, signal, events, normal forces and the rest as they are."""
    if contacts.forces is None:
        return contacts
    fit = contacts.forces
    return replace(contacts, forces=replace(fit, f_world_n=_no_rows(fit.f_world_n), gap_m=_no_rows(fit.gap_m),
                                            fit_rms=_no_rows(fit.fit_rms)))
