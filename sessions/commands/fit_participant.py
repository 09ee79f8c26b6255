"""``touch-emotion fit-participant``: a simulated-participants file fitted from a lab's own recordings."""

from __future__ import annotations

import argparse
import json
from collections import Counter
from pathlib import Path

from perception.constants import SKIN_PART_SIZES, TOUCH_CLASSES, TRAINING_PART
from perception.errors import BadInputError, ConfigError
from recorder.folder import file_sha256, SESSION_JSON

from ._deprecation import add_renamed
from ._options import one_line_errors
from ._types import number, one_part

NAME = "fit-participant"
HELP = (
    "fit simulated participants (how hard / long / varied each touch class is, split and too-soft rates) "
    "from labelled session folders (collect or run) or import files: a simulated-participants file for "
    "run / collect / simulate-skin --simulated-participants"
)


def add_arguments(p: argparse.ArgumentParser) -> None:
    one_line_errors(p)
    p.add_argument(
        "--from",
        dest="paths",
        nargs="+",
        action="extend",
        required=True,
        metavar="PATH",
        help="a session folder (touch-emotion collect or run; label = the instructed touch of each "
        "completed trial), a folder holding session folders, or a labelled import file "
        "(docs/formats.md) of an iCub part; several after one --from, or --from repeated (all are pooled)",
    )
    p.add_argument(
        "--out",
        required=True,
        metavar="FILE",
        help="simulated-participants file to write (JSON, format touch-emotion/simulated-participants)",
    )
    add_renamed(
        p,
        "--parts",
        "--part",
        "part",
        type=one_part,
        default=None,
        metavar="PART",
        help="skin part the fit simulates on (default: the part most touched in the recordings)",
    )
    p.add_argument("--seed", default="0", metavar="S", help="seed of the fit's simulations (default 0)")
    p.add_argument("--json", action="store_true", help="print the fit report as JSON on stdout")


def _import_contacts(rec, path, k: int):
    """Contacts of a labelled import file (``Recording``; generic import format, an iCub part): per
    contact its segment's label, features, a touch id (one per segment) and the part; the group is
    the file's ``participant`` metadata, else its name."""
    from perception.sensation import segment

    if rec.info.get("part") not in SKIN_PART_SIZES:
        raise BadInputError(
            f"{path}: part {rec.info.get('part')!r} is not an iCub skin part; a simulated participant "
            "touches the iCub skin"
        )
    who = str(rec.metadata.get("participant") or path.stem)
    contacts = segment(rec.frames, rec.t, rec.part, seq=rec.seq)
    rows = []
    for start, end, label, j in rec.windows:
        if label not in TOUCH_CLASSES:
            continue
        for c in contacts:
            if start <= c.t_start <= end:
                rows.append((label, c.pressure, c.duration, k * 1_000_000 + j, who, c.part))
    return rows


def _session_contacts(rec, path, k: int):
    """The recorded contacts of a session's completed, instructed trials (``Recording`` of a session
    folder): per contact its trial's instructed touch, features, a touch id, the pseudonym, the part."""
    who = str(rec.metadata.get("participant", path.name))
    return [
        (
            str(r["instructed"]),
            float(c["pressure"]),
            float(c["duration"]),
            k * 1_000_000 + int(r["trial"]),
            who,
            str(c["part"]),
        )
        for r in rec.reader.trials()
        if r.get("instructed")
        for c in r.get("contacts") or []
    ]


def _recordings(paths) -> list:
    """The recordings ``--from`` names: session folders (each one of a folder of them) and import files."""
    from sessions.sources.kinds import (
        IMPORT,
        MISSING,
        SESSION,
        SESSION_SET,
        recording_kind,
        session_folder,
        session_folders,
    )

    out = []
    for p in map(Path, paths):
        kind = recording_kind(p)
        if kind == IMPORT:
            out.append(p)
        elif kind == SESSION:
            out.append(session_folder(p))
        elif kind == SESSION_SET:
            out += session_folders(p)
        elif kind == MISSING:
            raise BadInputError(f"recording not found: {p}")
        else:
            raise BadInputError(f"{p} is not a session folder (no {SESSION_JSON}) nor a folder of them")
    seen: set = set()
    for p in out:  # every --from adds its paths; a recording reached twice would count twice
        if p.resolve() in seen:
            raise ConfigError(f"--from reaches {p} twice: its touches would count twice")
        seen.add(p.resolve())
    return out


