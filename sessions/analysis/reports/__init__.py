"""What a researcher does with recorded sessions: statistics, tables, plots and report writers.

``session_loader`` reads a session folder (``load_session``, its model, the ``.rrd`` files a viewer
streams), ``stats`` computes the numbers from trial records (the ``trials.jsonl`` contract, incl.
``is_flagged``), ``provenance`` says where the data come from, ``tables`` turns them into rows,
``plots`` draws PNGs with matplotlib, ``sections`` holds report sections several features write and
``writers`` writes CSV, JSON, Markdown, self-contained HTML and Parquet (``Report.save``). The
features (export, audit, replay, review, study, evaluation) build on them; nothing here imports a
feature.
"""
