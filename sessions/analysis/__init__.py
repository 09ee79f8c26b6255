"""Analysis of recorded and simulated data: what a researcher does after (or instead of) a session.

Owns: ``session_viewer`` (``review``: the Rerun viewer on a session), ``audit`` (misclassified /
forced trials and their likely causes; ``audit_report`` writes them, ``audit_recording`` the audit
.rrd), ``export`` (summaries across sessions; ``collection`` for collection sessions;
``summary_report`` the summary report export, replay and study summary write), ``replay``
(what-if perception over recorded frames, through the session runner's own pieces; ``replay_report``
writes its results), ``evaluation``
(cross-validation on labelled real touches and the ``labelled`` data itself, the paper's simulated
``experiment``, the ``online_adaptation`` protocol, calibration), ``study`` (a study's recordings through a local Rerun
catalog: summary, catalog viewer) and ``reports`` (what the features share: session loading and
its recordings, statistics, provenance, tables, plots and the report writers).

Imports inside it run one way: features (audit, export, replay, session_viewer, study, evaluation)
-> ``reports``; ``export`` -> ``summary_report`` -> ``audit``; ``export`` -> ``collection``; no cycle, no import inside a function to
dodge one (function-level imports left are heavy third-party modules needed by one output:
matplotlib, scipy, pyarrow, scikit-learn, statsmodels, optuna).

May import: perception, face_renderer, recorder, and the session pieces of ``sessions`` (runner,
protocol, sources, study). Nothing outside ``sessions.analysis`` and ``sessions.commands`` imports it.
"""
