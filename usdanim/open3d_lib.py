"""Import Open3D with the ``libusb`` it links against preloaded from the ``libusb-package`` wheel.

Open3D's wheel links ``libusb-1.0.so.0``; a fresh machine without the Debian package lacks it. Loading the copy
shipped by ``libusb-package`` with ``RTLD_GLOBAL`` first makes a pip-only install work.

Open3D's package also imports its plotly viewer, and with it dash and Flask, whoever asks: 0.4 s of the 1 s that
importing Open3D takes, in every ``usdanim build``. It is put off until one of its functions is called.
"""

from __future__ import annotations

import ctypes
import functools
import importlib
import sys
from types import ModuleType

_PLOTLY_VIEWER = "open3d.visualization.draw_plotly"


@functools.cache
def open3d() -> ModuleType:
    """Return the ``open3d`` module, importing it once."""
    import libusb_package

    library = libusb_package.get_library_path()
    if library is not None:
        ctypes.CDLL(str(library), mode=ctypes.RTLD_GLOBAL)
    if _PLOTLY_VIEWER not in sys.modules:
        sys.modules[_PLOTLY_VIEWER] = _later(_PLOTLY_VIEWER, ("get_plotly_fig", "draw_plotly", "draw_plotly_server"))
    try:
        import open3d as o3d
    except ImportError:  # an Open3D that takes more from its viewer: imported whole, as it asks
        sys.modules.pop(_PLOTLY_VIEWER, None)
        for name in [m for m in sys.modules if m == "open3d" or m.startswith("open3d.")]:
            del sys.modules[name]
        import open3d as o3d

    o3d.utility.set_verbosity_level(o3d.utility.VerbosityLevel.Error)
    return o3d


def _later(name: str, functions: tuple[str, ...]) -> ModuleType:
    """A stand-in for module ``name`` whose ``functions`` import the real module when first called, and call it."""
    stand_in = ModuleType(name)

    def later(function: str):
        def call(*args, **kwargs):
            if sys.modules.get(name) is stand_in:
                del sys.modules[name]
            return getattr(importlib.import_module(name), function)(*args, **kwargs)

        return call

    for function in functions:
        setattr(stand_in, function, later(function))
    return stand_in
