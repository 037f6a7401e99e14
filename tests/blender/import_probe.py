"""Runs inside the bpy (Blender) environment: import a USD stage, dump what Blender made of it.

    python import_probe.py STAGE.usda OUT.json FRAME [FRAME ...]

Writes JSON with the armature's bones, their world-space head positions at the given frames
(Blender is Z-up: USD (x, y, z) arrives as (x, -z, y)), the camera's lens and sensor at those
frames, the scene's frame range and fps, and each mesh's material and image textures.
"""

import json
import sys

import bpy


def main() -> None:
    stage, out, *frames = sys.argv[1:]
    frames = [int(f) for f in frames]
    bpy.ops.wm.read_factory_settings(use_empty=True)
    result = bpy.ops.wm.usd_import(filepath=stage, set_frame_range=True, import_textures_mode="IMPORT_NONE")
    scene = bpy.context.scene
    arms = [o for o in scene.objects if o.type == "ARMATURE"]
    cams = [o for o in scene.objects if o.type == "CAMERA"]
    meshes = [o for o in scene.objects if o.type == "MESH"]
    data = {
        "result": list(result),
        "frame_start": scene.frame_start,
        "frame_end": scene.frame_end,
        "fps": scene.render.fps / scene.render.fps_base,
        "armatures": [a.name for a in arms],
        "bones": [b.name for b in arms[0].data.bones] if arms else [],
        "heads": {},
        "lens_mm": {},
        "sensor_width_mm": cams[0].data.sensor_width if cams else None,
        "action_fcurves": 0,
        "meshes": {},
    }
    if arms and arms[0].animation_data and arms[0].animation_data.action:
        action = arms[0].animation_data.action
        fcurves = getattr(action, "fcurves", None)
        if fcurves is None:  # Blender 5 layered actions
            fcurves = [fc for layer in action.layers for strip in layer.strips for bag in strip.channelbags for fc in bag.fcurves]
        data["action_fcurves"] = len(fcurves)
    for f in frames:
        scene.frame_set(f)
        bpy.context.view_layer.update()
        if arms:
            arm = arms[0]
            data["heads"][str(f)] = {pb.name: list(arm.matrix_world @ pb.head) for pb in arm.pose.bones}
        if cams:
            data["lens_mm"][str(f)] = cams[0].data.lens
    for m in meshes:
        mats = []
        for slot in m.material_slots:
            mat = slot.material
            images = []
            if mat and mat.node_tree:
                images = [n.image.filepath for n in mat.node_tree.nodes if n.type == "TEX_IMAGE" and n.image]
            mats.append({"name": mat.name if mat else None, "images": images})
        mods = [mod.type for mod in m.modifiers]
        data["meshes"][m.name] = {"materials": mats, "modifiers": mods, "vertex_groups": [g.name for g in m.vertex_groups]}
    with open(out, "w") as fh:
        json.dump(data, fh, indent=1)


main()
