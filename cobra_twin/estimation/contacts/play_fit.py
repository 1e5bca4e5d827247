"""Link angles behind the gear play from the contact constraint: loaded links lie on the ground.

The encoders read the servo shafts; each link sits somewhere within half the play ``b / 2`` of
its shaft. The torque-sign model (``inputs.backlash_corrected``) puts it at ``-(b / 2) tanh(tau /
take_up)``, which leaves about 2 deg RMS of link-angle error with 6-9 deg of play and, through
the chain, puts the links the truth has in stance 10 mm apart in height (the spread of the
loaded links' lowest points about their mean, per sample; 4.5 mm from the true link angles:
the shell and contact model's own scatter; ``rigid_nominal``). As legged-robot leg odometry
does, the links that carry load tell where the others are: they lie on the ground. So, per
sample, the play positions ``d`` (J,) (the link angle less the torque-sign model's) are those
that minimise

    sum_{l loaded} (z_l + dz_l/dq . d - c)^2 / s_g^2  +  sum_j d_j^2 / s_j^2

over ``d`` and the ground's height ``c`` (the plane level in the head attitude's world frame:
the attitude is measured; a plane tilted as the gaps' plane is did worse, see the end), one Gauss-Newton step at a time from the torque-sign angles, each step's link
angles clipped into the play (:func:`fit_play`). ``z_l`` is the height of link ``l``'s lowest
shell point (``isolate.candidate_points``), ``dz_l/dq`` the derivative of that point held fixed
to its link (:func:`height_jacobian`; the soft support point of a rolled flat underside also
slides on its own, about 1 % of the derivative); ``s_g`` the
loaded links' scatter about the plane (``gap_sigma_m``, the study's constant); ``s_j`` how
unsure the torque-sign model is of joint ``j``'s side, ``(b / 2) sqrt(1 - tanh^2(tau / take_up))``
(half the play at zero torque, the play taken up at several take-ups) with a floor of
:data:`PRIOR_FLOOR_FRACTION` of half the play. The loaded links are those a first force fit
finds carrying a clear share of the weight (``compliance.loaded_links``); on sand they sit
at about one stance depth, the same for all, which the plane's height absorbs. The temporal
smoothness is the detector's own conditioning (a zero-phase 3 Hz low-pass of the angles,
``inputs.condition_motion``), which the second force fit runs on. Where the still start's
play operator knows the angles (a straight robot at rest: links straight until the shafts
meet them; ``still.hand_over_share``) the prior is sure in that share (``known``).

In the detector (``ResidualDetector.play_fit_gap_m``, off by default) the whole fit runs
twice, as the compliance calibration does: a first fit on the torque-sign angles, whose loaded
links give the constraint, then the fit on the constraint's angles; the trial's stance depth
(sand) stays the first pass's, because the constraint lays the loaded links onto one plane by
construction and the second pass's gaps no longer show how far they sink below one another
(``sand_nominal``: the depth the second pass would read falls from 41 to 18 mm, and the fusion's
mid-point, a fraction of it, with it: duty error 0.001 -> 0.099 with the shipped fusion).

Measured against the family's true link angles and the gaps they give (``score_play_fit``,
``benchmarks/play_angles.py --play-fit``; see that module's doc for the table): the link angles
move little (RMS over the gait 0.0-0.14 deg nearer the truth; pitch joints near the true onsets
0.0-0.4 deg), but the kinematic gaps the decoder reads come 2-3 times nearer to those of the
true angles (RMS 15-18 mm -> 5-9 mm on every member with 6-9 deg of play; just before the true
onsets their mean bias +5..+10 mm -> +2..+4 mm), where the load-gated operator
(removed; its record is in ``still``), 0.1-0.5 deg nearer in angle, put the gaps further off (16-29 mm; a scratch
measurement, see ``score_play_fit``).

Held out (``benchmarks/contact_accuracy.py --leave-out --play-fit``, branch playfit from main
f727e74, leave-one-out; the grid offers gap scatters None / 5 mm / 1 cm, ``score_family.PLAY_FITS``,
each with its own fits, beside every other constant): every one of the 11 folds chose the play
fit on its training members (rigid 5 folds at 5 mm, 1 at 1 cm; sand 4 at 1 cm, 1 at 5 mm).
Without -> with (stance at 2 % of the weight; onset and lift-off F1 within 5 % of the period)::

    member               chose   state F1      onset F1    lift-off F1  duty error     first lift-off ms
    rigid_nominal          0.01  0.925 0.943  0.52 0.65  0.67 0.76  0.043 0.042    +70   +20
    rigid_soft_light      0.005  0.920 0.934  0.45 0.63  0.71 0.69  0.068 0.065    -20   -20
    rigid_stiff_round     0.005  0.876 0.876  0.59 0.59  0.44 0.44  0.085 0.085    -50   -50
    rigid_heavy_play_g2   0.005  0.895 0.929  0.59 0.70  0.59 0.70  0.035 0.017    -10   -30
    rigid_g2_mu08         0.005  0.933 0.927  0.74 0.73  0.82 0.85  0.034 0.037    -50   -40
    ripples               0.005  0.888 0.911  0.64 0.64  0.69 0.65  0.023 0.058   +130  +110
    sand_nominal           0.01  0.947 0.957  0.59 0.71  0.58 0.72  0.022 0.005    -60   +20
    sand_soft_round        0.01  0.885 0.894  0.21 0.23  0.19 0.35  0.149 0.144   +270    +0
    sand_firm_light        0.01  0.949 0.958  0.67 0.86  0.62 0.69  0.016 0.031    +60   +70
    sand_g2_play           0.01  0.951 0.961  0.73 0.77  0.54 0.76  0.008 0.003    +40   +10
    sand_heavy            0.005  0.955 0.956  0.79 0.79  0.74 0.74  0.035 0.035    -30   -30

Targets met, of 11: state F1 >= 0.85 at 1 / 2 / 5 % 11 / 11 / 10 -> 11 / 11 / 11; onset F1 >= 0.8
0 -> 1 (``sand_firm_light``); duty error <= 0.05 8 -> 7 (``ripples`` .023 -> .058, whose ground is
not a plane); first lift-off within 100 ms 9 -> 10 (``sand_soft_round`` +270 -> 0 ms); beats the
baseline on every figure 7 -> 8. Onset F1 up on 7 members (by 0.02-0.19), level on 3, down on 1
(``rigid_g2_mu08``, 1.5 deg of play, by 0.01). Mean held-out hold objective rigid 1.998 -> 2.114,
sand 1.884 -> 2.155. The detector's real-time factor with it 17-21x on sand, 21-26x on rigid
ground with play (the same run's shipped detector without it: 28-36x, 50-59x; the fit runs
twice). The design was iterated once on these
held-out figures: the first run, with the depth read on the second pass and no sure prior at
the still start, had sand duty and first lift-off fall (``sand_nominal`` duty .022 -> .068,
first lift-off -60 -> -140 ms; counts duty 7, first lift-off 7, onset 2); the stance depth
then stayed the first pass's (the argument above).

The shipped detector (built-in ``events.GAP_FUSION``) with the option at 5 mm
(``--shipped-play-fit 0.005``), without -> with: onset F1 within 5 % of the period
``rigid_nominal`` .69 -> .81, ``rigid_soft_light`` .70 -> .89, ``rigid_heavy_play_g2`` .54 -> .51,
``rigid_g2_mu08`` .61 -> .61, ``ripples`` .56 -> .59, ``sand_nominal`` .71 -> .71,
``sand_soft_round`` .27 -> .30, ``sand_firm_light`` .67 -> .83, ``sand_g2_play`` .85 -> .82,
``sand_heavy`` .75 -> .82 (``rigid_stiff_round``, no play, unchanged); targets met state F1 at
1 / 2 / 5 % 11 / 11 / 9 -> 11 / 11 / 9, onset 1 -> 5, duty 7 -> 7, first lift-off 10 -> 9
(``ripples`` +80 -> +120 ms), beats the baseline 8 -> 7; mean hold objective rigid 1.909 -> 1.994,
sand 2.028 -> 2.170. ``analyze`` does not ship the option: held out the duty count falls by one
(``ripples``), shipped the first lift-off and baseline counts by one each. Its guard, back to the
first pass where the ground is evidently not one plane, and its held-out table: ``play_fit_guard``.

Tried with the shipped fusion in a scratch script and not kept: the constraint's plane tilted
as the gaps' plane is (``isolate.kinematic_gap``'s 0.05 rad tilt prior; ``ripples`` better, hold
objective 1.743 -> 1.884, every other member with play worse, ``rigid_soft_light`` 2.646 ->
2.521, ``sand_firm_light`` 2.442 -> 2.343); a third pass from the second's loaded links (no
member better by more than 0.07, ``sand_nominal`` 2.427 -> 2.367, and the detector at 10x on
sand).

On inclined ground (``benchmarks/contact_slopes.py``: the default robot, backlash 2-10 deg, on
rigid ``SlopeTerrain`` planes of 0 / 5 / 10 deg, mu 0.5, four trial seeds whose start heading
lays the body across the fall line, so that it sidewinds UP the slope (``a``, ``c``: 0.66-0.86 m
over the 10 s of gait) or DOWN it (``b``, ``d``: 0.84-1.08 m); the still start holds: the centre
of mass creeps < 0.03 mm). Stance at 2 % of the weight, onset and lift-off F1 within 5 % of the
period; ``shipped``: as ``analyze`` reads these logs (terrain ``slope``: no kind of ground, the
force alone), ``rigid``: the same logs decoded as rigid ground (the rigid fusion); each without
-> with the play fit at 5 mm, level plane::

    member     decoding  state F1   onset F1   lift-off F1  duty err   first lift-off ms
    slope0_a   shipped   0.909 0.943  0.52 0.72  0.48 0.74    0.082 0.039   +30  +30
    slope5_a   shipped   0.908 0.924  0.58 0.68  0.36 0.51    0.046 0.016   +20  +20
    slope10_a  shipped   0.894 0.904  0.60 0.57  0.39 0.44    0.058 0.049   +40  +40
    slope0_b   shipped   0.927 0.946  0.46 0.69  0.60 0.74    0.049 0.020   +20  +20
    slope5_b   shipped   0.905 0.935  0.54 0.68  0.43 0.66    0.058 0.021   +20  +20
    slope10_b  shipped   0.888 0.898  0.43 0.41  0.50 0.55    0.030 0.022   +20  +20
    slope0_c   shipped   0.918 0.942  0.48 0.65  0.61 0.75    0.048 0.025   +20  +20
    slope5_c   shipped   0.923 0.930  0.65 0.67  0.55 0.52    0.033 0.015   +20  +20
    slope10_c  shipped   0.899 0.905  0.69 0.66  0.32 0.39    0.068 0.032   +30  +30
    slope0_d   shipped   0.919 0.946  0.56 0.72  0.48 0.76    0.065 0.025   +30  +30
    slope5_d   shipped   0.905 0.932  0.47 0.60  0.53 0.67    0.066 0.019   +20  +20
    slope10_d  shipped   0.894 0.906  0.45 0.39  0.47 0.59    0.040 0.022   +20  +20
    slope0_a   rigid     0.941 0.955  0.68 0.78  0.68 0.80    0.018 0.021   +50  +30
    slope5_a   rigid     0.923 0.938  0.56 0.76  0.60 0.59    0.009 0.014   +20  +50
    slope10_a  rigid     0.897 0.905  0.47 0.56  0.56 0.43    0.022 0.004   +40 +110
    slope0_b   rigid     0.944 0.957  0.71 0.81  0.73 0.80    0.012 0.011   +40  +20
    slope5_b   rigid     0.921 0.935  0.58 0.73  0.69 0.75    0.000 0.003   +30  +20
    slope10_b  rigid     0.873 0.912  0.61 0.52  0.51 0.70    0.070 0.023   +20  +20
    slope0_c   rigid     0.940 0.956  0.74 0.81  0.70 0.79    0.004 0.011   +90  +90
    slope5_c   rigid     0.908 0.928  0.51 0.57  0.56 0.67    0.026 0.006   +20  +20
    slope10_c  rigid     0.858 0.904  0.42 0.45  0.49 0.67    0.066 0.018   +70  +30
    slope0_d   rigid     0.943 0.956  0.70 0.85  0.68 0.75    0.018 0.014   +40  +30
    slope5_d   rigid     0.913 0.936  0.55 0.70  0.64 0.73    0.003 0.001   +20  +20
    slope10_d  rigid     0.869 0.905  0.61 0.56  0.51 0.66    0.071 0.028   +20  +20

The level plane does not degrade the detector on a slope as a whole: of the 24 (member,
decoding) pairs, state F1 rises on 24, lift-off F1 on 21, duty error falls on 20; but onset F1,
up on 18, falls on 6, and those are all 6 of the 8 pairs at 10 deg (mean at 10 deg shipped .542
-> .507, rigid .530 -> .523; at 0 and 5 deg up on all 16), and the first lift-off of
``slope10_a`` decoded as rigid goes +40 -> +110 ms. The plane the trial's loaded links show
(``plane_tilt``) finds the incline's direction (mostly within 1-17 deg of the fall line, the
filter's yaw counted from the start heading; ``slope5_c`` 42 deg off) but not its size: 6.6-8.9
deg on the 10 deg slopes, 1.4-4.5 on the 5 deg ones, and 0.7-1.8 deg on these level ones and
0.8-3.3 deg on the family's (``contact_slopes.py --family``), there falling across the body
(72-126 deg from its start axis); on the slopes that bias takes from the tilt where the robot
climbs and adds where it descends: it leans with the travel. With the TRUE link angles and head
attitude (a scratch diagnosis on ``slope0_a``, ``slope10_a``, ``slope10_b``, ``rigid_nominal``)
the tilt is 0.0-0.1 deg on level ground and 9.8 / 11.5 on the 10 deg slopes, with the true angles
and the filter's attitude 0.2-0.4 / 9.7 / 9.4: the bias is the torque-sign model's play angles.
``joint`` (the tilt fitted with the offsets) moves it by up to 2.0 deg (5.9-10.1 deg on the
10 deg slopes, 0.7-3.7 on level). Against the level plane both tilted planes do worse on the
slopes: ``trial`` state F1 up on 8 of the 24 pairs and down on 16, duty error down on 7 and up on
16, onset F1 up on 9, down on 11 (at 10 deg: up on 2, down on 6; mean state F1 at 10 deg decoded
as rigid .907 -> .877, duty error .018 -> .057); ``joint`` alike (state 9 / 15, duty 7 / 17,
onset 10 / 11). The detector's CPU real-time factor on these 12 s trials: shipped 54-68x, with
the play fit 20-28x (``trial``, ``joint`` 16-27x).

Held out on the family (``contact_accuracy.py --leave-out --play-fit --shipped-play-fit 0.005
--play-fit-plane trial`` against the same without ``--play-fit-plane``, main a24a78b)::

    member               state F1     onset F1    lift-off F1  duty error    first lift-off ms
    rigid_nominal        0.943 0.950  0.65 0.66  0.76 0.82  0.042 0.031    +20  +20
    rigid_soft_light     0.934 0.939  0.63 0.67  0.69 0.70  0.065 0.060    -20  -20
    rigid_stiff_round    0.876 0.875  0.59 0.63  0.44 0.50  0.085 0.089    -50  -50
    rigid_heavy_play_g2  0.929 0.927  0.70 0.70  0.70 0.70  0.017 0.029    -30  -30
    rigid_g2_mu08        0.927 0.928  0.73 0.71  0.85 0.85  0.037 0.037    -40  -50
    ripples              0.911 0.911  0.64 0.67  0.65 0.67  0.058 0.066   +110 +170
    sand_nominal         0.957 0.960  0.71 0.77  0.72 0.78  0.005 0.007    +20  -30
    sand_soft_round      0.894 0.858  0.23 0.10  0.35 0.26  0.144 0.199     +0  -20
    sand_firm_light      0.958 0.956  0.86 0.89  0.69 0.67  0.031 0.036    +70  +80
    sand_g2_play         0.961 0.963  0.77 0.82  0.76 0.78  0.003 0.001    +10  +50
    sand_heavy           0.956 0.959  0.79 0.84  0.74 0.78  0.035 0.034    -30  -30

Targets met (level -> trial): state F1 at 1 / 2 / 5 % 11 / 11 / 11 -> 10 / 11 / 11, onset 1 -> 3,
duty 7 -> 7, first lift-off 10 -> 10, beats the baseline 8 -> 7; mean held-out hold objective
rigid 2.114 -> 2.137, sand 2.155 -> 2.124 (``rigid_stiff_round`` has no play: its change is its
fold's other constants). The shipped detector with the fit at 5 mm: onset 5 -> 4, beats the
baseline 7 -> 8, the rest equal; hold objective rigid 1.994 -> 1.998, sand 2.170 -> 2.170.
With ``--play-fit-plane joint`` (the same run otherwise): held out state F1 at 1 % 11 -> 10
(``sand_soft_round`` .894 -> .859 at 2 %, onset .23 -> .10, duty .144 -> .198), onset 1 -> 2,
beats the baseline 8 -> 7, the rest equal; onset F1 up on 4 members (by up to 0.04), down on 4
(``sand_soft_round`` by 0.13, the others by up to 0.03); hold objective rigid 2.114 -> 2.121,
sand 2.155 -> 2.086. The shipped detector with it: onset 5 -> 5, beats the baseline 7 -> 8
(``ripples`` duty .102 -> .068), hold objective rigid 1.994 -> 2.026, sand 2.170 -> 2.191.
Neither tilted plane is level-equivalent on level ground (it finds the 1-4 deg bias above) nor
better held out; the level plane stays the default. The design was not iterated on these held-out
figures (``trial`` and ``joint`` were both written before the family runs; ``joint`` after the
slope runs had shown ``trial``'s bias).
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

from cobra_twin.errors import ContactError
from cobra_twin.estimation.contacts.dynamics import ChainModel, ChainState
from cobra_twin.estimation.contacts.inputs import TAKE_UP_NM, condition_motion
from cobra_twin.estimation.contacts.isolate import IsolationConfig, shell_points
from cobra_twin.estimation.contacts.residual import MotionInput, prepare

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]

#: the torque-sign model's uncertainty never below this share of half the play: far past the
#: take-up the side is sure, but the model's take-up and the servo's friction are not exact
PRIOR_FLOOR_FRACTION = 0.05
#: Gauss-Newton steps from the torque-sign angles (one and three left the RMS error against the
#: true angles within 0.03 deg of each other on ``rigid_nominal``, a scratch diagnosis)
ITERATIONS = 2
#: the ground's height is free: its prior (1 / m^2) only keeps a sample without loaded links solvable
_HEIGHT_PRIOR_PER_M2 = 1e-9
#: the constraint's planes: ``level`` in the head attitude's world frame; ``trial``, tilted as
#: the trial's loaded links show on the prior's angles (:func:`plane_tilt`); ``joint``, that tilt
#: then fitted with the play offsets, one tilt for the trial (:func:`_joint_step`)
PLANES = ("level", "trial", "joint")
#: a sample gives the trial's tilt only with at least this many loaded links (three make a plane)
TILT_MIN_LOADED = 3
#: loaded links further than this many robust SDs (1.4826 MAD) off the first tilt's plane are
#: left out of the second (a link wrongly taken as loaded)
TILT_OUTLIER_SD = 3.0
#: a sample tells how well the loaded links lie on one plane only with at least this many (a
#: level plane of free height is fitted: two links over-determine it by one)
MISFIT_MIN_LOADED = 3
#: the statistics of :meth:`PlaneMisfit.statistic` (diagnostics; the guard reads ``play_fit_guard.still_misfit``)
GUARDS = ("after", "ratio")


@dataclass(frozen=True)
class PlayFit:
    """Link angles behind the gear play fitted to the contact constraint (see module doc).

    Attributes
    ----------
    q_link_rad : (N, J) link angles, rad, each within half the play of its shaft.
    offset_rad : (N, J) ``q_link_rad`` less the torque-sign model's link angles, rad.
    n_loaded : (N,) links taken as loaded at each sample.
    gap_sigma_m : the loaded links' scatter about the plane the fit allowed, m.
    iterations : Gauss-Newton steps taken.
    tilt : (2,) the plane's slopes ``(dz/dx, dz/dy)`` in the head attitude's world frame
        (zeros: the level plane).
    misfit : the loaded links' misfit to the plane before and after the fit (:func:`plane_misfit`).
    still_misfit_m : the guard's statistic, m (``play_fit_guard.still_misfit``; NaN: not read).
    """

    q_link_rad: FloatArray
    offset_rad: FloatArray
    n_loaded: NDArray[np.int64]
    gap_sigma_m: float
    iterations: int
    tilt: FloatArray = field(default_factory=lambda: np.zeros(2))
    misfit: PlaneMisfit | None = None
    still_misfit_m: float = float("nan")


class PlaneMisfit(NamedTuple):
    """How well the loaded links lie on the constraint's plane over a trial (:func:`plane_misfit`):
    the robust RMS (1.4826 MAD, m) of the loaded link-samples' heights about each sample's plane
    height, on the prior's angles (``before_m``) and on the fitted ones (``after_m``, the last
    Gauss-Newton step taken as linear), over the samples with at least :data:`MISFIT_MIN_LOADED`
    loaded links (``n_samples`` link-samples of them, after the fit; NaN where none)."""

    before_m: float
    after_m: float
    n_samples: int

    def statistic(self, kind: str, gap_sigma_m: float) -> float:
        """The guard's statistic: ``after`` the fit's misfit in units of ``gap_sigma_m``, or
        ``ratio`` of the misfit after the fit to before it."""
        if kind not in GUARDS:
            raise ContactError(f"play fit guard {kind!r}; use one of {', '.join(GUARDS)}")
        return self.after_m / gap_sigma_m if kind == "after" else self.after_m / max(self.before_m, 1e-12)


def prior_sigma(tau_nm: FloatArray, play_rad: float, take_up_nm: float = TAKE_UP_NM) -> FloatArray:
    """How unsure (N, J) rad the torque-sign model is of each link's place in the play:
    ``(b / 2) sqrt(1 - tanh^2(tau / take_up))``, at least :data:`PRIOR_FLOOR_FRACTION` of ``b / 2``."""
    half = 0.5 * play_rad
    out: FloatArray = half * (np.sqrt(1.0 - np.tanh(tau_nm / take_up_nm) ** 2) + PRIOR_FLOOR_FRACTION)
    return out


def lowest_points(model: ChainModel, st: ChainState, isolation: IsolationConfig) -> FloatArray:
    """Each link's lowest candidate shell point (n, L, 3), world axes, head origin at 0."""
    pts = shell_points(model, st, isolation)  # (n, L, P, 3)
    low: FloatArray = np.take_along_axis(pts, pts[..., 2].argmin(axis=2)[:, :, None, None], axis=2)[:, :, 0]
    return low


