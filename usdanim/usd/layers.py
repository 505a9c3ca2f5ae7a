"""One way to create and save layers: every layer gets defaultPrim, upAxis, metersPerUnit, time codes and
provenance (tool version and step), so that no writer can forget them."""

from __future__ import annotations

from pathlib import Path

from pxr import Sdf, Usd, UsdGeom

from .. import __version__
from .layout import TIME_CODES_PER_SECOND


def create_layer(path: str | Path, step: str, extra: dict | None = None) -> Sdf.Layer:
    """A new, empty layer at ``path`` with the contract's metadata. ``step`` names the pipeline step."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    layer = Sdf.Layer.CreateNew(str(path))
    if layer is None:
        raise OSError(f"{path}: cannot create USD layer")
    layer.defaultPrim = "World"
    layer.timeCodesPerSecond = TIME_CODES_PER_SECOND
    layer.framesPerSecond = TIME_CODES_PER_SECOND
    data = {"usdanim:version": __version__, "usdanim:step": step}
    data.update(extra or {})
    layer.customLayerData = data
    # upAxis and metersPerUnit are stage metadata; author them on the layer's pseudo-root.
    layer.pseudoRoot.SetInfo(UsdGeom.Tokens.upAxis, UsdGeom.Tokens.y)
    layer.pseudoRoot.SetInfo(UsdGeom.Tokens.metersPerUnit, 1.0)
    return layer


def stage_for(layer: Sdf.Layer) -> Usd.Stage:
    """A stage editing ``layer`` (no session layer), for the UsdGeom authoring API."""
    return Usd.Stage.Open(layer, Usd.Stage.LoadNone)
