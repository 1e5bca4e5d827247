"""The parts of the estimate's and the contacts' results that no reader after their stage uses,
let go once their last reader is done with them.

:class:`~cobra_twin.pipeline.analysis.TrialAnalysis` holds the estimate and the contact
estimate to the end of the analysis (the writer, the report and the recording read them), so
every array they hold sat under the replay's peak and under the write, growing with the
trial's length. Of the filter's output the later stages read its stamps (``n_states`` in the
diagnostics), its update table and its IMU gaps (the verdict, the diagnostics), never its
per-state arrays: of those the contacts stage reads the attitude, velocity and gyro bias (its
detector is fed the filter's attitude and rates), no stage after the estimate the position,
accelerometer bias, 1-sigma and covariance. Of the contact fit the later stages read the
normal forces (the timeline's ``fn_XX_n`` columns, the detector's ``signal``) and never its
world force vectors, gaps or misfit, read by the detector and the contact scoring alone.
Measured at the replay's start on a 120 s trial (12,000 joint samples, 24,000 filter
states): 6.0 MB of filter states and 4.7 MB of contact fit, about 0.09 MB per log second; at
the contacts' start 4.0 MB of filter states.

What is let go is left as an array with no rows and the field's other dimensions, so that a
reader that came to need it later fails on its shape rather than reading stale values; the
fields' docstrings (``EskfResult``, ``ForceEstimate``) still describe the whole arrays, as the
estimation and contacts verbs return them.
"""

from __future__ import annotations

from dataclasses import replace
from typing import Any

import numpy as np
from numpy.typing import NDArray

from cobra_twin.estimation.contacts.detect import ContactEstimate
from cobra_twin.estimation.pipeline import EstimateResult

#: the per-state arrays of the filter's output that no reader after the estimate uses (its
#: position, accelerometer bias and 1-sigma; and its covariance, where kept)
FILTER_STATES_PAST_ESTIMATE = ("p_m", "ba_mps2", "sigma")
#: the per-state arrays that the contacts stage reads last (the detector's attitude, velocity
#: and gyro bias)
FILTER_STATES_PAST_CONTACTS = ("quat_xyzw", "v_mps", "bg_radps")
#: the fields of the contact fit that no reader after the contact scoring uses
CONTACT_FIT_LET_GO = ("f_world_n", "gap_m", "fit_rms")


def _no_rows(a: NDArray[np.float64]) -> NDArray[np.float64]:
    """An array of ``a``'s dtype and trailing shape with no rows (what stands for ``a`` let go)."""
    return np.empty((0, *a.shape[1:]), a.dtype)


def _filter_without(est: EstimateResult, names: tuple[str, ...]) -> EstimateResult:
    """``est`` with the filter's per-state arrays ``names`` let go (and its covariance)."""
    if est.eskf is None:
        return est
    f = est.eskf
    gone: dict[str, Any] = {name: _no_rows(getattr(f, name)) for name in names}
    return replace(est, eskf=replace(f, **gone, P=None if f.P is None else _no_rows(f.P)))


def estimate_past_estimate(est: EstimateResult) -> EstimateResult:
    """``est`` as the stages after it read it: :data:`FILTER_STATES_PAST_ESTIMATE` let go; its
    head track, the states the contacts read, stamps, updates, gaps and the rest as they are."""
    return _filter_without(est, FILTER_STATES_PAST_ESTIMATE)


def estimate_past_contacts(est: EstimateResult) -> EstimateResult:
    """``est`` as the stages after the contacts read it: every filter per-state array let go
    (:data:`FILTER_STATES_PAST_ESTIMATE` and :data:`FILTER_STATES_PAST_CONTACTS`), its stamps kept."""
    return _filter_without(est, FILTER_STATES_PAST_ESTIMATE + FILTER_STATES_PAST_CONTACTS)


def contacts_past_scoring(contacts: ContactEstimate) -> ContactEstimate:
    """``contacts`` with its fit's world forces, gaps and misfit (:data:`CONTACT_FIT_LET_GO`)
    let go; its states, signal, events, normal forces and the rest as they are."""
    if contacts.forces is None:
        return contacts
    fit = contacts.forces
    gone: dict[str, Any] = {name: _no_rows(getattr(fit, name)) for name in CONTACT_FIT_LET_GO}
    return replace(contacts, forces=replace(fit, **gone))
