"""Objects: per-frame 2D detections → 3D object instances.

In: each frame's masks and label scores (``usdanim.scan.detections``), its depth and pose. Out: instances with
fused label distributions (mask NMS and IoU association with the instances projected into the frame,
``association``, ``instances``; one instance's voxels and scores, ``instance``; label vocabulary and fusion,
``labels``), merged duplicates and fragments (``merging``), and the scan mesh's faces of each (``scene_objects``).
"""
