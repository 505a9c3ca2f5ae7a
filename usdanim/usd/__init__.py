"""Everything that touches pxr: layer creation, the scene and shot layers, checks and text rendering."""
