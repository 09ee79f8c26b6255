"""Writers: CSV, JSON, Markdown, self-contained HTML (PNG plots as data URIs) and Parquet.

A report is a small document model (``Report`` with a list of blocks) so that Markdown and HTML
say exactly the same thing: headings, paragraphs, warnings, tables and images.
"""

from __future__ import annotations

import base64
import csv
import errno
import html
import io
import json
import math
import os
from collections.abc import Sequence
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from perception.errors import TouchEmotionError
from perception.jsonfile import atomic_path
from perception.version import package_version

from .tables import columns_of, fmt, header

#: Row key naming the row's highlight (``misclassified`` / ``forced``); never shown as a column.
ROW_CLASS = "_class"
#: Columns whose text wraps (long prose) instead of widening the table.
WRAP_COLUMNS = {"causes", "value", "notes", "source", "sensation settings"}


@dataclass
class Table:
    title: str
    rows: list[dict]
    columns: list[str] | None = None
    note: str = ""
    #: headers as the column names (True) instead of the human ones of ``tables.HEADERS``
    raw_headers: bool = False
    #: column -> cell style of ``tables.fmt`` (``"percent"``, ``".2f"``, ...) where the name says nothing
    formats: dict[str, str] = field(default_factory=dict)


@dataclass
class Image:
    title: str
    png: bytes
    name: str  # file name when written beside a Markdown report


@dataclass
class Report:
    """A report: ``blocks`` are ``("h2", str)``, ``("p", str)``, ``("warn", str)``, ``("ul", [str, ...])``,
    ``Table`` or ``Image``."""

    title: str
    blocks: list[Any] = field(default_factory=list)

    def heading(self, text: str) -> None:
        self.blocks.append(("h2", text))

    def para(self, text: str) -> None:
        self.blocks.append(("p", text))

    def warn(self, text: str) -> None:
        self.blocks.append(("warn", text))

    def items(self, items: Sequence[str]) -> None:
        """A bulleted list."""
        self.blocks.append(("ul", list(items)))

    def table(
        self,
        title: str,
        rows: list[dict],
        columns: list[str] | None = None,
        note: str = "",
        raw_headers: bool = False,
        formats: dict[str, str] | None = None,
    ) -> None:
        self.blocks.append(Table(title, rows, columns, note, raw_headers, dict(formats or {})))

    def image(self, title: str, png: bytes, name: str) -> None:
        self.blocks.append(Image(title, png, name))

    def save(
        self, out: str | Path, formats: Sequence[str], name: str = "report", image_dir: str = "plots"
    ) -> list[Path]:
        """Write the report into the folder ``out`` in those of ``formats`` that are documents:
        ``md`` (``<name>.md``, its images as PNG files in ``image_dir`` beside it) and ``html``
        (``<name>.html``, self-contained); other formats are the caller's tables. Returns the files
        written, Markdown first."""
        out = Path(out)
        written = []
        if "md" in formats:
            written.append(write_markdown(out / f"{name}.md", self, image_dir))
        if "html" in formats:
            written.append(write_html(out / f"{name}.html", self))
        return written


def documents(formats: Sequence[str]) -> tuple[str, ...]:
    """The document formats among ``formats`` (``md``, ``html``): what ``Report.save`` writes, and
    whether plots are worth drawing at all."""
    return tuple(f for f in ("md", "html") if f in formats)


class ReportWriteError(TouchEmotionError):
    """A report file could not be written (disk full, permissions): one line naming the file."""


def relative_path(path: str | Path, base: str | Path | None) -> str:
    """``path`` relative to ``base`` (a report's own folder), else its name: reports and manifests
    never carry an absolute path of this machine, and stay valid when their folder moves."""
    if base is None:
        return Path(path).name
    return os.path.relpath(Path(path).resolve(), Path(base).resolve())


@contextmanager
def _written_through(path: Path):
    """A temporary file beside ``path`` to write, renamed onto it at the end (``perception.jsonfile.atomic_path``;
    not fsynced: a report is made again from its sessions); on a failure the temporary file is
    removed and the error names ``path``."""
    try:
        with atomic_path(path, fsync=False) as tmp:
            yield tmp
    except OSError as e:
        why = "disk full" if e.errno == errno.ENOSPC else (e.strerror or str(e))
        raise ReportWriteError(f"cannot write {path}: {why}; the export is incomplete (no manifest.json)") from None


def _atomic_write(path: Path, data: bytes) -> None:
    """Write through a temporary file and rename, so a reader never sees half a file."""
    with _written_through(path) as tmp:
        tmp.write_bytes(data)


