"""Sessions: where the layers meet a participant, and everything a researcher runs.

Owns: skin sources (``sources``: simulated participant, recorded files, live LSL and YARP, with the
pure-Python YARP client in ``yarp``), the session itself (``session``: protocol, runner, trial,
control, adaptation hook, assembly, resume, outcome, terminal, face relay and sink, the study
folder on disk), the analysis of recordings (``analysis``: review, audit, export, replay,
experiment, evaluation, reports) and the command line (``cli`` + one module per subcommand in
``commands``).

May import: perception, face_renderer, recorder. Nothing else imports sessions.
"""
