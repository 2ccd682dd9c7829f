"""Errors raised by oac-drake.

Every error names the input that was wrong and what was expected, so a user sees
``scenarios/foo.yaml: objects[2].model: unknown built-in object 'cup'; expected one of ...``
instead of a traceback from deep inside numpy or Drake.
"""

from __future__ import annotations


class OacError(Exception):
    """Base class of every error oac-drake raises on purpose."""


class ScenarioError(OacError):
    """A scenario file or a scenario field is wrong (names the file and the field)."""


class ModelError(OacError):
    """A model file (SDF/URDF/OBJ/point cloud) is missing or unreadable."""


class InputError(OacError, ValueError):
    """An array or argument given to an algorithm core has the wrong shape, type or value."""


class IkError(OacError):
    """Inverse kinematics found no solution for a requested gripper pose."""


class DataError(OacError):
    """A data set (views, dataset directory, memory file) is missing or malformed."""


class MeshError(ModelError):
    """A mesh file is missing, not a mesh, or holds no usable faces (names the file)."""


class PhysicsDiverged(OacError):
    """The simulated physics became non-finite (NaN or infinite positions or velocities): the
    plant's contact solve diverged, usually a body pushed deep into another or a time step
    too long for the contact stiffness. Names the time and the model instances affected."""