def _json_default(o: Any):
    if isinstance(o, np.generic):
        return o.item()
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, Path):
        return str(o)
    raise TypeError(f"not JSON serialisable: {type(o).__name__}")


def _clean(o: Any) -> Any:
    """NaN/inf -> None so the JSON is strict (RFC 8259) and loads in any language."""
    if isinstance(o, float) and not math.isfinite(o):
        return None
    if type(o).__module__ == "numpy":  # numpy scalars and arrays: as Python values, then cleaned
        return _clean(o.tolist()) if hasattr(o, "tolist") else o
    if isinstance(o, dict):
        return {k: _clean(v) for k, v in o.items()}
    if isinstance(o, (list, tuple)):
        return [_clean(v) for v in o]
    return o


def json_text(obj: Any, indent: int | None = None) -> str:
    """Strict JSON (RFC 8259) text of ``obj``: NaN/inf as null, numpy values as numbers, paths as text
    (what ``write_json`` writes and a command's ``--json`` prints)."""
    return json.dumps(_clean(obj), indent=indent, default=_json_default, allow_nan=False)


def versioned(obj: Any) -> Any:
    """A report (a dict) with the version of the package that made it, ``touch_emotion_version``
    (perception.version), first, unless it names one; anything else as it is. What ``write_json``
    writes and a command's ``--json`` prints, so the two stay the same document."""
    if isinstance(obj, dict) and "touch_emotion_version" not in obj:
        return {"touch_emotion_version": package_version(), **obj}
    return obj


def write_json(path: str | Path, obj: Any) -> Path:
    """``obj`` as strict JSON at ``path`` (atomic), ``versioned``."""
    obj = versioned(obj)
    p = Path(path)
    _atomic_write(p, json_text(obj, indent=2).encode())
    return p


def _csv_cell(value: Any, spec: str | None) -> Any:
    if value is None:
        return ""
    if spec is not None and isinstance(value, (int, float)) and not isinstance(value, bool):
        return format(float(value), spec)
    return value


def write_csv(
    path: str | Path, rows: Sequence[dict], columns: Sequence[str] | None = None, formats: dict[str, str] | None = None
) -> Path:
    """Rows as CSV with a header; numbers at full precision (``repr``) unless ``formats`` gives the
    column a format spec (e.g. ``{"accuracy": ".6f"}``), None as an empty cell."""
    p = Path(path)
    cols = columns_of(rows, columns)
    formats = formats or {}
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=cols, extrasaction="ignore", lineterminator="\n")
    w.writeheader()
    for r in rows:
        w.writerow({k: _csv_cell(r.get(k), formats.get(k)) for k in cols})
    _atomic_write(p, buf.getvalue().encode())
    return p


def write_parquet(path: str | Path, table) -> Path:
    import pyarrow.parquet as pq

    p = Path(path)
    with _written_through(p) as tmp:
        pq.write_table(table, tmp, compression="zstd")
    return p


def _md_escape(s: str) -> str:
    return s.replace("|", "\\|")


def _columns(b: Table) -> list[str]:
    cols = columns_of(b.rows, b.columns) if b.columns is None else list(b.columns)
    return [c for c in cols if c != ROW_CLASS]


def _header(b: Table, column: str) -> str:
    return column if b.raw_headers else header(column)


def markdown_grid(table: Table) -> str:
    """The table's grid alone (header, rule, rows) as Markdown, without its title or note; ``(none)``
    when it has no rows. ``to_markdown`` renders every table with it."""
    if not table.rows:
        return "(none)"
    cols = _columns(table)
    out = [
        "| " + " | ".join(_md_escape(_header(table, c)) for c in cols) + " |",
        "|" + "|".join("---" for _ in cols) + "|",
    ]
    for r in table.rows:
        out.append("| " + " | ".join(_md_escape(fmt(r.get(c), c, table.formats.get(c))) for c in cols) + " |")
    return "\n".join(out)


def written_by() -> str:
    """The last line of every Markdown and HTML report: the software version that wrote it (the JSON
    reports carry it as ``touch_emotion_version``, ``write_json``)."""
    return f"Written by touch-emotion {package_version()}."


def to_markdown(report: Report, image_dir: str = "plots") -> str:
    out = [f"# {report.title}", ""]
    for b in report.blocks:
        if isinstance(b, Table):
            out += [f"### {b.title}", ""]
            if b.note:
                out += [b.note, ""]
            out += [markdown_grid(b), ""]
        elif isinstance(b, Image):
            out += [f"![{b.title}]({image_dir}/{b.name})", ""]
        elif b[0] == "h2":
            out += [f"## {b[1]}", ""]
        elif b[0] == "ul":
            out += [f"- {item}" for item in b[1]] + [""]
        elif b[0] == "warn":
            out += [f"> **Warning:** {b[1]}", ""]
        else:
            out += [b[1], ""]
    out += ["---", "", written_by(), ""]
    return "\n".join(out)