def height_jacobian(model: ChainModel, st: ChainState, points: FloatArray) -> FloatArray:
    """``dz_l / dq_k`` (n, L, J) m/rad: the height change of the world points ``points`` (n, L, 3),
    each fixed to its link ``l``, per radian of joint ``k`` (which moves the links after it):
    the z component of ``z_k x (x_l - p_k)``."""
    z = st.z_world_joint[:, 1:]  # (n, J, 3) joint axes
    p = st.p_world_link[:, 1:]  # (n, J, 3) joint origins
    r = points[:, None, :, :] - p[:, :, None, :]  # (n, J, L, 3)
    dz = z[:, :, None, 0] * r[..., 1] - z[:, :, None, 1] * r[..., 0]  # (n, J, L)
    moved = np.arange(model.n_links)[None, :] >= np.arange(1, model.n_links)[:, None]  # (J, L)
    out: FloatArray = np.transpose(dz * moved[None], (0, 2, 1))
    return out


def up_jacobian(model: ChainModel, st: ChainState, points: FloatArray, tilt: FloatArray) -> FloatArray:
    """``dh_l / dq_k`` (n, L, J) m/rad of the height ``h = z - t_x x - t_y y`` above the plane of
    slopes ``tilt`` (2,) of the world points ``points`` (n, L, 3), each fixed to its link
    (:func:`height_jacobian` for the level plane): ``u . (z_k x (x_l - p_k))``, ``u = (-t_x, -t_y, 1)``."""
    u = np.array([-tilt[0], -tilt[1], 1.0])
    z = st.z_world_joint[:, 1:, None, :]  # (n, J, 1, 3) joint axes
    r = points[:, None, :, :] - st.p_world_link[:, 1:, None, :]  # (n, J, L, 3)
    dh = np.einsum("njlc,c->njl", np.cross(z, r), u)
    moved = np.arange(model.n_links)[None, :] >= np.arange(1, model.n_links)[:, None]  # (J, L)
    out: FloatArray = np.transpose(dh * moved[None], (0, 2, 1))
    return out


