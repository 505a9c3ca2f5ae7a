"""``usdanim draw``: a local web page to sketch motions over a built stage and watch the avatar do them.

In: a build's ``scene.usda`` (and the scan folder it came from, for its photos). Out: ``shots/NAME.strokes.json``
and the shot's layers, written by the same code as ``usdanim sketch``. Modules: ``photos`` (the scan's colour
frames as views with their stage-frame cameras), ``scene_view`` (the meshes the page renders), ``session`` (the
strokes being drawn: recognition, undo, animate, save), ``playback`` (an animation as joint poses for the page),
``server`` (the HTTP API behind the page, with its token and limits).
"""
