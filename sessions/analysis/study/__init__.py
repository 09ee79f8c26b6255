"""A study's recordings reviewed and queried together (docs/STUDY.md).

``catalog`` serves the study's recordings as one Rerun catalog dataset on 127.0.0.1 and queries it
with DataFusion SQL; ``summary`` pools the study from those queries, cross-checked against the
journals, with ``model`` (a mixed-effects logistic regression of accuracy); ``review`` opens the
viewer on the catalog; ``sweep`` replays every session under every configuration (``sweep_task``
its work unit, ``sweep_report`` its outputs). The study folder itself is ``sessions.session.study_folder``.
"""
