"""``touch-emotion annotate``: labels coded after a session (ELAN, BORIS, CSV) stored beside it, and
the annotated session as a labelled recording for ``train --from``. Real files (ELAN written with
pympi-ling), real subprocesses, a session recorded by ``touch-emotion run`` (conftest ``small_session``)."""

from __future__ import annotations

import hashlib
import json
import shutil
from collections import Counter
from pathlib import Path

import numpy as np
import pytest

from perception.constants import TOUCH_CLASSES
from sessions.sources.formats.annotations import (
    read_annotations,
    read_boris,
    write_boris,
    write_csv_annotations,
    write_elan,
)
from sessions.sources.formats.segments import Segment
from tests.fixtures.cli import cli

#: a relabelling of the four touches, so labels that come from the annotations cannot be the instructed ones
SHIFT = dict(zip(TOUCH_CLASSES, TOUCH_CLASSES[1:] + TOUCH_CLASSES[:1]))


def _sha(path: Path) -> str:
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def _recorded(folder: Path) -> dict[str, str]:
    return {p.name: _sha(p) for p in folder.iterdir() if p.is_file()}


@pytest.fixture
def session(small_session, tmp_path) -> Path:
    """A private copy of the recorded session (annotate writes beside it)."""
    return Path(shutil.copytree(small_session, tmp_path / small_session.name))


@pytest.fixture(scope="module")
def trial_windows(small_session) -> list[Segment]:
    """The session's own trial windows (instructed touch, trial start..end): the 'video coding'."""
    rows = [json.loads(line) for line in (small_session / "trials.jsonl").read_text().splitlines() if line.strip()]
    return [Segment(float(r["t_start"]), float(r["t"]), r["instructed"]) for r in rows if r.get("instructed")]


def _coded_counts(session: Path, segments: list[Segment]) -> dict[str, int]:
    """Contacts per label when each contact the session recorded live goes to the coded window it
    overlaps longest (none: idle): what training on the coding must find."""
    from recorder import SessionReader

    contacts = list(SessionReader(session).events("Contact"))
    assert contacts
    starts = np.array([s.start for s in segments])
    ends = np.array([s.end for s in segments])
    out: Counter = Counter()
    for c in contacts:
        overlap = np.minimum(ends, c.t_end) - np.maximum(starts, c.t_start)
        if overlap.max() >= 0:
            out[segments[int(np.argmax(overlap))].label] += 1
    return dict(out)


def _stored(folder: Path, name: str) -> dict:
    return json.loads((folder / "annotations" / f"{name}.json").read_text())


def test_readers_read_back_what_the_writers_wrote(tmp_path):
    segs = [Segment(0.5, 1.25, "soft"), Segment(2.0, 3.5, "hard"), Segment(3.5, 4.0, "soft")]
    write_elan(tmp_path / "a.eaf", segs, tier="coder1")
    write_boris(tmp_path / "b.tsv", segs)
    write_boris(tmp_path / "c.csv", segs, aggregated=True)
    write_csv_annotations(tmp_path / "d.csv", segs)
    for name, fmt, tier in (
        ("a.eaf", "elan", "coder1"),
        ("b.tsv", "boris", "participant"),
        ("c.csv", "boris", "participant"),
        ("d.csv", "csv", None),
    ):
        got, got_fmt, got_tier = read_annotations(tmp_path / name)
        assert (got_fmt, got_tier) == (fmt, tier)
        assert [(s.start, s.end, s.label) for s in got] == [(s.start, s.end, s.label) for s in segs], name


