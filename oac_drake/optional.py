"""Optional dependencies, imported when a feature needs them, with the real reason when not.

The default install (``pip install oac-drake`` / ``pip install -e .``) runs the main job; Open3D
(~0.9 GB) is the ``baseline`` extra (README "Set up"). :func:`import_open3d` tells a user which
of two different problems they have:

* Open3D is **not installed**: ``pip install 'oac-drake[baseline]'``;
* Open3D **is installed but does not load**, usually because a system library it links against
  is missing (on Debian/Ubuntu ``libusb-1.0.so.0``: ``apt-get install libusb-1.0-0``); then
  "pip install open3d" would not help, so the message names the library and the system package.
"""

from __future__ import annotations

import importlib
import importlib.util
import re

from oac_drake.errors import InputError

__all__ = ["OptionalDependencyError", "import_open3d", "system_package_hint"]

#: shared libraries Open3D's Linux wheels load and the Debian/Ubuntu packages that provide them
SYSTEM_PACKAGES = {
    "libusb-1.0": "libusb-1.0-0",
    "libGL": "libgl1",
    "libEGL": "libegl1",
    "libgomp": "libgomp1",
    "libX11": "libx11-6",
    "libOSMesa": "libosmesa6",
    "libc++": "libc++1",
}


class OptionalDependencyError(InputError):
    """A feature needs an optional dependency that is missing or does not load."""


def system_package_hint(message: str) -> tuple[str | None, str | None]:
    """(missing shared library, Debian package providing it) named in a loader error message
    such as ``libusb-1.0.so.0: cannot open shared object file``; Nones if none is named."""
    m = re.search(r"(lib[\w+.-]*?\.so(?:\.[\d.]+)?)", message)
    if m is None:
        return None, None
    lib = m.group(1)
    for stem, pkg in SYSTEM_PACKAGES.items():
        if lib.startswith(stem):
            return lib, pkg
    return lib, None


def import_open3d(purpose: str):
    """``import open3d`` (verbosity set to errors only) or an :class:`OptionalDependencyError`
    whose message says ``purpose`` needs it and what to do: install the extra, or install the
    system library that stops an installed Open3D from loading."""
    try:
        o3d = importlib.import_module("open3d")
    except (ImportError, OSError) as e:
        installed = importlib.util.find_spec("open3d") is not None
        if not installed:
            raise OptionalDependencyError(
                f"{purpose} needs Open3D, which is not installed: pip install "
                "'oac-drake[baseline]' (about 0.9 GB)") from None
        msg = str(e).strip().splitlines()[-1] if str(e).strip() else type(e).__name__
        lib, pkg = system_package_hint(msg)
        if lib is not None:
            fix = (f"apt-get install {pkg}" if pkg else
                   "install the system package that provides it")
            raise OptionalDependencyError(
                f"{purpose} needs Open3D; it is installed but cannot load the system library "
                f"{lib} ({msg}): {fix}") from None
        raise OptionalDependencyError(
            f"{purpose} needs Open3D; it is installed but fails to import "
            f"({type(e).__name__}: {msg}): reinstall the baseline extra, pip install "
            "--force-reinstall 'oac-drake[baseline]'") from None
    try:
        o3d.utility.set_verbosity_level(o3d.utility.VerbosityLevel.Error)
    except AttributeError:  # pragma: no cover - very old Open3D
        pass
    return o3d
