"""What a session folder's records say about each other: per-segment MCAP reports, the recovery of a
crashed session and the reconciliation of session.json, trials.jsonl and the MCAP trial ends
(built by ``SessionReader.recovery`` and ``SessionReader.reconcile``)."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any


@dataclass
class SegmentReport:
    """What one MCAP segment holds.

    Attributes:
        index: segment number (0 = first run, n = n-th resume).
        mcap: path of the MCAP file; ``rrd``: path of the .rrd (None when missing).
        complete: True when the file has its summary and footer (closed normally).
        messages: messages read (the summary's count for a complete file).
        topics: messages per topic.
        trials: TrialEnd messages in the segment.
        t_first, t_last: first and last message time, s (None when empty).
        error: why reading stopped early (truncated file), else "".
        bytes: file size; ``rrd_bytes``: .rrd size.
    """

    index: int
    mcap: Path
    rrd: Path | None
    complete: bool
    messages: int = 0
    topics: dict[str, int] = field(default_factory=dict)
    trials: int = 0
    t_first: float | None = None
    t_last: float | None = None
    error: str = ""
    bytes: int = 0
    rrd_bytes: int = 0


@dataclass
class RecoveryReport:
    """Recovery of a session folder: per-segment MCAP reports plus the journal.

    Attributes:
        status: the session's status (``interrupted`` when its writer died).
        segments: one ``SegmentReport`` per MCAP segment.
        journal_trials: complete lines in ``trials.jsonl``; ``journal_bad_lines``: lines cut by a crash.
        missing_in_mcap: journal trials whose TrialEnd is not in any MCAP segment (should be empty).
    """

    status: str
    segments: list[SegmentReport]
    journal_trials: int
    journal_bad_lines: int
    missing_in_mcap: list[int]

    @property
    def interrupted(self) -> bool:
        return self.status == "interrupted" or any(not s.complete for s in self.segments)

    @property
    def messages(self) -> int:
        return sum(s.messages for s in self.segments)

    def summary(self) -> str:
        """One line saying what was found and recovered."""
        segs = []
        for s in self.segments:
            state = "complete" if s.complete else f"truncated ({s.error or 'no summary'})"
            upto = f" up to t={s.t_last:.2f} s" if s.t_last is not None else ""
            segs.append(f"{s.mcap.name}: {state}, {s.messages} messages, {s.trials} trials{upto}")
        text = f"session {self.status}: {self.journal_trials} trials in the journal"
        if self.journal_bad_lines:
            text += f" ({self.journal_bad_lines} cut line(s) ignored)"
        text += "; " + "; ".join(segs) if segs else "; no MCAP segment"
        if self.missing_in_mcap:
            text += f"; trials {self.missing_in_mcap} are in the journal but not in the MCAP"
        return text


@dataclass
class Reconciliation:
    """The three records of a session folder checked against each other.

    ``session.json`` counts the completed trials (``trials_completed``, rewritten at open and
    close), ``trials.jsonl`` has one line per completed trial and every MCAP segment holds a
    ``TrialEnd`` per completed trial. Trials the journal lacks are recovered from the MCAP; what
    neither holds is unrecoverable.

    Attributes:
        trials: journal records plus the recovered ones (``recovered_from = "mcap"``), in
            (segment, trial) order: the trials export, audit, replay and resume work on.
        recorded_trials: ``trials_completed`` in session.json (None when absent; a lower bound
            for an interrupted session, whose session.json was last written at open).
        journal_trials, journal_bad_lines: parsed and unparseable journal lines.
        mcap_trials: distinct trials with a ``TrialEnd`` in the MCAP segments.
        recovered: trial numbers recovered from the MCAP.
        missing_in_mcap: journal trials without a ``TrialEnd`` in the MCAP.
        unrecoverable: how many trials session.json counts that neither the journal nor the MCAP holds;
            ``unrecoverable_trials``: their numbers when the numbering (1..n) shows them.
        missing_files: MCAP segment files session.json lists that are not in the folder (deleted).
    """

    trials: list[dict[str, Any]]
    recorded_trials: int | None
    journal_trials: int
    journal_bad_lines: int
    mcap_trials: int
    recovered: list[int]
    missing_in_mcap: list[int]
    unrecoverable: int
    unrecoverable_trials: list[int]
    missing_files: list[str] = field(default_factory=list)

    @property
    def agree(self) -> bool:
        """True when the three records hold the same trials (nothing recovered, nothing lost)."""
        return not (
            self.recovered or self.missing_in_mcap or self.unrecoverable or self.journal_bad_lines or self.missing_files
        )

    @property
    def warnings(self) -> list[str]:
        """One line per disagreement, saying what the exported data holds."""
        out = []
        if self.missing_files:
            out.append(
                f"{', '.join(self.missing_files)} listed in session.json "
                f"{'is' if len(self.missing_files) == 1 else 'are'} missing from the folder"
            )
        if self.journal_bad_lines:
            out.append(f"{self.journal_bad_lines} line(s) of trials.jsonl could not be read")
        if self.recovered:
            out.append(
                f"{len(self.recovered)} trial(s) missing from trials.jsonl recovered from the MCAP: "
                f"{_numbers(self.recovered)}"
            )
        if self.missing_in_mcap:
            out.append(
                f"{len(self.missing_in_mcap)} trial(s) of trials.jsonl have no trial end in the MCAP: "
                f"{_numbers(self.missing_in_mcap)}"
            )
        if self.unrecoverable:
            which = f" ({_numbers(self.unrecoverable_trials)})" if self.unrecoverable_trials else ""
            out.append(
                f"{self.unrecoverable} trial(s) counted in session.json are in neither trials.jsonl nor the "
                f"MCAP{which}: lost"
            )
        return out

    def to_dict(self) -> dict[str, Any]:
        return {
            "agree": self.agree,
            "recorded_trials": self.recorded_trials,
            "journal_trials": self.journal_trials,
            "journal_bad_lines": self.journal_bad_lines,
            "mcap_trials": self.mcap_trials,
            "trials": len(self.trials),
            "recovered_from_mcap": list(self.recovered),
            "missing_in_mcap": list(self.missing_in_mcap),
            "unrecoverable": self.unrecoverable,
            "unrecoverable_trials": list(self.unrecoverable_trials),
            "warnings": self.warnings,
        }


def _numbers(ns: list[int], limit: int = 12) -> str:
    text = ", ".join(str(n) for n in ns[:limit])
    return f"trials {text}" + (f", ... ({len(ns)} in all)" if len(ns) > limit else "")