def test_boris_metadata_rows_subjects_and_unpaired_events(tmp_path):
    from perception.errors import BadInputError, ConfigError

    p = tmp_path / "export.tsv"
    p.write_text(
        "Observation id\tobs1\nMedia file(s)\tvideo.mp4\n\n"
        "Time\tMedia file path\tTotal length\tFPS\tSubject\tBehavior\tModifiers\tBehavioral category\tComment\tStatus\n"
        "1.0\tv.mp4\t60\t25\tchild\tpat\t\t\t\tSTART\n"
        "1.2\tv.mp4\t60\t25\tnurse\tpat\t\t\t\tSTART\n"
        "1.5\tv.mp4\t60\t25\tchild\tpat\t\t\t\tSTOP\n"
        "2.0\tv.mp4\t60\t25\tnurse\tpat\t\t\t\tSTOP\n"
    )
    with pytest.raises(ConfigError, match="several subjects"):
        read_boris(p)
    segs, subject = read_boris(p, "child")
    assert subject == "child" and [(s.start, s.end, s.label) for s in segs] == [(1.0, 1.5, "pat")]
    bad = tmp_path / "bad.tsv"
    bad.write_text("Subject\tBehavior\tTime\tStatus\nchild\tpat\t1.0\tSTOP\n")
    with pytest.raises(BadInputError, match=r"bad.tsv:2: STOP of pat without a START"):
        read_boris(bad)


def test_annotate_from_elan_then_train_counts_the_labels(session, trial_windows, tmp_path):
    """Trial windows coded in ELAN with shifted labels: the stored set is the file's labels with its
    provenance, the recorded files are untouched, and ``train``, ``evaluate`` and ``calibrate --from``
    take the annotations."""
    before = _recorded(session)
    coding = [Segment(s.start, s.end, SHIFT[s.label]) for s in trial_windows]
    eaf = write_elan(tmp_path / "coding.eaf", coding, tier="touches")
    r = cli("annotate", session, "--from", eaf, "--json")
    assert r.returncode == 0, r.stderr
    doc = _stored(session, "coding")
    assert doc["format"] == "touch-emotion-annotations"
    assert [(a["start"], a["end"], a["label"]) for a in doc["annotations"]] == [
        (s.start, s.end, SHIFT[s.label]) for s in trial_windows
    ]
    prov = doc["provenance"]
    assert (prov["file"], prov["sha256"], prov["format"], prov["tier"], prov["offset_s"]) == (
        "coding.eaf",
        _sha(eaf),
        "elan",
        "touches",
        0.0,
    )
    assert _recorded(session) == before

    r = cli("train", "--from", session, "--out", tmp_path / "m.json", "--json")
    assert r.returncode == 0, r.stderr
    summary = json.loads(r.stdout)
    assert {c: n for c, n in summary["counts"].items() if n} == _coded_counts(session, coding)
    model = json.loads((tmp_path / "m.json").read_text())
    assert json.dumps(model).count(_sha(eaf)) >= 1  # the model's provenance names the coding file

    r = cli("evaluate", "--from", session, "--folds", "2", "--trials", "2", "--no-plots", "--out", tmp_path / "ev")
    assert r.returncode == 0, r.stderr
    evaluation = json.loads((tmp_path / "ev" / "evaluation.json").read_text())
    assert evaluation["info"]["n_contacts"] == sum(_coded_counts(session, coding).values())
    assert _sha(eaf) in json.dumps(evaluation)

    # calibrate searches on the annotations too (a short search without nesting: the settings)
    r = cli(
        "calibrate", "--from", session, "--no-nested", "--candidates", "12", "--folds", "2",
        "--out", tmp_path / "cal.json", "--report", tmp_path / "cal", "--json",
    )  # fmt: skip
    assert r.returncode == 0, r.stderr
    chosen = json.loads(r.stdout)["chosen"]
    assert chosen["live"]["0.9"]["trials"] > 0 and 0.0 <= chosen["match"]["one"] <= 1.0
    assert _sha(eaf) in (tmp_path / "cal.json").read_text()  # the model's provenance names the coding file