def plane_tilt(points: FloatArray, loaded: BoolArray) -> FloatArray:
    """The slopes (2,) ``(dz/dx, dz/dy)`` of one plane under the loaded links' points over a
    whole trial, each sample's height free: least squares pooled over the samples with at
    least :data:`TILT_MIN_LOADED` loaded links (each sample's points about their mean), then
    once more without the points :data:`TILT_OUTLIER_SD` robust SDs off the first plane.

    Parameters
    ----------
    points : (N, L, 3) each link's lowest shell point, world axes (the head attitude's).
    loaded : (N, L) links taken as carrying load.
    """
    use = loaded & (loaded.sum(axis=1) >= TILT_MIN_LOADED)[:, None]
    tilt = np.zeros(2)
    for _ in range(2):
        w = use.astype(float)
        mean = np.einsum("nl,nlc->nc", w, points) / np.maximum(w.sum(axis=1), 1.0)[:, None]
        d = (points - mean[:, None, :]) * w[..., None]  # (N, L, 3), zero where unused
        S = np.einsum("nli,nlj->ij", d[..., :2], d[..., :2])
        if not use.any() or np.linalg.cond(S) > 1e8:  # no sample, or all in a line: stay level
            return np.zeros(2)
        tilt = np.linalg.solve(S, np.einsum("nli,nl->i", d[..., :2], d[..., 2]))
        e = np.abs(d[..., 2] - d[..., :2] @ tilt)
        mad = 1.4826 * float(np.median(e[use]))
        use = use & (e <= TILT_OUTLIER_SD * max(mad, 1e-6))
    return tilt


