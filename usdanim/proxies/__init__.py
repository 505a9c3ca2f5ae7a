"""Proxies: each object's scan faces → a watertight collision mesh; the room's floor and walls → planar ones.

In: an object's surface samples and normals, the room's planes (blockers), what the depth frames saw free
(``free_space``). Out: ``Proxy`` meshes within a face budget (``object_proxy``: voxels → manifold union →
facet fit → decimation; the rules that complete what no frame saw: ``voxel_fill``, ``boards``, ``assembly``,
``revolve``, ``symmetry``, ``repeats``, ``stacking``, ``facet_fit``) and ``RoomPart`` proxies (``room_proxies``).
"""