def test_annotate_boris_and_csv_with_offset_and_mapping(session, trial_windows, tmp_path):
    coded = {"hard": "squeeze", "soft": "touch", "caress": "stroke", "pinch": "nip"}
    mapping = ",".join(f"{v}:{k}" for k, v in coded.items())
    want = [(s.start, s.end, s.label) for s in trial_windows]
    early = [Segment(s.start, s.end, coded[s.label]) for s in trial_windows]
    tsv = write_boris(tmp_path / "boris.tsv", [Segment(s.start + 2.0, s.end + 2.0, s.label) for s in early])
    r = cli("annotate", session, "--from", tsv, "--offset", "-2", "--label-mapping", mapping)
    assert r.returncode == 0, r.stderr
    assert f"{len(trial_windows)} annotations" in r.stdout
    doc = _stored(session, "boris")
    got = [(a["start"], a["end"], a["label"]) for a in doc["annotations"]]
    assert [g[2] for g in got] == [w[2] for w in want]
    assert np.allclose([g[:2] for g in got], [w[:2] for w in want], rtol=0, atol=1e-9)  # (t + 2) - 2 rounds
    assert [a["source_label"] for a in doc["annotations"]] == [coded[w[2]] for w in want]
    assert (
        doc["provenance"]["format"],
        doc["provenance"]["tier"],
        doc["provenance"]["offset_s"],
        doc["provenance"]["label_mapping"],
    ) == ("boris", "participant", -2.0, {v: k for k, v in coded.items()})

    csv_file = write_csv_annotations(tmp_path / "plain.csv", trial_windows)
    r = cli("annotate", session, "--from", csv_file, "--name", "boris", "--replace")
    assert r.returncode == 0, r.stderr
    doc = _stored(session, "boris")
    assert [(a["start"], a["end"], a["label"]) for a in doc["annotations"]] == want
    assert (doc["provenance"]["file"], doc["provenance"]["format"], doc["provenance"]["tier"]) == (
        "plain.csv",
        "csv",
        None,
    )
    assert sorted(p.name for p in (session / "annotations").iterdir()) == ["boris.json"]  # no temporary left


def test_bad_annotations_are_refused_in_one_line_and_nothing_is_written(session, trial_windows, tmp_path):
    before = _recorded(session)
    last = max(s.end for s in trial_windows)
    cases = {
        "outside": (
            write_csv_annotations(tmp_path / "outside.csv", [*trial_windows, Segment(last + 1, last + 600, "soft")]),
            (),
            "outside the recording",
        ),
        "unknown": (
            write_elan(tmp_path / "unknown.eaf", [Segment(s.start, s.end, "tickle") for s in trial_windows]),
            (),
            "tickle are not touch types",
        ),
        "garbage": (tmp_path / "garbage.eaf", (), "not a readable ELAN file"),
        "offset": (write_elan(tmp_path / "offset.eaf", trial_windows), ("--offset", "-5"), "outside the recording"),
    }
    (tmp_path / "garbage.eaf").write_bytes(b"\x00\x01 not xml <ANNOTATION_DOCUMENT")
    for name, (path, extra, message) in cases.items():
        r = cli("annotate", session, "--from", path, *extra)
        assert r.returncode != 0, name
        lines = r.stderr.strip().splitlines()
        assert len(lines) == 1 and message in lines[0] and Path(path).name in lines[0], (name, r.stderr)
        assert "Traceback" not in r.stderr
    assert not (session / "annotations").exists()
    assert _recorded(session) == before


def test_train_refuses_a_session_with_two_annotation_sets(session, trial_windows, tmp_path):
    for name in ("coder1", "coder2"):
        r = cli("annotate", session, "--from", write_csv_annotations(tmp_path / f"{name}.csv", trial_windows))
        assert r.returncode == 0, r.stderr
    r = cli("train", "--from", session, "--out", tmp_path / "m.json")
    assert r.returncode != 0 and "several annotation sets (coder1, coder2)" in r.stderr
    assert len(r.stderr.strip().splitlines()) == 1 and not (tmp_path / "m.json").exists()
    assert Counter(a["label"] for a in _stored(session, "coder1")["annotations"]) == Counter(
        s.label for s in trial_windows
    )


def test_a_session_being_recorded_is_not_annotated(session, trial_windows, tmp_path):
    from recorder.folder import WriterLock

    lock = WriterLock(session)  # what a running session holds
    lock.acquire()
    try:
        r = cli("annotate", session, "--from", write_csv_annotations(tmp_path / "live.csv", trial_windows))
    finally:
        lock.release()
    assert r.returncode != 0 and "is being recorded" in r.stderr and len(r.stderr.strip().splitlines()) == 1
    assert not (session / "annotations").exists()
