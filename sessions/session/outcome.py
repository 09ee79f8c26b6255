"""A session's outcome: the completed trials read back, their per-threshold summary, and the printout.

``execute`` (``sessions.session.assembly``) returns an ``Outcome``; ``print_outcome`` prints it (a table, or
JSON) and gives the command's exit code.
"""

from __future__ import annotations

import json
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from perception.constants import PAPER_ROBOT_ACCURACY, SKIN_RATE_HZ, TOUCH_CLASSES
from recorder.folder import SESSION_RRD
from sessions.session.run_stats import RunStats


def accuracy_by_threshold(trials: list[dict[str, Any]], thresholds) -> dict[str, Any]:
    """What ``run`` prints: per planned threshold, accuracy (forced count as not correct), accuracy
    among decided, forced counts and mean contacts (the conventions of the reports'
    ``sessions.analysis.reports.stats.summarise``, which gives every statistic of recorded trials)."""
    acc, acc_decided, forced, counts, contacts = {}, {}, {}, {}, {}
    for th in thresholds:
        rows = [r for r in trials if float(r["threshold"]) == float(th)]
        key = f"{float(th):g}"
        scored = [r for r in rows if r.get("instructed") is not None]
        if rows and not scored:  # an unlabelled recording: nothing to score
            counts[key], forced[key] = len(rows), sum(bool(r.get("forced")) for r in rows)
            acc[key] = acc_decided[key] = None
            contacts[key] = float(np.mean([r["contacts_used"] for r in rows]))
            continue
        rows = scored
        n = len(rows)
        correct = sum(bool(r.get("correct")) for r in rows)
        nf = sum(bool(r.get("forced")) for r in rows)
        counts[key], forced[key] = n, nf
        acc[key] = correct / n if n else None
        acc_decided[key] = correct / (n - nf) if n - nf else None
        contacts[key] = float(np.mean([r["contacts_used"] for r in rows])) if rows else None
    return {
        "trials_per_threshold": counts,
        "accuracy": acc,
        "accuracy_decided": acc_decided,
        "forced": forced,
        "mean_contacts": contacts,
    }


def summarise_free(trials: list[dict[str, Any]], stats: RunStats | None = None) -> dict[str, Any]:
    """What ``run --free`` prints: decisions per touch (the robot's, nothing instructed), windows that
    ended undecided, mean contacts per decision and why the session ended."""
    decided = [r for r in trials if not r.get("forced") and r.get("decided") is not None]
    by_touch = {c: sum(r["decided"] == c for r in decided) for c in TOUCH_CLASSES}
    return {
        "decisions": len(decided),
        "decided": by_touch,
        "undecided_windows": len(trials) - len(decided),
        "mean_contacts": float(np.mean([r["contacts_used"] for r in decided])) if decided else None,
        "end_reason": getattr(stats, "end_reason", None),
    }


@dataclass
class Outcome:
    """What ``run_session`` returns to the command (the session folder holds the record)."""

    session_dir: Path
    session_id: str
    status: str
    stats: RunStats
    trials: list[dict[str, Any]]
    thresholds: tuple[float, ...]
    n_planned: int
    segment: int
    summary: dict[str, Any] = field(default_factory=dict)
    realtime: bool = False
    #: False for an unlabelled recording: nothing to score against, no paper comparison
    scored: bool = True
    #: False for a replayed recording: it cannot continue where it stopped
    resumable: bool = True
    #: the paper's robot figures apply (scored, on iCub skin parts)
    paper: bool = True
    #: a data-collection session (``summary`` is ``summarise_collection``'s: no accuracy)
    collect: bool = False
    #: a free-interaction session (``summary`` is ``summarise_free``'s: decisions, nothing instructed)
    free: bool = False
    #: the source's frame rate, Hz (the real-time lag is measured per frame period)
    rate_hz: float = SKIN_RATE_HZ

    def as_json(self) -> dict[str, Any]:
        s = self.summary
        st = self.stats
        scores = (
            {"protocol": "collect", "collected": s["collected"]}
            if self.collect
            else {"protocol": "free", **s}
            if self.free
            else {
                "accuracy": s["accuracy"],
                "accuracy_decided": s["accuracy_decided"],
                "forced": s["forced"],
                "mean_contacts": s["mean_contacts"],
                "scored": self.scored,
                **({"paper_accuracy": {f"{k:g}": v for k, v in PAPER_ROBOT_ACCURACY.items()}} if self.paper else {}),
            }
        )
        out = {
            "session_dir": str(self.session_dir),
            "session_id": self.session_id,
            "status": self.status,
            "segment": self.segment,
            "trials": len(self.trials),
            "trials_planned": self.n_planned,
            **scores,
            "frames": st.frames,
            "bad_frames": st.bad_frames,
            "stream_gaps": st.gaps,
            "source_s": round(st.source_s, 3),
            "wall_s": round(st.wall_s, 3),
            "files": sorted(p.name for p in self.session_dir.iterdir() if p.is_file() and not p.name.startswith(".")),
        }
        out["speed_x_realtime"] = round(st.source_s / st.wall_s, 3) if st.wall_s and st.source_s else None
        if self.realtime and st.lag_s:
            out["lag"] = st.lag_summary()
        if st.abort_reason:
            out["abort_reason"] = st.abort_reason
        return out


#: Exit codes of an aborted session (its folder is valid and resumable): SIGINT, SIGTERM, other.
EXIT_ABORTED = {2: 130, 15: 143}
EXIT_ABORTED_OTHER = 3