def read_labelled_contacts(paths):
    """Contacts of the labelled touches of the recordings (``sessions.sources.recorded.read_recording``):
    a session's recorded contacts of its completed, instructed trials; an import file's contacts
    segmented with the default settings, per labelled segment.

    Returns ``(labels, pressure, duration, touch_id, group, parts)``: per contact its touch's label,
    its features, a touch id unique over the recordings, the participant pseudonym, and the part.
    """
    import numpy as np

    from sessions.sources.kinds import SESSION, recording_kind
    from sessions.sources.recorded import read_recording

    rows = []
    for k, path in enumerate(paths):
        if recording_kind(path) != SESSION:
            rows += _import_contacts(read_recording(path, allow_unknown_labels=False, lazy=False), path, k)
            continue
        try:
            rec = read_recording(path)
        except Exception as exc:  # noqa: BLE001 - any unreadable folder is one line
            raise BadInputError(f"cannot read session folder {path}: {exc}") from None
        rows += _session_contacts(rec, path, k)
    if not rows:
        raise BadInputError("no contact in any completed, instructed trial of the recordings")
    labels, pressure, duration, touch, group, parts = zip(*rows)
    return (np.array(labels), np.array(pressure), np.array(duration), np.array(touch), np.array(group), np.array(parts))


def run(args) -> int:
    import numpy as np

    from perception.population import fit_population, save_population, touch_statistics

    seed = number(args.seed, "--seed", int)
    out = Path(args.out)
    if out.is_dir():
        raise ConfigError(f"--out {out} is a folder; give a file name")
    folders = _recordings(args.paths)
    labels, p, d, touch, group, parts = read_labelled_contacts(folders)
    part = args.part
    if part is None:
        part = Counter(x for x in parts if x in SKIN_PART_SIZES).most_common(1)
        part = part[0][0] if part else TRAINING_PART
    elif part not in SKIN_PART_SIZES:
        raise ConfigError(f"unknown skin part {part!r}; known parts: {', '.join(SKIN_PART_SIZES)}")
    stats = touch_statistics(labels, p, d, touch)
    groups = {}
    for g in sorted(set(group.tolist())):
        m = group == g
        groups[g] = {
            c: (float(np.mean(np.log(p[m & (labels == c)]))), float(np.mean(np.log(d[m & (labels == c)]))))
            for c in TOUCH_CLASSES
            if np.any(m & (labels == c))
        }
    pop, report = fit_population(stats, part=part, groups=groups, seed=seed)
    fitted_from = [
        {"file": f.name, "sha256": file_sha256(f)}
        if f.is_file()
        else {
            "folder": f.name,
            "participant": str(json.loads((f / "session.json").read_text()).get("participant")),
            "trials.jsonl sha256": file_sha256(f / "trials.jsonl"),
        }
        for f in folders
    ]
    save_population(pop, out, fitted_from=fitted_from, fit=report)
    if args.json:
        print(
            json.dumps(
                {"out": str(out), "part": part, "contacts": int(len(labels)), "participants": len(groups), **report},
                indent=2,
            )
        )
    else:
        print(
            f"simulated participants {out}: fitted from {len(labels)} contacts of {len(set(touch.tolist()))} touches "
            f"in {len(folders)} session folder(s), {len(groups)} participant(s), simulated on {part}"
        )
        for c in TOUCH_CLASSES:
            s, b = stats[c], pop.behaviour[c]
            print(
                f"  {c:6s} pressure median {s['median_pressure']:.3f} (log-sigma {s['log_sigma_pressure']:.2f})  "
                f"duration median {s['median_duration']:.2f} s (log-sigma {s['log_sigma_duration']:.2f})  "
                f"split {100 * s['split_share']:.0f} %  -> amplitude x{b.amplitude_scale:.2f}, "
                f"press time x{b.press_scale:.2f}"
            )
        for note in report["notes"]:
            print(f"  note: {note}")
    return 0
