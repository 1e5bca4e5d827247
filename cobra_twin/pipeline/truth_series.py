"""The contact truth behind the report's gait diagram (evaluation code: reads ``/groundtruth/*``).

Like :mod:`cobra_twin.pipeline.truth_scoring`, ``estimation.evaluate`` and
``estimation.contacts.score``, this module reads the simulated log's truth, hence its name;
the analysis calls it on the trial it already has open, where it scores the contacts, so
the report's truth costs no second pass over the log.
"""

from __future__ import annotations

import pandas as pd

from cobra_twin.estimation.contacts.detect import ContactEstimate
from cobra_twin.estimation.contacts.score import resample_truth, truth_from_trial
from cobra_twin.ingest import Trial


#: truth roles no stage of the analysis reads, let go when it opens a log: the simulator's 1 kHz
#: servo truth and centre of mass (scored by :mod:`cobra_twin.pipeline.truth_scoring` on a trial
#: opened for it), 19 MB per minute of log that sat under every stage's peak
TRUTH_THE_ANALYSIS_SKIPS = ("groundtruth_joint_states", "groundtruth_com")

#: truth roles the analysis reads late, if at all: set aside in temporary files as the log is
#: read, never whole in memory (:func:`cobra_twin.ingest.open_trial`'s ``aside``): the 1 kHz
#: contact truth (read by the contact scoring only) and head pose (the reference only where the
#: log has no motion capture), 0.20 MB per log second that sat under the read's peak
TRUTH_THE_ANALYSIS_SETS_ASIDE = ("groundtruth_contacts", "groundtruth_head_pose")


def contact_truth_table(contacts: ContactEstimate, trial: Trial) -> pd.DataFrame | None:
    """The log's contact truth resampled onto the detector's stamps: ``t_s`` and ``contact_NN``
    (bool) per link; None when the log has no contact truth."""
    if "groundtruth_contacts" not in trial.roles:
        return None
    # the diagram shows states only: the truth's forces (the larger part of it) are not read
    state, _ = resample_truth(truth_from_trial(trial, len(contacts.link_names), forces="none"), contacts.t_s)
    ids = [n.split("_")[-1] for n in contacts.link_names]
    return pd.DataFrame({"t_s": contacts.t_s, **{f"contact_{i}": state[:, j] for j, i in enumerate(ids)}})
