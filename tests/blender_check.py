"""Runs inside Blender's Python (bpy): import a usdanim shot and report what Blender made of it, as JSON.

python blender_check.py SHOT.usda  (with bpy importable)
"""

import json
import sys

import bpy

shot = sys.argv[-1]
bpy.ops.wm.read_factory_settings(use_empty=True)
bpy.ops.wm.usd_import(filepath=shot, import_guide=True)
scene = bpy.context.scene
armatures = [o for o in scene.objects if o.type == "ARMATURE"]
meshes = [o for o in scene.objects if o.type == "MESH"]
report = {
    "armatures": len(armatures),
    "meshes": len(meshes),
    "frame_start": scene.frame_start,
    "frame_end": scene.frame_end,
}
if armatures:
    arm = armatures[0]
    action = arm.animation_data.action if arm.animation_data else None
    report["action"] = bool(action)
    if action is not None:
        report["action_range"] = [float(action.frame_range[0]), float(action.frame_range[1])]
    body = next((m for m in meshes if any(mod.type == "ARMATURE" for mod in m.modifiers)), None)
    report["skinned_body"] = body is not None
    if body is not None:
        positions = []
        for frame in (scene.frame_start, (scene.frame_start + scene.frame_end) // 2):
            scene.frame_set(frame)
            depsgraph = bpy.context.evaluated_depsgraph_get()
            evaluated = body.evaluated_get(depsgraph)
            mesh = evaluated.to_mesh()
            positions.append([tuple(evaluated.matrix_world @ v.co) for v in mesh.vertices[:50]])
            evaluated.to_mesh_clear()
        scene.frame_set(scene.frame_start)
        depsgraph = bpy.context.evaluated_depsgraph_get()
        evaluated = body.evaluated_get(depsgraph)
        mesh = evaluated.to_mesh()
        world = [evaluated.matrix_world @ v.co for v in mesh.vertices]
        # Blender is Z-up: back to the stage's Y-up axes (x, z, -y)
        stage_pts = [(p[0], p[2], -p[1]) for p in world]
        report["bounds_first_frame"] = [
            [min(p[i] for p in stage_pts) for i in range(3)],
            [max(p[i] for p in stage_pts) for i in range(3)],
        ]
        evaluated.to_mesh_clear()
        pairs = zip(positions[0], positions[1], strict=True)
        report["body_moves"] = max(max(abs(a[i] - b[i]) for i in range(3)) for a, b in pairs)
print("BLENDER_REPORT " + json.dumps(report))
