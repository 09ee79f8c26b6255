"""A small pure-Python YARP client (name server, binary tcp reader, text RPC), plus port names.

Pure Python so that a live session needs no compiled YARP; the official bindings are used instead
when ``import yarp`` works (see ``sessions.sources.yarp_source``).
"""
