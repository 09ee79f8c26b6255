"""Writing a new study folder (``study init``) and the BIDS files beside it.

dataset_description.json, participants.tsv and its participants.json sidecar, study.json with the
protocol and its order plan, the README stub for the lab to fill, .bidsignore for our own files,
and the derivative dataset's description that ``study summary`` writes into.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from perception.errors import StudyError
from perception.jsonfile import write_atomic
from perception.version import package_version
from sessions.session.study_folder import (
    BIDS_VERSION,
    DESCRIPTION_JSON,
    FORMAT,
    ORDER_RULE,
    STUDY_JSON,
    VERSION,
    check_protocol,
    counterbalancing_cycle,
    find_session_dirs,
    load_study,
)
from sessions.session.study_participants import PARTICIPANTS_JSON, PARTICIPANTS_TSV, Participant, participants_tsv

BIDSIGNORE = ".bidsignore"
README = "README.md"
#: This tool's derivative dataset inside a study (``study summary`` writes its ``summary/`` there).
DERIVATIVES = Path("derivatives") / "touch-emotion"
#: Our own files, which are not BIDS data types: the study plan and each session folder's recording
#: (docs/recording.md). Named one by one, so BIDS data a lab adds beside them (``sub-*/ses-*/eeg/``)
#: is still validated.
BIDS_IGNORED = (
    "study.json",
    "sub-*/ses-*/session.json",
    "sub-*/ses-*/session*.rrd",
    "sub-*/ses-*/session*.mcap",
    "sub-*/ses-*/trials.jsonl",
    "sub-*/ses-*/participant_model.json",
    "sub-*/ses-*/*-export/",
)
#: What fills the placeholders the lab is asked to fill (the BIDS validator accepts them, with warnings).
TO_FILL = "TO FILL IN"


def _readme(name: str) -> str:
    return (
        f"# {name}\n\n"
        f"{TO_FILL}: what the study is, who ran it, how participants were recruited and consented.\n\n"
        "Recorded with touch-emotion (robot touch perception and emotion sessions, docs/STUDY.md):\n"
        "`sub-<label>/ses-<NN>/` holds one session folder each (session.json, trials.jsonl, session.rrd,\n"
        "session.mcap), listed in `.bidsignore` (not BIDS data types); `participants.tsv` lists the\n"
        "participants by pseudonym; `derivatives/touch-emotion/` holds what `touch-emotion study summary`\n"
        "derives.\n"
    )


def write_derivatives_description(root: Path, name: str) -> Path:
    """``derivatives/touch-emotion/dataset_description.json`` (BIDS: a derivative dataset needs one,
    with ``GeneratedBy``), unless it exists; its ``.bidsignore`` keeps the summary's files out of
    the validator (they are no BIDS derivative type). Returns the folder."""
    out = Path(root) / DERIVATIVES
    out.mkdir(parents=True, exist_ok=True)
    if not (out / DESCRIPTION_JSON).exists():
        write_atomic(
            out / DESCRIPTION_JSON,
            json.dumps(
                {
                    "Name": f"{name}: touch-emotion summaries",
                    "BIDSVersion": BIDS_VERSION,
                    "DatasetType": "derivative",
                    "GeneratedBy": [
                        {
                            "Name": "touch-emotion",
                            "Version": package_version(),
                            "Description": "touch-emotion study summary: pooled and per-participant accuracy",
                        }
                    ],
                    "SourceDatasets": [{"URL": "../../"}],
                },
                indent=2,
            )
            + "\n",
        )
    if not (out / BIDSIGNORE).exists():
        write_atomic(out / BIDSIGNORE, "# touch-emotion study summary's tables, plots and reports\nsummary\n")
    return out


def _write_bids_files(root: Path, name: str) -> None:
    """The BIDS files ``study init`` adds beside the study's own: ``.bidsignore``, the README stub and
    the derivative dataset's description (each only where it is absent)."""
    if not (root / BIDSIGNORE).exists():
        write_atomic(
            root / BIDSIGNORE,
            "# touch-emotion's own files (not BIDS data types; docs/STUDY.md)\n" + "\n".join(BIDS_IGNORED) + "\n",
        )
    if not (root / README).exists():
        write_atomic(root / README, _readme(name))
    write_derivatives_description(root, name)


def init_study(root: str | Path, name: str, protocol: dict[str, Any], participants: list[Participant] = ()) -> Path:
    """Write a new study folder: dataset_description.json, participants.tsv/.json, study.json.

    ``protocol``: ``Protocol`` fields (without seed and participant index). ``participants``: the
    planned participants (their counterbalancing index and group), written to both files.
    """
    root = Path(root)
    if (root / STUDY_JSON).exists():
        raise StudyError(f"{root} already holds a study ({STUDY_JSON}); nothing written")
    if root.exists() and find_session_dirs(root):
        raise StudyError(f"{root} already holds session folders; make the study in a new folder")
    taken = [n for n in (DESCRIPTION_JSON, PARTICIPANTS_TSV, PARTICIPANTS_JSON) if (root / n).exists()]
    if taken:  # another dataset's files (BIDS): never overwritten
        raise StudyError(
            f"{root} already holds {', '.join(taken)} (another dataset?); nothing written; "
            "make the study in a new folder"
        )
    protocol = check_protocol(protocol, "protocol")
    labels = [p.label for p in participants]
    if len(set(labels)) != len(labels):
        raise StudyError("a participant is listed twice")
    root.mkdir(parents=True, exist_ok=True)
    doc = {
        "format": FORMAT,
        "version": VERSION,
        "name": name,
        "protocol": protocol,
        "order_plan": {"rule": ORDER_RULE, "cycle": counterbalancing_cycle(protocol)},
        "participants": [
            {"participant_id": p.participant_id, "group": p.group, "counterbalance_index": p.counterbalance_index}
            for p in participants
        ],
    }
    write_atomic(
        root / DESCRIPTION_JSON,
        json.dumps(
            {
                "Name": name,
                "BIDSVersion": BIDS_VERSION,
                "DatasetType": "raw",
                "Authors": [f"{TO_FILL}: first author", f"{TO_FILL}: second author"],
                "License": f"{TO_FILL} (e.g. CC0 or PDDL; a LICENSE file may give the full text)",
                "GeneratedBy": [{"Name": "touch-emotion", "Version": package_version()}],
            },
            indent=2,
        )
        + "\n",
    )
    write_atomic(
        root / PARTICIPANTS_JSON,
        json.dumps(
            {
                "participant_id": {
                    "Description": "sub-<pseudonym>: the session's participant pseudonym (never a name)"
                },
                "group": {"Description": "group or condition of the participant"},
                "counterbalance_index": {
                    "Description": "row of the counterbalancing plan (sessions.session.protocol: balanced "
                    "Latin square of touches, threshold order rotated), 0-based"
                },
            },
            indent=2,
        )
        + "\n",
    )
    write_atomic(root / PARTICIPANTS_TSV, participants_tsv(list(participants)))
    write_atomic(root / STUDY_JSON, json.dumps(doc, indent=2) + "\n")
    _write_bids_files(root, name)
    load_study(root)  # what was written reads back
    return root
