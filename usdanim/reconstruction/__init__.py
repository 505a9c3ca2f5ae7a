"""Reconstruction: frames → the room's surface in the stage frame.

In: a scan's frames (depth, colour, pose, K; ``usdanim.scan``). Out: a coloured ``TriMesh`` (TSDF fusion with
mesh clean-up, ``fusion``), the gravity alignment that puts the floor at y = 0, Y-up (``gravity``), octree plane
segments labelled floor, wall, horizontal, ceiling (``planes``, ``plane_classes``, ``adjacency``), and ray casting
against meshes (``raycast``).
"""