def _step(points: FloatArray, jac: FloatArray, loaded: BoolArray, offset: FloatArray, sigma: FloatArray,
          gap_sigma_m: float) -> FloatArray:
    """One Gauss-Newton increment (n, J) rad of the play offsets: the normal equations of the
    loaded links' heights about a level plane of free height and the prior on the offsets
    (current ``offset`` (n, J), uncertainty ``sigma`` (n, J)), solved per sample."""
    n, L, J = jac.shape
    A = np.concatenate([jac, -np.ones((n, L, 1))], axis=2)  # (n, L, J + 1): offsets, then the height
    w = loaded / gap_sigma_m**2
    H = np.einsum("nl,nli,nlj->nij", w, A, A)
    g = np.einsum("nl,nli,nl->ni", w, A, points[..., 2])
    prior = np.concatenate([1.0 / sigma**2, np.full((n, 1), _HEIGHT_PRIOR_PER_M2)], axis=1)
    H[:, np.arange(J + 1), np.arange(J + 1)] += prior
    g[:, :J] += offset / sigma**2
    step: FloatArray = np.linalg.solve(H, -g[..., None])[:, :J, 0]
    return step


def _heights(model: ChainModel, st: ChainState, isolation: IsolationConfig,
             tilt: FloatArray | None) -> tuple[FloatArray, FloatArray]:
    """Each link's lowest point (n, L, 3), its height in ``[..., 2]`` taken above the plane of
    slopes ``tilt`` (None: level), and that height's derivative (n, L, J) per joint angle."""
    points = lowest_points(model, st, isolation)
    if tilt is None:
        return points, height_jacobian(model, st, points)
    jac = up_jacobian(model, st, points, tilt)
    points = points.copy()
    points[..., 2] -= points[..., :2] @ tilt
    return points, jac