def _size(path: Path) -> str:
    n = path.stat().st_size
    return f"{n / 1e6:.1f} MB" if n >= 1e5 else f"{n / 1e3:.1f} kB"


def print_outcome(outcome: Outcome, as_json: bool = False) -> int:
    """Print the result (a table, or JSON on stdout) and return the command's exit code."""
    st = outcome.stats
    if as_json:
        print(json.dumps(outcome.as_json(), indent=2))
    else:
        from rich.console import Console
        from rich.table import Table

        con = Console(highlight=False, soft_wrap=True)
        speed = f", {st.source_s / st.wall_s:.1f}x real time" if st.wall_s > 0 and st.source_s > 0 else ""
        done = (
            f"{len(outcome.trials)} decision windows"
            if outcome.free
            else f"{len(outcome.trials)} of {outcome.n_planned} trials"
        )
        con.print(
            f"session {outcome.session_id}: {outcome.status}, {done}; this run {st.trials_completed} trials, {st.frames} frames, {st.source_s:.1f} s of skin "
            f"in {st.wall_s:.1f} s wall{speed}"
        )
        scored, paper = outcome.scored, outcome.paper
        s = outcome.summary
        if outcome.free:
            table = Table("decided touch", "decisions")
            for touch, n in s["decided"].items():
                table.add_row(touch, str(n))
            mc = s["mean_contacts"]
            table.add_row(
                "all",
                f"{s['decisions']} ({s['undecided_windows']} windows undecided, "
                f"{'-' if mc is None else f'{mc:.2f}'} contacts a decision)",
            )
        elif outcome.collect:
            table = Table("instructed touch", "touches", "contacts", "without contact", "ended at the time cap")
            for touch, row in s["collected"].items():
                table.add_row(
                    touch, str(row["touches"]), str(row["contacts"]), str(row["without_contact"]), str(row["time_cap"])
                )
        else:
            cols = (
                ["threshold", "trials"]
                + (["accuracy"] if scored else [])
                + (["paper (iCub)"] if paper else [])
                + ["forced"]
                + (["accuracy of decided"] if scored else [])
                + ["mean contacts"]
            )
            table = Table(*cols)
        for th in () if outcome.collect or outcome.free else outcome.thresholds:
            k = f"{float(th):g}"
            acc, dec, paper_acc = s["accuracy"][k], s["accuracy_decided"][k], PAPER_ROBOT_ACCURACY.get(float(th))
            pct = lambda v: "-" if v is None else f"{100 * v:.1f} %"  # noqa: E731
            mc = s["mean_contacts"][k]
            table.add_row(
                *(
                    [k, str(s["trials_per_threshold"][k])]
                    + ([pct(acc)] if scored else [])
                    + ([pct(paper_acc)] if paper else [])
                    + [str(s["forced"][k])]
                    + ([pct(dec)] if scored else [])
                    + ["-" if mc is None else f"{mc:.2f}"]
                )
            )
        con.print(table)
        if outcome.free:
            con.print(
                f"free session at threshold {outcome.thresholds[0]:g}: {s['end_reason'] or 'ended'}; label it "
                f"(touch-emotion annotate {outcome.session_dir} --from FILE) for its agreement (export, audit)"
            )
        elif not scored:
            con.print("unscored: the recording has no labels (no instructed touch to compare with)")
        if st.bad_frames or st.gaps:
            con.print(f"bad frames recorded: {st.bad_frames}; stream gaps: {st.gaps}")
        lag = st.lag_summary()
        if lag and outcome.realtime:
            con.print(
                f"real-time lag (frame due -> taken by the pipeline, per {outcome.rate_hz:g} Hz tick): p50 {lag['p50_ms']:.2f} ms, p99 {lag['p99_ms']:.2f} ms, "
                f"max {lag['max_ms']:.2f} ms, mean of the last 10 % {lag['last_10pct_mean_ms']:.2f} ms "
                f"(frame period {1e3 / outcome.rate_hz:.3g} ms)"
            )
        files = ", ".join(
            f"{p.name} ({_size(p)})"
            for p in sorted(outcome.session_dir.iterdir())
            if p.is_file() and not p.name.startswith(".")
        )
        con.print(f"files: {outcome.session_dir}/  {files}")
        if (outcome.session_dir / SESSION_RRD).exists():
            # the review command streams the recording (with its blueprint) into the viewer
            con.print(
                f"review: touch-emotion review {outcome.session_dir}  (--web, --screenshot out.png); "
                + (
                    f"check: touch-emotion export {outcome.session_dir}; train: touch-emotion train --from "
                    f"{outcome.session_dir} --out model.json"
                    if outcome.collect
                    else f"audit: touch-emotion audit {outcome.session_dir}"
                )
            )
    if outcome.status == "completed":
        return 0
    if not outcome.resumable:
        print(
            f"touch-emotion: session {outcome.status} ({st.abort_reason or 'unfinished'}); a replayed recording "
            "cannot resume: run it again",
            file=sys.stderr,
        )
    else:
        print(
            f"touch-emotion: session {outcome.status} ({st.abort_reason or 'unfinished'}); "
            f"resume with: touch-emotion resume {outcome.session_dir}",
            file=sys.stderr,
        )
    return EXIT_ABORTED.get(st.abort_signal, EXIT_ABORTED_OTHER)
