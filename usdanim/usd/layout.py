"""Layer file names and prim paths of the stage contract (../shared/DESIGN.md)."""

from __future__ import annotations

SCENE = "scene.usda"
LAYERS_DIR = "layers"
SCAN_LAYER = "layers/scan.usdc"
PLANES_LAYER = "layers/planes.usda"
OBJECTS_LAYER = "layers/objects.usda"
PROXIES_LAYER = "layers/proxies.usda"
SCENE_LAYERS_STRONGEST_FIRST = (PROXIES_LAYER, OBJECTS_LAYER, PLANES_LAYER, SCAN_LAYER)

WORLD = "/World"
SCAN_XFORM = "/World/Scan"
SCAN_MESH = "/World/Scan/Mesh"
OBJECTS = "/World/Objects"
ROOM = "/World/Room"
SKETCH = "/World/Sketch"
AVATAR = "/World/Avatar"
SCAN_MATERIAL = "/World/Looks/ScanColour"  # UsdPreviewSurface from displayColor, bound to the scan's meshes
BODY_MATERIAL = "/World/Avatar/Looks/Body"

PLANE_FAMILY = "plane"


def object_scan_path(name: str) -> str:
    """An object's own scan faces: a mesh named after it, so that importers that fold an Xform into its only
    child, or list children by name, still show ``bed_00``."""
    return f"{OBJECTS}/{name}/{name}_scan"


def object_proxy_path(name: str) -> str:
    return f"{OBJECTS}/{name}/{name}_proxy"


def object_convex_path(name: str) -> str:
    """An object's convex decomposition (``build --dynamic-objects``): one mesh, a GeomSubset per piece."""
    return f"{OBJECTS}/{name}/{name}_convex"


CONVEX_FAMILY = "convexPiece"


TIME_CODES_PER_SECOND = 30.0
SCAN_TO_STAGE_KEY = "usdanim:scanToStage"
