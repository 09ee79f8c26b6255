"""A study: every participant's sessions as one thing (docs/STUDY.md).

``layout`` is the study folder convention (BIDS-style ``dataset_description.json``,
``participants.tsv``, ``sub-<label>/ses-<label>/`` session folders, ``study.json`` with the
protocol and its order plan; flat folders of sessions accepted too) and where ``run --study``
files a session. ``catalog`` serves the study's recordings as one Rerun catalog dataset on
127.0.0.1 and queries it with DataFusion; ``summary`` pools the study from those queries,
cross-checked against the journals, with a participant-level model of accuracy; ``review`` opens
the viewer on the catalog.
"""