def _joint_step(points: FloatArray, jac: FloatArray, loaded: BoolArray, offset: FloatArray, sigma: FloatArray,
                gap_sigma_m: float) -> tuple[FloatArray, FloatArray]:
    """:func:`_step` with the plane's slopes (2,) one more unknown shared by every sample: the
    increments (N, J) rad of the offsets and (2,) of the slopes, each sample's offsets and
    height eliminated (their Schur complement) before the slopes are solved. ``points`` (N, L, 3):
    heights above the current plane in ``[..., 2]``, world x, y in ``[..., :2]``."""
    n, L, J = jac.shape
    A = np.concatenate([jac, -np.ones((n, L, 1))], axis=2)  # (n, L, J + 1)
    E = -points[..., :2]  # (n, L, 2): a height's change per unit slope
    w = loaded / gap_sigma_m**2
    H = np.einsum("nl,nli,nlj->nij", w, A, A)
    H[:, np.arange(J + 1), np.arange(J + 1)] += np.concatenate(
        [1.0 / sigma**2, np.full((n, 1), _HEIGHT_PRIOR_PER_M2)], axis=1)
    g = np.einsum("nl,nli,nl->ni", w, A, points[..., 2])
    g[:, :J] += offset / sigma**2
    B = np.einsum("nl,nli,nlk->nik", w, A, E)  # (n, J + 1, 2)
    Hi_B = np.linalg.solve(H, B)
    Hi_g = np.linalg.solve(H, g[..., None])[..., 0]
    S = np.einsum("nl,nlk,nlm->km", w, E, E) - np.einsum("nik,nim->km", B, Hi_B)
    rhs = np.einsum("nlk,nl->k", E, w * points[..., 2]) - np.einsum("nik,ni->k", B, Hi_g)
    dt = np.linalg.solve(S + 1e-9 * np.eye(2), -rhs)
    step: FloatArray = (-Hi_g - Hi_B @ dt)[:, :J]
    return step, dt


