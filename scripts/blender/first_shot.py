"""docs/blender.md's "your first shot in Blender", scripted: builds the shot, simulates it and
renders a frame (background mode), or screenshots the wisp Shot panel (Blender with a display).

    blender -b --factory-startup -P scripts/blender/first_shot.py -- --out DIR [--wisp BIN]
        -> DIR/first_shot.blend (simulated, cache in DIR/wisp/Scene/), DIR/blender_shot_frame.png
    xvfb-run -a -s "-screen 0 1500x1700x24" blender DIR/first_shot.blend -P scripts/blender/first_shot.py -- \
        --panel DIR/blender_shot_panel.png
        -> a screenshot of Properties > Scene > wisp Shot (the .blend opens without the splash)

scripts/make-docs-images.sh runs both. Exit code 1 on any failure.
"""

import argparse
import os
import sys

import bpy

ROOT = os.path.normpath(os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", ".."))
KEY_END = 28


def addon():
    sys.path.insert(0, os.path.join(ROOT, "blender_addon"))
    import wisp_blender

    if getattr(bpy.types, "WISP_OT_simulate", None) is None:
        wisp_blender.register()
    return wisp_blender


def build_shot():
    """The doc's steps 1-3: sphere emitter, torus target, turbulence; one group, one keyframe."""
    bpy.ops.wm.read_factory_settings(use_empty=True)
    addon()
    scene = bpy.context.scene
    scene.frame_start, scene.frame_end = 1, 40
    bpy.ops.mesh.primitive_uv_sphere_add(radius=0.3, location=(0.0, 0.0, 2.2))
    emitter = bpy.context.active_object
    bpy.ops.mesh.primitive_torus_add(major_radius=0.8, minor_radius=0.25, location=(0.0, 0.0, 1.0))
    torus = bpy.context.active_object
    bpy.ops.object.effector_add(type="TURBULENCE", location=(0.0, 0.0, 1.0))
    bpy.context.active_object.field.strength = 2.0
    bpy.context.active_object.field.size = 0.5
    setup = scene.wisp_setup
    bpy.ops.wisp.shot_add(which="GROUPS")
    group = setup.groups[0]
    group.name, group.count, group.emitter, group.velocity_jitter = "smoke", 500, emitter, 0.3
    group.color, group.radius = (1.0, 0.45, 0.15, 1.0), 0.015
    bpy.ops.wisp.shot_add(which="KEYFRAMES")
    key = setup.keyframes[0]
    key.kind, key.frame_start, key.frame_end, key.target = "BOUNDARY", 8, KEY_END, torus
    return scene, emitter, torus


def render_frame(scene, path):
    """Cycles, CPU, a camera looking down at the torus; emitter and torus hidden."""
    from mathutils import Vector

    for obj in scene.objects:
        if obj.type == "MESH" and obj.wisp.role == "NONE":
            obj.hide_render = True
    cam_data = bpy.data.cameras.new("camera")
    cam = bpy.data.objects.new("camera", cam_data)
    scene.collection.objects.link(cam)
    cam.location = Vector((0.0, -3.2, 3.4))
    cam.rotation_euler = (Vector((0.0, 0.0, 0.9)) - cam.location).to_track_quat("-Z", "Y").to_euler()
    scene.camera = cam
    sun = bpy.data.objects.new("sun", bpy.data.lights.new("sun", "SUN"))
    sun.data.energy = 1.5
    sun.rotation_euler = (0.6, 0.2, 0.4)
    scene.collection.objects.link(sun)
    scene.render.engine = "CYCLES"
    scene.cycles.device, scene.cycles.samples, scene.cycles.use_denoising = "CPU", 32, False
    scene.render.resolution_x, scene.render.resolution_y = 640, 400
    scene.render.filepath = path
    scene.frame_set(KEY_END)
    bpy.ops.render.render(write_still=True)


def make(out, wisp):
    if wisp:
        os.environ["WISP_BIN"] = os.path.abspath(wisp)
    os.makedirs(out, exist_ok=True)
    scene, _emitter, _torus = build_shot()
    bpy.ops.wm.save_as_mainfile(filepath=os.path.join(out, "first_shot.blend"))
    if bpy.ops.wisp.simulate() != {"FINISHED"}:
        raise SystemExit("first_shot.py: simulate failed")
    scene.frame_set(KEY_END)
    bpy.ops.wm.save_as_mainfile(filepath=os.path.join(out, "first_shot.blend"))
    render_frame(scene, os.path.join(out, "blender_shot_frame.png"))


def screenshot_panel(path):
    """Turn the 3D View into a Properties editor on the Scene tab, then screenshot it."""
    addon()
    window = bpy.context.window_manager.windows[0]
    area = max(window.screen.areas, key=lambda a: a.width * a.height)
    area.type = "PROPERTIES"
    steps = iter(("tab", "shoot"))

    def step():
        # The editor's tabs exist only after it has been drawn once: one step per redraw.
        try:
            if next(steps) == "tab":
                area.spaces.active.context = "SCENE"
                return 1.0
            with bpy.context.temp_override(window=window, area=area):
                bpy.ops.screen.screenshot_area(filepath=path)
        except Exception as err:  # noqa: BLE001 - reported, then Blender must still quit
            print(f"first_shot.py: {err}", file=sys.stderr)
            os._exit(1)
        bpy.ops.wm.quit_blender()
        return None

    bpy.app.timers.register(step, first_interval=1.0)


def main():
    argv = sys.argv[sys.argv.index("--") + 1 :] if "--" in sys.argv else []
    parser = argparse.ArgumentParser(prog="first_shot.py")
    parser.add_argument("--out", help="folder for first_shot.blend and blender_shot_frame.png")
    parser.add_argument("--wisp", help="the wisp binary (default: $WISP_BIN, then PATH)")
    parser.add_argument("--panel", help="write a screenshot of the panel here (needs a display)")
    args = parser.parse_args(argv)
    if args.panel:
        screenshot_panel(os.path.abspath(args.panel))
    elif args.out:
        make(os.path.abspath(args.out), args.wisp)
        addon().unregister()
    else:
        parser.error("give --out DIR or --panel FILE")


main()
