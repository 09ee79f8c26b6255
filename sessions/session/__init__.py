"""The session itself: one participant's run from its options to its folder on disk.

Owns the participant protocol (``protocol``), the runner that drives source -> sensation -> model
-> belief -> controller and feeds every event to the recorder (``runner``, with ``trial``,
``control`` and ``face_relay``), the after-trial adaptation hook (``adaptation``), assembling and
running a session (``lifecycle``), continuing one (``resume``), its summary and printout
(``outcome``), the operator's terminal (``terminal``), the robot face sink (``face_sink``) and the
study folder on disk (``study_folder``: BIDS-style ``dataset_description.json``,
``participants.tsv``, ``sub-<label>/ses-<label>/`` folders, ``study.json``, and where
``run --study`` files a session; docs/STUDY.md).

May import: perception, face_renderer, recorder, ``sessions.sources``. Never ``sessions.analysis``
or ``sessions.commands``.
"""
