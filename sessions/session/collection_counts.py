"""What a data-collection session's trials hold, counted per instructed class: the counts the
session's own summary prints and ``export`` reports in full (``sessions.analysis.collection``)."""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from typing import Any

from perception.constants import TOUCH_CLASSES


def trial_contacts(record: dict) -> list[dict]:
    """A journal trial's contacts (anything that is not a contact object skipped)."""
    return [c for c in (record.get("contacts") or []) if isinstance(c, dict)]


def ordered_classes(labels: Iterable[str]) -> list[str]:
    """The distinct ``labels``, the model's classes first in their order, then the others by name."""
    order = {c: i for i, c in enumerate(TOUCH_CLASSES)}
    return sorted(set(labels), key=lambda c: (order.get(c, len(order)), c))


def touch_counts(records: Sequence[dict]) -> dict[str, Any]:
    """Touches (trials), touches without a contact, windows cut at the time cap, contacts."""
    per_touch = [len(trial_contacts(r)) for r in records]
    return {
        "touches": len(records),
        "without_contact": sum(n == 0 for n in per_touch),
        "time_cap": sum(bool(r.get("forced")) for r in records),
        "contacts": sum(per_touch),
    }


def summarise_collection(trials: list[dict[str, Any]]) -> dict[str, Any]:
    """Per instructed class of a collection session: ``touch_counts`` of its trials."""
    return {
        "collected": {
            c: touch_counts([r for r in trials if str(r["instructed"]) == c])
            for c in ordered_classes(str(r["instructed"]) for r in trials)
        }
    }
