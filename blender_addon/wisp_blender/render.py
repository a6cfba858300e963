"""Render a wisp cache with Cycles (CPU) to frame_NNNN.png.

    blender -b --factory-startup --python-exit-code 1 -P render.py -- \\
        --cache DIR --out DIR [--frames a..b] [--size WxH] [--samples n] [--smoke]
    python render.py --cache DIR --out DIR ...        (a Python where `import bpy` works)

Imports the cache through the addon (this file's package), frames a camera on the
manifest's bounds, adds a sun and a grey world, and writes one PNG per cache frame, named
after the cache frame. Exit code 0 on success, 2 for bad arguments or an unreadable cache.
"""

import argparse
import math
import os
import sys

import bpy

_HERE = os.path.dirname(os.path.abspath(__file__))

BACKGROUND = (0.05, 0.05, 0.05)
"""World colour (linear); with the Standard view transform it is what empty pixels show."""


def _addon():
    """The wisp_blender package this file belongs to, registered."""
    if __package__:
        import importlib

        package = importlib.import_module(__package__)
    else:
        parent = os.path.dirname(_HERE)
        if parent not in sys.path:
            sys.path.insert(0, parent)
        import wisp_blender as package
    if getattr(bpy.types, "WISP_OT_import_cache", None) is None:
        package.register()
    return package


def parse_args(argv):
    """Arguments after ``--`` under blender, or all of them under plain python."""
    if "--" in argv:
        argv = argv[argv.index("--") + 1 :]
    parser = argparse.ArgumentParser(prog="render.py", description="Render a wisp cache with Cycles.")
    parser.add_argument("--cache", required=True, help="cache directory or its manifest.json")
    parser.add_argument("--out", required=True, help="directory for frame_NNNN.png")
    parser.add_argument("--frames", help="cache frames a..b (default: all), or a single frame")
    parser.add_argument("--size", default="960x540", help="WxH pixels (default 960x540)")
    parser.add_argument("--samples", type=int, default=32, help="Cycles samples (default 32)")
    parser.add_argument("--smoke", action="store_true", help="also render the smoke volume")
    parser.add_argument("--denoise", action="store_true", help="denoise, when the build has OIDN")
    args = parser.parse_args(argv)
    try:
        w, h = args.size.lower().split("x")
        args.width, args.height = int(w), int(h)
    except ValueError:
        parser.error(f"--size: expected WxH such as 960x540, got {args.size!r}")
    if args.width < 1 or args.height < 1:
        parser.error("--size: width and height must be positive")
    if args.samples < 1:
        parser.error("--samples: must be at least 1")
    args.frame_range = None
    if args.frames:
        try:
            lo, _, hi = args.frames.partition("..")
            args.frame_range = (int(lo), int(hi or lo))
        except ValueError:
            parser.error(f"--frames: expected a..b such as 1..24, got {args.frames!r}")
        if args.frame_range[1] < args.frame_range[0]:
            parser.error("--frames: b must not be before a")
    return args


def _script_args():
    """sys.argv minus the program: Blender's whole command line under blender (parse_args
    keeps what follows "--"), the script's arguments under python."""
    if "--" in sys.argv:
        return sys.argv
    if sys.argv and sys.argv[0].endswith(".py"):
        return sys.argv[1:]
    return []


def _look_at(obj, target):
    from mathutils import Vector

    direction = Vector(target) - obj.location
    obj.rotation_euler = direction.to_track_quat("-Z", "Y").to_euler()


def frame_camera(scene, bounds, width, height):
    """Camera in front of the bounds (looking +Y, a little from above) fitting them in view."""
    from mathutils import Vector

    lo, hi = Vector(bounds.min), Vector(bounds.max)
    center = (lo + hi) * 0.5
    radius = max((hi - lo).length * 0.5, 0.05)
    cam_data = bpy.data.cameras.new("wisp_camera")
    cam_data.lens_unit = "FOV"
    cam_data.angle = math.radians(40.0)
    cam_data.sensor_fit = "AUTO"  # the angle spans the longer side of the image
    short_fov = 2.0 * math.atan(math.tan(cam_data.angle / 2.0) * min(width, height) / max(width, height))
    distance = radius / math.sin(short_fov / 2.0) * 1.05
    direction = Vector((0.0, -1.0, 0.25)).normalized()
    cam = bpy.data.objects.new("wisp_camera", cam_data)
    cam.location = center + direction * distance
    _look_at(cam, center)
    cam_data.clip_start = max(1e-3, (distance - radius) * 0.1)
    cam_data.clip_end = distance + radius * 4.0
    scene.collection.objects.link(cam)
    scene.camera = cam
    return cam


