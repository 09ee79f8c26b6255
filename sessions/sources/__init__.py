"""Skin sources: where skin frames come from (simulated participant, recordings, live YARP/LSL).

``base`` is the interface (``SkinSource``); ``config`` a source as session metadata; ``simulated``,
``session_replay``, ``dumper_source``, ``import_source`` (recordings replayed), ``live``,
``lsl_source``, ``yarp_source`` the sources; ``formats/`` every recording format, one module a job;
``kinds`` tells the kinds of recording apart from a path (the one place); ``recorded`` reads any
recording into one ``Recording`` type (``read_recording``; the labelled-data reader ``read_recordings``).
"""

from .base import SkinSource

__all__ = ["SkinSource"]
