"""Contact onset per link from joint-torque residuals and the head IMU (issue 6).

Flow: :func:`inputs.motion_from_trial` (or :func:`inputs.motion_from_tables` for twin tables)
-> :class:`residual.MotionInput` -> a detector from :func:`detect.make_detector`
(``observer`` | ``inverse-dynamics`` | ``quasi-static`` | ``threshold``) ->
:class:`detect.ContactEstimate` (per-link state, estimated normal force, events, duty
factors). Inside a residual detector: :mod:`dynamics` (floating-base M, h, C^T u, contact
Jacobians), :mod:`residual` (momentum observer / inverse dynamics), :mod:`isolate`
(friction-cone NNLS per sample with a kinematic gap prior; solved in batches through
:mod:`dual_nnls`, one sample at a time by :mod:`active_set`), :mod:`events` (noise-floor
hysteresis, events, duty factors), :mod:`still` (the still start: a straight robot at rest
has every link down). :mod:`stage` runs it on a Trial, with the body model from the log's
robot description. The chain state, the rigid-body terms and the force fit are computed in
fixed-size blocks of samples over time (``residual.TERMS_BLOCK``, ``isolate.CHUNK_SAMPLES``),
keeping only per-sample vectors: memory flat in the trial's length. Only the ``score*``
modules read contact truth: :mod:`score` (raw per-sample figures), :mod:`score_stance`
(stance phases as gait analysis counts them, the still start's lift-off), :mod:`score_family`
(a member of the leave-out study on the stand-in family), :mod:`score_study` (the study: its
folds, leave-one-out or on one training member per kind of ground, are :mod:`score_folds`).
"""
