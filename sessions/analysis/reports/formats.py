"""The files each report command can write (``--format``; docs/CLI.md): one home for the choices,
kept free of imports so that building a command's options stays cheap."""

#: experiment, evaluate, calibrate: CSV tables, the JSON document, Markdown (its PNG plots beside it), HTML.
REPORT_FORMATS = ("csv", "json", "md", "html")
#: export, replay, study summary: the same and Parquet.
EXPORT_FORMATS = ("csv", "json", "md", "html", "parquet")
#: study sweep (``sweep.json`` always).
SWEEP_FORMATS = ("csv", "parquet", "html")
