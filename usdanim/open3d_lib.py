"""Import Open3D with the ``libusb`` it links against preloaded from the ``libusb-package`` wheel.

Open3D's wheel links ``libusb-1.0.so.0``; a fresh machine without the Debian package lacks it. Loading the copy
shipped by ``libusb-package`` with ``RTLD_GLOBAL`` first makes a pip-only install work.
"""

from __future__ import annotations

import ctypes
import functools
from types import ModuleType


@functools.cache
def open3d() -> ModuleType:
    """Return the ``open3d`` module, importing it once."""
    import libusb_package

    library = libusb_package.get_library_path()
    if library is not None:
        ctypes.CDLL(str(library), mode=ctypes.RTLD_GLOBAL)
    import open3d as o3d

    o3d.utility.set_verbosity_level(o3d.utility.VerbosityLevel.Error)
    return o3d
