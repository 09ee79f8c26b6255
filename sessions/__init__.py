"""Sessions: where the layers meet a participant, and everything a researcher runs.

Owns: skin sources (``sources``: simulated participant, recorded files, live LSL and YARP, with the
pure-Python YARP client in ``yarp``), the participant protocol (``protocol``), the session runner
that drives source -> sensation -> model -> belief -> controller and feeds every event to the
recorder (``runner``, with ``trial``, ``face_relay`` and ``control``), a session's lifecycle
(``lifecycle``: assemble and run; ``resume``; ``outcome``: summary and printout), the operator's
terminal (``terminal``), the robot face sink (``face_sink``), the study folder (``study``: where
``run --study`` files a session), the analysis of recordings
(``analysis``: review, audit, export, replay, experiment, evaluation, reports) and the command line
(``cli`` + one module per subcommand in ``commands``).

May import: perception, face_renderer, recorder. Nothing else imports sessions.
"""
