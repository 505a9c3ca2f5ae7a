"""Runs inside Blender (bpy, Python 3.11): import a usdanim stage as a user should, and save, render, report.

    <python with bpy> blender_scene.py JOB.json        or        blender -b --python blender_scene.py -- JOB.json

JOB.json: {"stage", "blend" (or null), "render" (or null), "frame" (or null), "camera": {"eye", "target",
"lens_mm"} in the stage frame (Y-up)}. Prints one line "USDANIM_BLENDER <json report>". Imports only bpy and the
standard library: Blender's Python has none of usdanim's dependencies.
"""

import json
import sys

import bpy
from bpy_extras.object_utils import world_to_camera_view
from mathutils import Vector


def _stage_to_blender(p):
    """Blender's USD importer turns a Y-up stage to Z-up: (x, y, z) → (x, -z, y)."""
    return Vector((p[0], -p[2], p[1]))


def main(job_path: str) -> None:
    job = json.loads(open(job_path, encoding="utf-8").read())
    bpy.ops.wm.read_factory_settings(use_empty=True)
    bpy.ops.wm.usd_import(filepath=job["stage"], import_guide=True, set_frame_range=True, import_usd_preview=True,
                          merge_parent_xform=False)  # fmt: skip
    scene = bpy.context.scene
    scene.render.fps, scene.render.fps_base = 30, 1.0  # the stage's rate: Blender does not take it from the file
    # each object's prims: an empty named after it (bed_00) with its label; its proxy named after it too
    for obj in list(scene.objects):
        if obj.parent is not None and obj.name.split(".")[0] == "Proxy":
            obj.name = f"{obj.parent.name}_proxy"
    # collision proxies (guides) as wireframes, out of renders: they coincide with the scan's surfaces
    for obj in scene.objects:
        ancestors = []
        p = obj.parent
        while p is not None:
            ancestors.append(p.name.split(".")[0])
            p = p.parent
        if obj.type == "MESH" and (obj.name.endswith(("_proxy", "_convex")) or "Room" in ancestors):
            obj.display_type = "WIRE"
            obj.hide_render = True
    cam_data = bpy.data.cameras.new("usdanim_view")
    cam_data.lens = job["camera"].get("lens_mm", 24.0)
    cam = bpy.data.objects.new("usdanim_view", cam_data)
    scene.collection.objects.link(cam)
    eye, target = _stage_to_blender(job["camera"]["eye"]), _stage_to_blender(job["camera"]["target"])
    cam.location = eye
    cam.rotation_euler = (target - eye).to_track_quat("-Z", "Y").to_euler()
    scene.camera = cam
    frame = job.get("frame")
    if frame is None:
        frame = (scene.frame_start + scene.frame_end) // 2
    scene.frame_set(int(frame))
    report = {
        "objects": sorted(o.name for o in scene.objects),
        "labels": {o.name: o["semanticClass"] for o in scene.objects if "semanticClass" in o.keys()},
        "fps": scene.render.fps / scene.render.fps_base,
        "frame_range": [scene.frame_start, scene.frame_end],
        "frame": scene.frame_current,
        "materials": sorted(m.name for m in bpy.data.materials),
    }
    arm = next((o for o in scene.objects if o.type == "ARMATURE"), None)
    if arm is not None and "Hips" in arm.pose.bones:
        hips = arm.matrix_world @ arm.pose.bones["Hips"].head
        report["hips"] = list(hips)
        view = world_to_camera_view(scene, cam, hips)
        report["hips_in_view"] = [view.x, 1.0 - view.y, view.z]  # image u, v in 0..1 (v down), depth
    if job.get("render"):
        scene.render.engine = "BLENDER_WORKBENCH"
        scene.display.shading.light = "STUDIO"
        scene.display.shading.color_type = "VERTEX"  # the scan's colours (displayColor) and the body's
        scene.render.resolution_x, scene.render.resolution_y = job.get("size", [960, 540])
        scene.render.resolution_percentage = 100
        scene.render.filepath = job["render"]
        scene.render.image_settings.file_format = "PNG"
        bpy.ops.render.render(write_still=True)
        report["render"] = job["render"]
    if job.get("blend"):
        bpy.ops.wm.save_as_mainfile(filepath=job["blend"])
        report["blend"] = job["blend"]
    print("USDANIM_BLENDER " + json.dumps(report), flush=True)


if __name__ == "__main__":
    args = sys.argv[sys.argv.index("--") + 1 :] if "--" in sys.argv else sys.argv[1:]
    main(args[-1])