def fit_play(model: ChainModel, corrected: MotionInput, shaft_rad: FloatArray, loaded: BoolArray, play_rad: float,
             isolation: IsolationConfig, cutoff_hz: float | None, gap_sigma_m: float,
             iterations: int = ITERATIONS, known: FloatArray | None = None, plane: str = "level") -> PlayFit:
    """The link angles of the contact constraint (see module doc).

    Parameters
    ----------
    corrected : the motion with the torque-sign model's link angles (the prior), (N, J) rad.
    shaft_rad : (N, J) the shaft (encoder) angles, rad: the play's centre.
    loaded : (N, L) links taken as carrying load at each sample (a first force fit's).
    play_rad : the whole play ``b``, rad (the robot description's).
    cutoff_hz : the detector's conditioning low-pass, under which the heights are read.
    gap_sigma_m : the loaded links' scatter about the plane, m.
    known : (N,) the share, 0-1, of each sample's prior angles known outright (the still
        start's play operator, exact while the shafts drive the links from lying straight:
        ``still.hand_over_share``): there the prior's uncertainty falls to its floor in that
        share (None: nowhere).
    plane : ``level`` (the plane level in the head attitude's world frame), ``trial`` (tilted
        by :func:`plane_tilt` of the loaded links' points on the prior's angles, the same for
        the whole trial) or ``joint`` (that tilt the start of one fitted with the offsets).
    """
    n, J = corrected.q_rad.shape
    if shaft_rad.shape != (n, J) or loaded.shape != (n, model.n_links):
        raise ContactError(f"shaft angles {shaft_rad.shape} and loaded links {loaded.shape}; expected "
                           f"{(n, J)} and {(n, model.n_links)}")
    if plane not in PLANES:
        raise ContactError(f"play fit plane {plane!r}; use one of {', '.join(PLANES)}")
    if not (play_rad > 0 and gap_sigma_m > 0 and iterations >= 1):
        raise ContactError(f"play {play_rad} rad, gap sigma {gap_sigma_m} m, {iterations} steps; all must be "
                           "positive (no play: nothing to fit)")
    sigma = prior_sigma(corrected.tau_nm, play_rad)
    if known is not None:
        share = np.clip(np.asarray(known, float), 0.0, 1.0)[:, None]
        sigma = (1.0 - share) * sigma + share * (PRIOR_FLOOR_FRACTION * 0.5 * play_rad)
    lo, hi = shaft_rad - 0.5 * play_rad, shaft_rad + 0.5 * play_rad
    q = corrected.q_rad
    before: list[FloatArray] = []  # the loaded links' residuals about their plane: prior angles
    after: list[FloatArray] = []  # ... and fitted (the last step linear)
    prep = prepare(model, condition_motion(corrected, cutoff_hz))  # the first step's, on the prior's angles
    tilt = None if plane == "level" else plane_tilt(
        np.concatenate([lowest_points(model, prep.state_rows(rows), isolation) for rows in prep.blocks()]), loaded)
    for k in range(iterations):
        if k:
            prep = prepare(model, condition_motion(replace(corrected, q_rad=q), cutoff_hz))
        offset, last = q - corrected.q_rad, k == iterations - 1
        if plane == "joint" and tilt is not None:
            parts = [_heights(model, prep.state_rows(rows), isolation, tilt) for rows in prep.blocks()]
            points, jac = np.concatenate([a for a, _ in parts]), np.concatenate([b for _, b in parts])
            step, dt = _joint_step(points, jac, loaded, offset, sigma, gap_sigma_m)
            tilt = tilt + dt
            moved = np.clip(q + step, lo, hi) - q
            before += [plane_residuals(points[..., 2], loaded)] if not k else []
            after += [plane_residuals(points[..., 2] + np.einsum("nlj,nj->nl", jac, moved)
                                       - points[..., :2] @ dt, loaded)] if last else []
        else:
            step = np.empty_like(q)
            for rows in prep.blocks():
                points, jac = _heights(model, prep.state_rows(rows), isolation, tilt)
                step[rows] = _step(points, jac, loaded[rows], offset[rows], sigma[rows], gap_sigma_m)
                moved = np.clip(q[rows] + step[rows], lo[rows], hi[rows]) - q[rows]
                before += [plane_residuals(points[..., 2], loaded[rows])] if not k else []
                after += [plane_residuals(points[..., 2] + np.einsum("nlj,nj->nl", jac, moved),
                                           loaded[rows])] if last else []
        q = np.clip(q + step, lo, hi)
    return PlayFit(q, q - corrected.q_rad, loaded.sum(axis=1).astype(np.int64), gap_sigma_m, iterations,
                   np.zeros(2) if tilt is None else tilt, plane_misfit(before, after))


