"""oac-drake: the Object-Action Complex (OAC) system of the PACO-PLUS papers as a Drake diagram.

Pure algorithm cores live in ``perception``, ``grasping``, ``memory``, ``pose`` and
``accumulation`` (numpy/scipy/OpenCV only, no pydrake import); ``systems``, ``station`` and
``cli`` wrap them in Drake LeafSystems and a simulated robot station.
"""

from oac_drake.errors import OacError

__all__ = ["OacError", "__version__"]
__version__ = "0.1.0"
