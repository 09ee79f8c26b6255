"""A study's folder: every participant's sessions as one thing (docs/STUDY.md).

Owns ``layout``: the study folder convention (BIDS-style ``dataset_description.json``,
``participants.tsv``, ``sub-<label>/ses-<label>/`` session folders, ``study.json`` with the
protocol and its order plan; flat folders of sessions accepted too), its validation, ``study init``,
and where ``run --study`` files a session with the participant's counterbalancing index. What is
computed over a study (the Rerun catalog, ``study summary``, ``study review``) is analysis:
``sessions.analysis.study``.

May import: perception, recorder, and the session pieces of ``sessions`` (protocol, lifecycle).
"""
