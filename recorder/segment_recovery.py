"""On resume: what the earlier segments of a session hold, read before the new segment's files
exist, and the trials their journal lost restored from their MCAP (``reader.SessionReader.reconcile``)."""

from __future__ import annotations

import collections
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any


@dataclass
class EarlierSegments:
    """The earlier segments of a resumed session.

    Attributes:
        summary: one line on what they hold (the recovery report), or why they could not be read.
        recovered: trial records whose end reached the MCAP but not the journal (killed, or the
            disk filled up, between the two): the journal gets them back when the new segment opens.
        trials: the trials they hold (None when unreadable): session.json of a killed segment
            still has the count of its start.
        segment_trials: the trials per segment index.
    """

    summary: str = ""
    recovered: list[dict[str, Any]] = field(default_factory=list)
    trials: int | None = None
    segment_trials: collections.Counter = field(default_factory=collections.Counter)

    def count_in(self, doc: dict[str, Any]) -> str:
        """The trial counts of session.json ``doc`` (its earlier segments') raised to what they
        hold; the summary to record, with the restored trials named."""
        if self.trials is not None:
            doc["trials_completed"] = max(int(doc.get("trials_completed") or 0), self.trials)
            for seg in doc["segments"][:-1]:  # a killed segment still says the count of its start
                if isinstance(seg, dict) and isinstance(seg.get("index"), int):
                    seg["trials"] = max(int(seg.get("trials") or 0), self.segment_trials.get(seg["index"], 0))
        summary = self.summary
        if self.recovered:
            summary += (
                f"; {len(self.recovered)} trial(s) missing from trials.jsonl restored from the MCAP: "
                f"{', '.join(str(r['trial']) for r in self.recovered)}"
            )
        return summary


def read_earlier_segments(folder: Path, previous_status: str) -> EarlierSegments:
    """What the segments already in ``folder`` hold; ``previous_status`` the session's status as
    it was left (the caller holds the writer lock, so the reader alone would say "running")."""
    from .reader import SessionReader  # reading pays for itself only on resume

    earlier = EarlierSegments()
    try:
        reader = SessionReader(folder)
        report = reader.recovery
        report.status = previous_status
        reconciled = reader.reconcile()
        earlier.recovered = [r for r in reconciled.trials if r.get("recovered_from")]
        earlier.trials = len(reconciled.trials)
        earlier.segment_trials = collections.Counter(int(r.get("segment", 0)) for r in reconciled.trials)
        earlier.summary = report.summary()
    except Exception as e:  # the earlier segments are unreadable: say so and record on
        earlier.summary = f"earlier segments could not be read: {e}"
    return earlier
