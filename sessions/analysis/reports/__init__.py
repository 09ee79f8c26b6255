"""What a researcher does with recorded sessions: statistics, tables, plots and report writers.

``stats`` computes the numbers from trial records (the ``trials.jsonl`` contract), ``tables`` turns
them into rows, ``plots`` draws PNGs with matplotlib and ``writers`` writes CSV, JSON, Markdown,
self-contained HTML and Parquet. ``sessions.analysis.export``, ``sessions.analysis.audit`` and ``sessions.analysis.replay`` build
on them; everything reads a session folder through ``sessions.analysis.reports.session_loader``.
"""
