"""oac-drake: the Object-Action Complex (OAC) system of the PACO-PLUS papers as a Drake diagram.

Pure algorithm cores live in ``perception``, ``grasping``, ``memory``, ``pose`` and
``accumulation`` (numpy/scipy/OpenCV only, no pydrake import); ``systems``, ``station``, ``oac``
and ``cli`` wrap them in Drake LeafSystems, the simulated station and the OAC diagram.

``from oac_drake import build_oac_diagram, load_scenario`` gives the main entry points (imported
lazily, so using a core does not load pydrake).
"""

from oac_drake.errors import OacError

__all__ = ["OacError", "__version__", "build_oac_diagram", "load_scenario", "build_station",
           "OacConfig", "load_oac_config"]
__version__ = "0.1.0"

_LAZY = {"build_oac_diagram": "oac_drake.oac.diagram", "load_scenario": "oac_drake.scenario",
         "build_station": "oac_drake.station.builder", "OacConfig": "oac_drake.oac.config",
         "load_oac_config": "oac_drake.oac.config"}


def __getattr__(name):
    if name in _LAZY:
        import importlib

        return getattr(importlib.import_module(_LAZY[name]), name)
    raise AttributeError(f"module 'oac_drake' has no attribute {name!r}")