def write_markdown(path: str | Path, report: Report, image_dir: str = "plots") -> Path:
    """The report as Markdown, its images written as PNG files in ``image_dir`` beside it."""
    p = Path(path)
    for b in report.blocks:
        if isinstance(b, Image):
            _atomic_write(p.parent / image_dir / b.name, b.png)
    _atomic_write(p, to_markdown(report, image_dir).encode())
    return p


_CSS = """
body{font-family:system-ui,-apple-system,Segoe UI,Roboto,sans-serif;margin:2em auto;max-width:1180px;
padding:0 1em;color:#222}
.scroll{overflow-x:auto;max-width:100%;margin:0.5em 0 1.5em}
table{border-collapse:collapse;font-size:0.85em}
th,td{border:1px solid #ccc;padding:3px 7px;text-align:right}th{background:#f0f0f0;vertical-align:bottom}
td{white-space:nowrap}td.wrap{white-space:normal;text-align:left;min-width:16em;max-width:36em}
td:first-child,th:first-child{text-align:left}
tr.misclassified td{background:#fde0dc}tr.forced td{background:#fff0c2}
.legend span{display:inline-block;padding:1px 8px;margin-right:0.8em;border:1px solid #ccc}
.provenance td,.provenance th{text-align:left}.provenance th{white-space:normal}
.provenance td.wrap{max-width:48em}
.warn{background:#fff3cd;border:1px solid #e0b000;padding:0.6em 1em;border-radius:4px}
figure{display:inline-block;margin:0.5em 1em 1em 0}figcaption{font-size:0.85em;color:#555}
img{max-width:100%}
footer{margin-top:2em;border-top:1px solid #ccc;font-size:0.85em;color:#555}
"""


def to_html(report: Report) -> str:
    """A self-contained HTML page: inline CSS, images as ``data:image/png;base64`` URIs, no scripts."""
    e = html.escape
    out = [
        "<!DOCTYPE html>",
        '<html lang="en"><head><meta charset="utf-8">',
        '<meta name="viewport" content="width=device-width, initial-scale=1">',
        f"<title>{e(report.title)}</title><style>{_CSS}</style></head><body>",
        f"<h1>{e(report.title)}</h1>",
    ]
    for b in report.blocks:
        if isinstance(b, Table):
            out.append(f"<h3>{e(b.title)}</h3>")
            if b.note:
                out.append(f"<p>{e(b.note)}</p>")
            if not b.rows:
                out.append("<p>(none)</p>")
                continue
            cols = _columns(b)
            kind = ' class="provenance"' if b.title.lower().startswith("provenance") else ""
            out.append(
                f'<div class="scroll"><table{kind}><thead><tr>'
                + "".join(f"<th>{e(_header(b, c))}</th>" for c in cols)
                + "</tr></thead><tbody>"
            )
            for r in b.rows:
                cls = f' class="{e(str(r[ROW_CLASS]))}"' if r.get(ROW_CLASS) else ""
                cells = [
                    ('<td class="wrap">' if c in WRAP_COLUMNS else "<td>")
                    + e(fmt(r.get(c), c, b.formats.get(c)))
                    + "</td>"
                    for c in cols
                ]
                out.append(f"<tr{cls}>" + "".join(cells) + "</tr>")
            out.append("</tbody></table></div>")
        elif isinstance(b, Image):
            data = base64.b64encode(b.png).decode("ascii")
            out.append(
                f'<figure><img alt="{e(b.title)}" src="data:image/png;base64,{data}">'
                f"<figcaption>{e(b.title)}</figcaption></figure>"
            )
        elif b[0] == "h2":
            out.append(f"<h2>{e(b[1])}</h2>")
        elif b[0] == "ul":
            out.append("<ul>" + "".join(f"<li>{e(item)}</li>" for item in b[1]) + "</ul>")
        elif b[0] == "warn":
            out.append(f'<p class="warn"><strong>Warning:</strong> {e(b[1])}</p>')
        else:
            out.append(f"<p>{e(b[1])}</p>")
    out.append(f'<footer><p class="version">{e(written_by())}</p></footer>')
    out.append("</body></html>")
    return "\n".join(out)


def write_html(path: str | Path, report: Report) -> Path:
    p = Path(path)
    _atomic_write(p, to_html(report).encode())
    return p