def plane_residuals(height_m: FloatArray, loaded: BoolArray) -> FloatArray:
    """The loaded links' heights (n, L) m about each sample's mean over its loaded links (the
    level plane's free height), flat, from the samples with at least :data:`MISFIT_MIN_LOADED`."""
    use = loaded & (loaded.sum(axis=1) >= MISFIT_MIN_LOADED)[:, None]
    w = use.astype(float)
    mean = (w * height_m).sum(axis=1) / np.maximum(w.sum(axis=1), 1.0)
    out: FloatArray = (height_m - mean[:, None])[use]
    return out


def plane_misfit(before: list[FloatArray], after: list[FloatArray]) -> PlaneMisfit:
    """:class:`PlaneMisfit` from the loaded links' residuals about their plane (each a flat
    array, m; :func:`plane_residuals`) before and after the fit, pooled over the trial."""
    def robust_rms(parts: list[FloatArray]) -> float:
        r = np.concatenate(parts) if parts else np.zeros(0)
        return 1.4826 * float(np.median(np.abs(r))) if r.size else float("nan")

    n = int(sum(len(r) for r in after))
    return PlaneMisfit(robust_rms(before), robust_rms(after), n)



def guard_statistic(fit: PlayFit) -> float | None:
    """How far a fit's loaded links still lie off one level plane after it, in units of its gap
    scatter (:meth:`PlaneMisfit.statistic` ``after``; None: no misfit): a diagnostic beside the
    guard's own statistic (``play_fit_guard.still_misfit``)."""
    return None if fit.misfit is None else fit.misfit.statistic("after", fit.gap_sigma_m)
