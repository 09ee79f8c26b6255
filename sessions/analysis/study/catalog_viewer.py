"""``study review``: every recording of a study in the Rerun viewer, through a local catalog.

Starts ``rerun server`` on 127.0.0.1 (``sessions.analysis.study.catalog.CatalogServer``), registers every
session (continuation segments as layers of their segment), adds to each segment a small
``study`` layer of recording properties (pseudonym, group, protocol, status, trials, accuracy per
threshold, forced: computed by the catalog query) and a table blueprint that puts those columns
first, then opens the viewer on the dataset: its segment table is the study, one row per session,
and a row opens that session's recording with its own stored blueprint.

``--web`` serves the web viewer on 127.0.0.1; ``--screenshot`` renders the segment table headless
(``recorder.screenshot.headless_screenshot`` on the dataset's URL; needs ``mesa-vulkan-drivers``). The server started here is stopped when the viewer closes,
on Ctrl-C, or after the screenshot.
"""

from __future__ import annotations

import re
import sys
import tempfile
from pathlib import Path

import rerun as rr
import rerun.blueprint.table as T

from recorder import viewer
from recorder.rerun_stream import APPLICATION_ID
from recorder.screenshot import headless_screenshot
from sessions.analysis.reports.session_loader import load_session
from sessions.session.study_folder import Study, load_study

from .catalog import DATASET, CatalogServer, register_study, trial_rows
from .summary import sessions_table

LAYER = "study"


def _segment_rows(study: Study, catalog_rows: list[dict]) -> dict[str, dict]:
    """Session id -> the segment table's study columns (from the catalog's trial rows)."""
    infos = []
    for e in study.sessions:
        s = load_session(e.path, with_reader=False)
        p = study.participant_of(e)
        infos.append(
            {
                "session_id": e.session_id,
                "participant": e.participant,
                "session": e.session,
                "group": p.group if p else None,
                "protocol": e.metadata.get("protocol") or {},
                "status": s.status,
            }
        )
    table = sessions_table(infos, catalog_rows)
    out = {}
    for row in table:
        vals = {
            "pseudonym": row["participant"] or "-",
            "session": row["session"] or "-",
            "group": row["group"] or "-",
            "protocol": row["protocol"],
            "status": row["status"],
            "trials": int(row["trials"]),
            "forced": int(row["forced"]),
        }
        for k, v in row.items():
            if k.startswith("accuracy "):  # a number (%, NaN when none), so the table sorts by it
                vals[k] = float("nan") if v is None else round(100.0 * float(v), 1)
        out[row["session_id"]] = vals
    return out


def _property_layers(rows: dict[str, dict], folder: Path) -> dict[str, list[tuple[Path, str]]]:
    """One tiny .rrd per session: the ``study`` recording property, same recording id as the session."""
    out = {}
    for sid, vals in rows.items():
        f = folder / f"{sid}.study.rrd"
        rec = rr.RecordingStream(APPLICATION_ID, recording_id=sid, send_properties=False)
        rec.save(str(f))
        rec.send_property(LAYER, rr.AnyValues(**vals))
        rec.disconnect()
        out[sid] = [(f, LAYER)]
    return out


def _column(name: str) -> str:
    """The segment-table column of a ``study`` property (the catalog makes names identifiers)."""
    return f"property:{LAYER}:" + re.sub(r"[^A-Za-z0-9_]", "_", name)


def _table_blueprint(rows: dict[str, dict], path: Path) -> Path:
    names = list(dict.fromkeys(k for vals in rows.values() for k in vals))
    acc = sorted(k for k in names if k.startswith("accuracy "))
    # the key columns first, so they fit 1280 px; the protocol's long text last
    order = ["pseudonym", "session", "group", "status", "trials", *acc, "forced", "protocol"]
    cols = [T.Column("rerun_segment_id", name="session id")]
    cols += [T.Column(_column(n), name=f"{n} (%)" if n in acc else n) for n in order if n in names]
    T.TableBlueprint(table_layout=T.TableLayout(columns=cols), sort_by="rerun_segment_id").save(
        APPLICATION_ID, str(path)
    )
    return path


class StudyCatalog:
    """The served study: server, dataset and its URL (``rerun+http://127.0.0.1:<port>/dataset/<id>``)."""

    def __init__(self, study_dir: str | Path, port: int | None = None):
        self.study = load_study(study_dir)
        self._tmp = tempfile.TemporaryDirectory(prefix="touch-emotion-study-")
        self.server = CatalogServer(port)
        try:
            reg = register_study(self.server.client, self.study, self.study.name or DATASET)
            self.dataset = reg.dataset
            rows, _ = trial_rows(self.server.client, self.dataset)
            self.rows = _segment_rows(self.study, rows)
            extra = _property_layers(self.rows, Path(self._tmp.name))
            uris = [f.resolve().as_uri() for v in extra.values() for f, _ in v]
            self.dataset.register(uris, layer_name=[LAYER] * len(uris)).wait()
            try:
                bp = _table_blueprint(self.rows, Path(self._tmp.name) / "study_table.rbl")
                self.dataset.register_blueprint(bp.resolve().as_uri(), segment_table=True)
            except LookupError:  # a server without blueprint storage: the columns are there, unordered
                pass
            self.url = f"{self.server.url}/dataset/{self.dataset.id}"
        except BaseException:
            self.close()
            raise

    def close(self) -> None:
        self.server.stop()
        self._tmp.cleanup()

    def __enter__(self) -> StudyCatalog:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def screenshot(study_dir: str | Path, out: str | Path, size: str = "1600x900", timeout_s: float = 180.0) -> Path:
    """Render the study's segment table in a headless viewer into ``out`` (PNG of ``size`` pixels;
    ``recorder.screenshot.headless_screenshot`` on the catalog dataset's URL)."""
    with StudyCatalog(study_dir) as cat:
        served = cat.server.port
        png, _ = headless_screenshot([], out, size, timeout_s=timeout_s, url=cat.url)
    print(f"catalog server on 127.0.0.1:{served} stopped", flush=True)
    return png


def run_review(args) -> int:
    if args.screenshot:
        print(f"screenshot: {screenshot(args.study_dir, args.screenshot, args.size)}")
        return 0
    if not args.web and not viewer.has_display():
        raise viewer.ViewerError(
            f"no display (DISPLAY/WAYLAND_DISPLAY unset): run `touch-emotion study review "
            f"{args.study_dir} --web` (over ssh with -L for both ports) or --screenshot shot.png"
        )
    with StudyCatalog(args.study_dir, args.port) as cat:
        n = len(cat.study.sessions)
        if args.web:
            proc, url = viewer.serve_web(cat.url, web_port=args.web_port)
            print(f"study {cat.study.name}: {n} sessions in the catalog {cat.url}", flush=True)
            print(f"web viewer: {url}", flush=True)
        else:
            proc = viewer.spawn([cat.url, "--bind", "127.0.0.1", "--port", viewer.free_port()])
            print(f"study {cat.study.name}: {n} sessions; viewer (pid {proc.pid}) on the catalog {cat.url}", flush=True)
        viewer.serve_until_closed(proc)
    print("catalog server stopped", file=sys.stderr)
    return 0
