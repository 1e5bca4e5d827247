"""The recording's layout: hardware and twin 3-D views side by side, the image, and the plots.

Top row: the hardware robot (``/hw``), the twin (``/sim``), the left stereo image. Bottom:
one tab per signal (joint angle, torque, torque residual, contact state), each plotting
hardware and twin together. The blueprint is saved inside the ``.rrd`` as its default
blueprint (a store of kind ``blueprint`` beside the recording).
"""

from __future__ import annotations

from collections.abc import Sequence

import rerun.blueprint as rrb

HW, SIM = "/hw", "/sim"
IMAGE = "/hw/camera/left"
VERDICT = "/verdict"  # the analysis's verdict on the headline figures, as text
# signal entity folder -> tab title; each holds one Scalars entity per joint (or link)
SIGNALS = {"q_deg": "joint angle (deg)", "tau_nm": "joint torque (N m)",
           "tau_residual_nm": "torque residual, hardware - twin (N m)", "contact": "contact state (1 = touching)"}


def signal_path(side: str, signal: str, name: str) -> str:
    """Entity path of one joint's (or link's) series, e.g. ``/hw/q_deg/joint_03``."""
    return f"{side}/{signal}/{name}"


def _plot(signal: str, sides: Sequence[str]) -> rrb.TimeSeriesView:
    return rrb.TimeSeriesView(name=SIGNALS[signal], origin="/",
                              contents=[f"+ {side}/{signal}/**" for side in sides])


def trial_blueprint(*, has_twin: bool, has_image: bool, has_residual: bool) -> rrb.Blueprint:
    """The default layout of a trial's recording (see the module docstring)."""
    top: list[rrb.View] = [rrb.Spatial3DView(name="hardware", origin=HW, contents=["+ $origin/**", f"- {IMAGE}"]),
                           rrb.Spatial3DView(name="twin", origin=SIM)]
    if has_image:
        top.append(rrb.Spatial2DView(name="left stereo image", origin=IMAGE))
    sides = (HW, SIM) if has_twin else (HW,)
    tabs = [_plot("q_deg", sides), _plot("tau_nm", sides)]
    if has_residual:
        tabs.append(_plot("tau_residual_nm", (HW,)))
    tabs.append(_plot("contact", sides))
    return rrb.Blueprint(rrb.Vertical(rrb.Horizontal(*top), rrb.Tabs(*tabs), row_shares=[3, 2]))