def add_lights(scene):
    sun_data = bpy.data.lights.new("wisp_sun", "SUN")
    sun_data.energy = 3.0
    sun = bpy.data.objects.new("wisp_sun", sun_data)
    sun.rotation_euler = (math.radians(50.0), 0.0, math.radians(20.0))
    scene.collection.objects.link(sun)
    world = bpy.data.worlds.new("wisp_world")
    if world.node_tree is None or bpy.app.version < (5, 0, 0):
        world.use_nodes = True
    bg = next(n for n in world.node_tree.nodes if n.bl_idname == "ShaderNodeBackground")
    bg.inputs["Color"].default_value = BACKGROUND + (1.0,)
    bg.inputs["Strength"].default_value = 1.0
    scene.world = world


def setup_render(scene, width, height, samples, denoise):
    scene.render.engine = "CYCLES"
    scene.cycles.device = "CPU"
    scene.cycles.samples = samples
    # Debian's 3.4 build has no OpenImageDenoise: Cycles renders nothing if asked to denoise.
    has_oidn = getattr(bpy.app.build_options, "openimagedenoise", False)
    scene.cycles.use_denoising = bool(denoise and has_oidn)
    if hasattr(scene.cycles, "use_preview_denoising"):
        scene.cycles.use_preview_denoising = False
    scene.render.resolution_x = width
    scene.render.resolution_y = height
    scene.render.resolution_percentage = 100
    scene.render.film_transparent = False
    scene.render.image_settings.file_format = "PNG"
    scene.render.image_settings.color_mode = "RGB"
    # Standard keeps the world colour and the particles' colours as they are (no filmic curve).
    scene.view_settings.view_transform = "Standard"
    scene.view_settings.look = "None"
    scene.view_settings.exposure = 0.0
    scene.view_settings.gamma = 1.0


def main(argv=None):
    """Render the frames; returns the process exit code."""
    args = parse_args(_script_args() if argv is None else argv)
    addon = _addon_after_reset()
    try:
        return _render(addon, args)
    finally:
        # bpy 4.5 as a Python module hangs at interpreter exit while a frame_change_pre
        # handler is still registered: leave nothing behind.
        addon.unregister()


def _render(addon, args):
    cache, build = addon.cache, addon.build
    scene = bpy.context.scene
    try:
        manifest = cache.load_manifest(args.cache)
        obj = build.import_cache(bpy.context, args.cache, smoke=args.smoke)
    except cache.CacheError as err:
        print(f"render.py: {err}", file=sys.stderr)
        return 2
    first, last = args.frame_range or (manifest.frame_start, manifest.frame_end)
    if first < manifest.frame_start or last > manifest.frame_end:
        print(
            f"render.py: --frames {first}..{last} is outside the cache's "
            f"{manifest.frame_start}..{manifest.frame_end}",
            file=sys.stderr,
        )
        return 2
    frame_camera(scene, _bounds(cache, manifest), args.width, args.height)
    add_lights(scene)
    setup_render(scene, args.width, args.height, args.samples, args.denoise)

    out_dir = os.path.abspath(args.out)
    os.makedirs(out_dir, exist_ok=True)
    for frame in range(first, last + 1):
        scene.frame_set(frame + obj.wisp.frame_offset)
        if obj.wisp.last_error:
            print(f"render.py: frame {frame}: {obj.wisp.last_error}", file=sys.stderr)
            return 2
        scene.render.filepath = os.path.join(out_dir, "frame_%04d.png" % frame)
        bpy.ops.render.render(write_still=True)
        print(f"render.py: wrote {scene.render.filepath}")
    return 0


def _addon_after_reset():
    """Start from an empty scene, then load and register the addon with its submodules."""
    import importlib

    bpy.ops.wm.read_factory_settings(use_empty=True)
    addon = _addon()
    for name in ("cache", "build"):
        importlib.import_module(addon.__name__ + "." + name)
    return addon


def _bounds(cache, manifest):
    """The manifest's overall bounds in Blender axes, else those of its frames."""
    if manifest.bounds is not None:
        return manifest.bounds.to_z_up()
    boxes = [f.bounds for f in manifest.frames if f.bounds is not None]
    if boxes:
        lo = tuple(min(b.min[i] for b in boxes) for i in range(3))
        hi = tuple(max(b.max[i] for b in boxes) for i in range(3))
        return cache.Bounds(lo, hi).to_z_up()
    data = cache.read_frame(manifest, manifest.frame_start)
    if data.count == 0:
        return cache.Bounds((-1.0, -1.0, -1.0), (1.0, 1.0, 1.0))
    p = data.to_z_up().positions
    return cache.Bounds(tuple(p.min(axis=0).tolist()), tuple(p.max(axis=0).tolist()))


if __name__ == "__main__":
    sys.exit(main())
