"""A study's recordings as one Rerun catalog dataset, served on 127.0.0.1 and queried with DataFusion.

``CatalogServer`` runs ``rerun server --host 127.0.0.1`` (the real binary from ``rerun_cli``, in its
own process group, so stopping it stops it: docs/rerun_mcap.md) and ``register_study`` puts every
session in one dataset, one segment per session (segment id = session id = Rerun recording id).
A resumed session's continuation files share its recording id: served as they are (``-d
study=DIR``) the server keeps one and drops the others ("Layer 'base' already exists"), so each
``session.resume-<n>.rrd`` is registered as layer ``resume-<n>`` of its session's segment, and a
query reads the layers together.

``trial_rows`` is the per-trial table of the whole study computed by one SQL query on the
catalog: decisions (``/action/decision``) joined with their trial start and end
(``/protocol/trial``) and the session's participant (segment table property), one row per
trial that ended, as in the journal. Verified with rerun-sdk 0.41.0 (docs/STUDY.md).
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from perception.errors import TouchEmotionError
from recorder import viewer
from sessions.session.study_folder import Study

DATASET = "study"
#: Columns of ``trial_rows`` (the journal's names; ``seconds`` = decision time - trial start, s).
TRIAL_COLUMNS = (
    "session_id",
    "participant",
    "trial",
    "threshold",
    "instructed",
    "decided",
    "forced",
    "correct",
    "confidence",
    "contacts_used",
    "seconds",
)


class CatalogError(TouchEmotionError):
    """The catalog server could not start, or a recording could not be registered."""


class CatalogServer:
    """``rerun server`` on 127.0.0.1 (a free port unless given), stopped by ``stop()`` / the with block.

    Attributes:
        url: ``rerun+http://127.0.0.1:<port>``, for ``CatalogClient`` and the viewer.
        client: a ``rerun.catalog.CatalogClient`` connected to it.
    """

    def __init__(self, port: int | None = None, timeout_s: float = 30.0):
        from rerun.catalog import CatalogClient

        self.port = int(port or viewer.free_port())
        self.url = f"rerun+http://127.0.0.1:{self.port}"
        self.proc = viewer.spawn(["server", "--host", "127.0.0.1", "-p", self.port])
        deadline = time.monotonic() + timeout_s
        self.client = None
        while self.client is None:
            if self.proc.poll() is not None:
                raise CatalogError(f"the Rerun catalog server did not start ({self.proc.reason()})")
            try:
                c = CatalogClient(self.url)
                c.dataset_names()
                self.client = c
            except Exception:  # noqa: BLE001 - not listening yet
                if time.monotonic() > deadline:
                    self.stop()
                    raise CatalogError(
                        f"the Rerun catalog server on 127.0.0.1:{self.port} did not answer within {timeout_s:.0f} s"
                    ) from None
                time.sleep(0.1)

    def stop(self, timeout_s: float = 10.0) -> None:
        """Stop the server this object started (its whole process group)."""
        viewer.stop(self.proc, timeout_s)

    def __enter__(self) -> CatalogServer:
        return self

    def __exit__(self, *exc) -> None:
        self.stop()


def layer_of(rrd: Path) -> str:
    """``session.rrd`` -> ``base``; ``session.resume-2.rrd`` -> ``resume-2``."""
    return "base" if rrd.name == "session.rrd" else rrd.stem.split(".", 1)[1]


@dataclass(frozen=True)
class Registered:
    """What ``register_study`` put in the catalog.

    Attributes:
        dataset: the ``rerun.catalog.DatasetEntry``.
        segments: session id -> the registered files (layer order).
        missing: session ids of sessions without any .rrd (not in the catalog).
    """

    dataset: Any
    segments: dict[str, list[Path]]
    missing: tuple[str, ...]


def register_study(
    client, study: Study, name: str = DATASET, extra: dict[str, list[tuple[Path, str]]] | None = None
) -> Registered:
    """One dataset with every session of ``study`` (continuations as extra layers of their segment).

    ``extra``: session id -> more (file, layer) pairs to register to that segment (the review's
    summary-property layer).
    """
    from rerun.catalog import OnDuplicateSegmentLayer

    ds = client.create_dataset(name)
    uris, layers, segments, missing = [], [], {}, []
    for e in study.sessions:
        files = e.rrd_files()
        if not files:
            missing.append(e.session_id)
            continue
        segments[e.session_id] = files
        for f in files:
            uris.append(f.resolve().as_uri())
            layers.append(layer_of(f))
        for f, layer in (extra or {}).get(e.session_id, []):
            uris.append(Path(f).resolve().as_uri())
            layers.append(layer)
    if not uris:
        raise CatalogError(f"no Rerun recording (session.rrd) in any session of {study.root}")
    try:
        result = ds.register(uris, layer_name=layers, on_duplicate=OnDuplicateSegmentLayer.ERROR).wait()
    except Exception as exc:  # noqa: BLE001 - the SDK raises its own error types; one line for the user
        raise CatalogError(f"registering the study's recordings failed: {str(exc).splitlines()[0][:300]}") from None
    got = set(result.segment_ids)
    lost = sorted(set(segments) - got)
    if lost:
        raise CatalogError(
            f"the catalog did not take the recording of session {lost[0]} "
            f"({', '.join(map(str, segments[lost[0]]))}); its session id differs from the recording id?"
        )
    return Registered(ds, segments, tuple(missing))


#: The per-trial query. Every cell of a catalog column is a list (one value per row here): [1] is it.
#: A trial counts once it has ended (like the journal line, written at the trial end); if a
#: trial's rows appear twice (a trial cut by a crash and run again in the next segment), the
#: latest (by log_time) is the one that counted.
TRIAL_SQL = """
WITH dec AS (
  SELECT rerun_segment_id AS seg, trial, session_time AS t_decided,
         "/action/decision:touch"[1] AS decided, "/action/decision:instructed"[1] AS instructed,
         "/action/decision:forced"[1] AS forced, "/action/decision:threshold"[1] AS threshold,
         "/action/decision:confidence"[1] AS confidence, "/action/decision:contacts_used"[1] AS contacts_used,
         row_number() OVER (PARTITION BY rerun_segment_id, trial ORDER BY log_time DESC) AS rn
  FROM decisions WHERE "/action/decision:touch" IS NOT NULL),
