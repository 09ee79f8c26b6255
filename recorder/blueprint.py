"""The default Rerun blueprint stored in every ``session.rrd``: what a reviewer sees on opening it.

Left: the whole skin as a body map (heat map per taxel) over the per-part activation. Middle: the
feature space (contacts over the class Gaussians), the posterior series and the posterior bar chart.
Right: the robot's face and the log (decisions, trial marks, notes, warnings). Raw port vectors of
each part are in tabs behind the body map.
"""

from __future__ import annotations

from typing import Any

import rerun.blueprint as rrb
import rerun.blueprint.encodings as rrbe

from perception.constants import TOUCH_CLASSES, UPPER_BODY_PARTS

from . import style

_TIMELINES = ("session_time", "frame", "wall_time", "trial", "contact")


def posterior_now_bounds() -> rrb.VisualBounds2D:
    """The frame of the "posterior now" bars (``rerun_scene.posterior_bars``): bars at x = 0..K-1,
    their labels under them, the threshold's label to their right."""
    k = len(TOUCH_CLASSES)
    return rrb.VisualBounds2D(x_range=[-0.6, k + 0.9], y_range=[-1.06, 0.16])


def history_ranges() -> list[rrb.VisibleTimeRange]:
    """Everything up to the time cursor, on every timeline (contacts accumulate in the feature space)."""
    return [
        rrb.VisibleTimeRange(tl, start=rrb.TimeRangeBoundary.infinite(), end=rrb.TimeRangeBoundary.cursor_relative())
        for tl in _TIMELINES
    ]


#: Top of the activation plot's y axis: activation is 0..1; the room above holds the legend.
ACTIVATION_AXIS_TOP = 2.1


def text_log_columns() -> rrb.TextLogColumns:
    """Level and text only: no entity-path column, the room goes to the text."""
    return rrb.TextLogColumns(
        text_log_columns=[
            rrbe.TextLogColumn(rrbe.TextLogColumnKind.LogLevel),
            rrbe.TextLogColumn(rrbe.TextLogColumnKind.Body),
        ]
    )


def perception_column(model: Any = None, row_shares: tuple[float, ...] = (3, 2, 1.4)) -> rrb.Vertical:
    """The session view's middle column, also the audit's: the feature space (every contact up to
    the cursor over the class Gaussians, framed by ``model``), the posterior series and the
    posterior bar chart."""
    pmax, dmax, scale = style.feature_extent(model)
    feature_bounds = rrb.VisualBounds2D(
        x_range=[-0.22 * pmax * scale, 1.08 * pmax * scale], y_range=[-1.1 * dmax, 0.16 * dmax]
    )
    return rrb.Vertical(
        rrb.Spatial2DView(
            name="Feature space: contacts over the class Gaussians",
            origin="/perception/feature_space",
            time_ranges=history_ranges(),
            visual_bounds=feature_bounds,
        ),
        # no legend over the curves: the colours are the labelled bars' of "Posterior now" below
        rrb.TimeSeriesView(
            name="Posterior per class (\u25bc trial start, grey: threshold)",
            origin="/perception/posterior",
            axis_y=rrb.ScalarAxis(range=(0.0, 1.05)),
            plot_legend=rrb.PlotLegend(visible=False),
        ),
        rrb.Spatial2DView(
            name="Posterior now (per class, with the threshold)",
            origin="/perception/posterior_now",
            visual_bounds=posterior_now_bounds(),
        ),
        row_shares=list(row_shares),
    )


def default_blueprint(parts: tuple[str, ...] = UPPER_BODY_PARTS, model: Any = None) -> rrb.Blueprint:
    """The reviewer layout for a session recording the skin ``parts`` (``model`` sizes the feature space)."""
    (x0, x1), (y0, y1) = style.body_map_bounds(parts)
    skin = rrb.Spatial2DView(
        name="Skin (taxel heat map, contacts)",
        origin="/skin",
        contents=["+ /skin/**"] + [f"- /skin/{p}/raw" for p in parts],
        visual_bounds=rrb.VisualBounds2D(x_range=[x0, x1], y_range=[y0, y1]),
    )
    raw_tabs = [rrb.TensorView(name=f"raw {p}", origin=f"/skin/{p}/raw") for p in parts]
    left = rrb.Vertical(
        rrb.Tabs(skin, *raw_tabs, active_tab=0),
        # tall enough at 1600x900 for the legend to list all seven parts; the y axis goes past 1 so the
        # legend (top left) sits above the data, not over a touch's peak
        rrb.TimeSeriesView(
            name="Activation (peak taxel, 0..1)",
            origin="/skin",
            contents=[f"+ /skin/{p}/activation" for p in parts],
            axis_y=rrb.ScalarAxis(range=(0.0, ACTIVATION_AXIS_TOP)),
            plot_legend=rrb.Corner2D.LeftTop,
        ),
        row_shares=[2.0, 1.5],
    )
    middle = perception_column(model)
    right = rrb.Vertical(
        rrb.Spatial2DView(name="Robot face", origin="/environment/face"),
        rrb.TextLogView(
            name="Log: decisions, live labels, trials, notes, warnings",
            origin="/",
            contents=["+ /action/**", "+ /protocol/**", "+ /annotations/**"]
            + [f"+ /skin/{p}/bad_frames" for p in parts],
            columns=text_log_columns(),
        ),
        row_shares=[1, 2],
    )
    return rrb.Blueprint(
        rrb.Horizontal(left, middle, right, column_shares=[2.2, 1.6, 1.3]),
        rrb.TimePanel(timeline="session_time", state="collapsed", play_state="following"),
        collapse_panels=True,
    )
