"""Action and environment layers: touch class -> emotion -> iCub LED face codes -> rendered face.

Owns: the one table of expression codes and the touch -> emotion mapping (``expressions``), the
LED face renderer (``render``) and the emotion controller that turns a ``Decision`` into a
``FaceChange`` (``controller``, paper eq. 6), with the robot's face command strings.

May import: perception (constants, errors, events). Nothing of recorder or sessions.
"""
