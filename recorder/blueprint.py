"""The default Rerun blueprint stored in every ``session.rrd``: what a reviewer sees on opening it.

Left: the whole skin as a body map (heat map per taxel) over the per-part activation. Middle: the
feature space (contacts over the class Gaussians), the posterior series and the posterior bar chart.
Right: the robot's face and the log (decisions, trial marks, notes, warnings). Raw port vectors of
each part are in tabs behind the body map.
"""
from __future__ import annotations

import rerun.blueprint as rrb

from perception.constants import UPPER_BODY_PARTS

_TIMELINES = ("session_time", "frame", "wall_time", "trial", "contact")


def _history_ranges() -> list[rrb.VisibleTimeRange]:
    """Everything up to the time cursor, on every timeline (contacts accumulate in the feature space)."""
    return [rrb.VisibleTimeRange(tl, start=rrb.TimeRangeBoundary.infinite(),
                                 end=rrb.TimeRangeBoundary.cursor_relative()) for tl in _TIMELINES]


def default_blueprint(parts: tuple[str, ...] = UPPER_BODY_PARTS) -> rrb.Blueprint:
    """The reviewer layout for a session recording the skin ``parts``."""
    skin = rrb.Spatial2DView(name="Skin (taxel heat map)", origin="/skin",
                             contents=["+ /skin/**", "- /skin/*/raw", "- /skin/*/bad_frames",
                                       "- /skin/*/activation"])
    raw_tabs = [rrb.TensorView(name=f"raw {p}", origin=f"/skin/{p}/raw") for p in parts]
    left = rrb.Vertical(
        rrb.Tabs(skin, *raw_tabs, active_tab=0),
        rrb.TimeSeriesView(name="Activation (peak, 0..1)", origin="/skin", contents=["+ /skin/*/activation"],
                           axis_y=rrb.ScalarAxis(range=(0.0, 1.0)), plot_legend=rrb.Corner2D.LeftTop),
        row_shares=[3, 1],
    )
    middle = rrb.Vertical(
        rrb.Spatial2DView(name="Feature space: pressure x duration", origin="/perception/feature_space",
                          time_ranges=_history_ranges()),
        rrb.TimeSeriesView(name="Posterior", origin="/perception/posterior",
                           axis_y=rrb.ScalarAxis(range=(0.0, 1.0)), plot_legend=rrb.Corner2D.LeftTop),
        rrb.BarChartView(name="Posterior now (hard, soft, caress, pinch)", origin="/perception/posterior_bar"),
        row_shares=[3, 2, 1.4],
    )
    right = rrb.Vertical(
        rrb.Spatial2DView(name="Face", origin="/environment/face"),
        rrb.TextLogView(name="Log: decisions, trials, notes", origin="/",
                        contents=["+ /action/**", "+ /protocol/**", "+ /annotations/**", "+ /skin/*/bad_frames"]),
        row_shares=[1, 2],
    )
    return rrb.Blueprint(
        rrb.Horizontal(left, middle, right, column_shares=[2.2, 1.6, 1.2]),
        rrb.TimePanel(timeline="session_time", state="collapsed", play_state="following"),
        collapse_panels=True,
    )
