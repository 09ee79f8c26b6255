"""The session itself: one participant's run from its options to its folder on disk.

Owns the participant protocol (``protocol``), the runner that drives source -> sensation -> model
-> belief -> controller and feeds every event to the recorder (``runner``, with ``trial``, ``trial_policy``
(decide or collect), ``trial_windows`` and ``free_plan`` (which trials run), ``run_stats``,
``control`` and ``face_relay``), the after-trial adaptation hook (``adaptation``), a session
assembled from its options and run (``assembly``, warmed up by ``warmup``), its id and folder
(``ids``), its session.json metadata (``metadata``), continuing one (``resume``), its summary and
printout (``outcome``, ``collection_counts``), the operator's terminal (``terminal``), the robot
face sink (``face_sink``) and the study folder on disk (docs/STUDY.md): ``study_folder`` (the
convention, read and validated), ``study_participants`` (participants.tsv), ``study_init``
(``study init`` and the BIDS files) and ``study_sessions`` (where ``run --study`` files a session).

May import: perception, face_renderer, recorder, ``sessions.sources``. Never ``sessions.analysis``
or ``sessions.commands``.
"""
