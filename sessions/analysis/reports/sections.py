"""Report sections that several features write the same way (export's session and pooled reports,
the adaptation evaluation): the speed-accuracy trade-off."""

from __future__ import annotations

from collections.abc import Sequence

from . import plots
from .writers import Report

SPEED_COLUMNS = [
    "participant",
    "threshold",
    "trials",
    "correct",
    "accuracy",
    "ci_low",
    "ci_high",
    "forced",
    "contacts_mean",
    "seconds_mean",
]


def add_speed_accuracy(
    rep: Report, rows: Sequence[dict], target: Sequence[dict] | None, plots_enabled: bool, series_key: str | None = None
) -> None:
    """The speed-accuracy section of a report (``stats.speed_accuracy_rows``, optional targets)."""
    if not rows:
        return
    rep.heading("Speed-accuracy trade-off")
    rep.para(
        "Accuracy (forced = incorrect, 95 % Wilson CI) against the expected cost of a trial at each belief "
        "threshold: mean contacts and seconds over every instructed trial, forced ones included."
    )
    cols = ([series_key] if series_key else []) + SPEED_COLUMNS
    rep.table("Speed-accuracy per threshold (participant 'all' = pooled)", list(rows), cols)
    if target:
        rep.table("Threshold reaching the target accuracy at the least expected time", list(target))
    if plots_enabled:
        rep.image("Speed-accuracy", plots.speed_accuracy_png(rows, series_key=series_key), "speed_accuracy.png")
