"""Analysis of recorded and simulated data: what a researcher does after (or instead of) a session.

Owns: ``review`` (the Rerun viewer on a session), ``audit`` (misclassified / forced trials and their
likely causes), ``export`` (summaries across sessions), ``replay`` (what-if perception over recorded
frames, through the session runner's own pieces), ``experiment`` (the paper's simulated experiment),
``evaluation`` (cross-validation on labelled real touches), ``study`` (a study's recordings through
a local Rerun catalog: summary, review) and ``reports`` (statistics, tables, plots and the report writers they all share).

May import: perception, face_renderer, recorder, and the session pieces of ``sessions`` (runner,
protocol, sources, study). Nothing outside ``sessions.analysis`` and ``sessions.commands`` imports it.
"""
