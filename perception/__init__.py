"""Sensation and perception layers, and the project's shared vocabulary.

Owns: sensation (``sensation``: skin frames -> per-taxel normalisation -> contacts with their
features), the touch model (``model``: one Gaussian per class), the recursive Bayes belief and the
paper's threshold decision (``decision``, eq. 1-5: the decision rule is where the belief it reads
is; the action it triggers is ``face_renderer.controller``), the synthetic iCub skin
(``synthetic``), taxel layouts (``layout``), and the vocabulary every other package speaks:
``constants`` (one source of truth), ``errors`` and ``events`` (the one event vocabulary).

May import: numpy, scipy. Nothing of face_renderer, recorder or sessions.
"""