phase AS (
  SELECT rerun_segment_id AS seg, trial, "/protocol/trial:phase"[1] AS phase, session_time,
         "/protocol/trial:correct"[1] AS correct,
         row_number() OVER (PARTITION BY rerun_segment_id, trial, "/protocol/trial:phase"[1]
                            ORDER BY log_time DESC) AS rn
  FROM trial_marks WHERE "/protocol/trial:phase" IS NOT NULL),
seg AS (
  SELECT rerun_segment_id AS seg, "property:session:participant"[1] AS participant FROM segments)
SELECT dec.seg AS session_id, seg.participant, dec.trial, dec.threshold, dec.instructed, dec.decided,
       dec.forced, e.correct, dec.confidence, dec.contacts_used,
       CAST(dec.t_decided - s.session_time AS BIGINT) AS decision_ns
FROM dec
JOIN phase s ON s.seg = dec.seg AND s.trial = dec.trial AND s.phase = 'start' AND s.rn = 1
JOIN phase e ON e.seg = dec.seg AND e.trial = dec.trial AND e.phase = 'end' AND e.rn = 1
LEFT JOIN seg ON seg.seg = dec.seg
WHERE dec.rn = 1
ORDER BY dec.seg, dec.trial
"""

#: Counts per session and threshold straight from the catalog, for the cross-check.
#: (``correct`` compared as text: recordings before 2026-12-22 logged an uninstructed trial's as
#: "unknown", so a study of such sessions alone has a text column, not a boolean one)
COUNT_SQL = """
SELECT session_id, threshold, COUNT(*) AS trials,
       SUM(CASE WHEN CAST(correct AS VARCHAR) = 'true' AND NOT forced THEN 1 ELSE 0 END) AS correct,
       SUM(CASE WHEN forced THEN 1 ELSE 0 END) AS forced, SUM(contacts_used) AS contacts
FROM trials GROUP BY session_id, threshold ORDER BY session_id, threshold
"""


def _views(client, ds):
    ctx = client.ctx
    ctx.register_table("decisions", ds.filter_contents(["/action/decision"]).reader(index="log_time").into_view())
    ctx.register_table("trial_marks", ds.filter_contents(["/protocol/trial"]).reader(index="log_time").into_view())
    ctx.register_table("segments", ds.segment_table().into_view())
    return ctx


def trial_rows(client, ds) -> tuple[list[dict[str, Any]], list[dict[str, Any]]]:
    """(every ended trial of the dataset as journal-like records, counts per session and threshold).

    Records hold ``TRIAL_COLUMNS``; ``decided`` None for an undecided (forced) trial, ``instructed``
    None when none was instructed, ``seconds`` the decision time in s (source clock), ``t_start``
    0 and ``t`` = ``seconds`` so that ``sessions.analysis.reports.stats`` reads them like journal lines.
    """
    ctx = _views(client, ds)
    table = ctx.sql(TRIAL_SQL).to_arrow_table()
    ctx.register_table("trials", ctx.from_arrow(table).into_view())
    counts = ctx.sql(COUNT_SQL).to_arrow_table().to_pylist()
    rows = []
    for r in table.to_pylist():
        seconds = r.pop("decision_ns") / 1e9
        r["decided"] = None if r["decided"] in (None, "undecided") else r["decided"]
        r["instructed"] = None if r["instructed"] in (None, "none") else r["instructed"]
        r["correct"] = r["correct"] if isinstance(r["correct"], bool) else None
        rows.append({**r, "seconds": seconds, "t_start": 0.0, "t": seconds})
    for c in counts:
        c["contacts"] = int(c["contacts"] or 0)
    return rows, counts
