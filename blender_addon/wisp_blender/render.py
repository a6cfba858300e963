"""Render a wisp cache with Cycles (CPU) to frame_NNNN.png.

    blender -b --factory-startup --python-exit-code 1 -P render.py -- \\
        --cache DIR --out DIR [--frames a..b] [--size WxH] [--samples n] \\
        [--look points|sand|smoke|glow] [--eye X,Y,Z --look-at X,Y,Z] [--fov DEG] \\
        [--camera-from FILE.blend[:OBJECT]] [--motion-blur SHUTTER]
    python render.py --cache DIR --out DIR ...        (a Python where `import bpy` works)

Imports the cache through the addon (this file's package) and renders every frame through one
camera: --eye/--look-at/--fov (wisp space, +Y up; `wisp render` always passes the camera it
chose), a camera from a .blend, or one framing the keyframes' targets (the manifest's
target_bounds, else its bounds) to 70 % of the picture. A sun, a sky light that the camera does
not see, and a shadow-catching ground when the cache has a floor. Writes one PNG per cache
frame, named after the cache frame. Exit code 0 on success, 2 for bad arguments or an
unreadable cache.
"""

import argparse
import importlib
import math
import os
import sys

import bpy

_HERE = os.path.dirname(os.path.abspath(__file__))

BACKGROUND = (0.05, 0.05, 0.05)
"""World colour camera rays see (linear); with the Standard view transform it is what empty
pixels show."""

SKY = (0.35, 0.38, 0.45)
"""World light on the particles (linear): the sky the camera does not see."""

LOOKS = ("points", "sand", "smoke", "glow")

FILL = 0.7
"""Fraction of the picture's width or height a framed box spans (as wisp's Camera::framing)."""


def _vec3(text):
    try:
        x, y, z = (float(t) for t in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected X,Y,Z, got {text!r}") from None
    if not all(math.isfinite(v) for v in (x, y, z)):
        raise argparse.ArgumentTypeError(f"expected finite numbers, got {text!r}")
    return (x, y, z)


def _z_up(p):
    """wisp (+Y up) to Blender (+Z up): (x, y, z) -> (x, -z, y)."""
    return (p[0], -p[2], p[1])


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
    parser.add_argument("--look", choices=LOOKS, default="points", help="how particles look")
    parser.add_argument("--smoke", action="store_true", help="the same as --look smoke")
    parser.add_argument("--eye", type=_vec3, help="camera position X,Y,Z (wisp space, +Y up)")
    parser.add_argument("--look-at", type=_vec3, help="the point at the picture's centre X,Y,Z")
    parser.add_argument("--fov", type=float, default=40.0, help="horizontal field of view, degrees")
    parser.add_argument("--camera-from", help="FILE.blend[:OBJECT]: a camera placed in Blender")
    parser.add_argument("--motion-blur", type=float, help="shutter in frames (velocity motion blur)")
    parser.add_argument("--smoke-radius", type=float, help="puff radius, m (default: from the manifest)")
    parser.add_argument("--smoke-extinction", type=float, help="VDB smoke: extinction per particle/m3")
    parser.add_argument("--denoise", action="store_true", help="denoise, when the build has OIDN")
    args = parser.parse_args(argv)
    if args.smoke:
        args.look = "smoke"
    if (args.eye is None) != (args.look_at is None):
        parser.error("--eye and --look-at go together")
    if args.camera_from and args.eye is not None:
        parser.error("--camera-from and --eye exclude each other")
    if not 0.0 < args.fov < 180.0:
        parser.error("--fov: must be between 0 and 180 degrees")
    if args.motion_blur is not None and not args.motion_blur > 0.0:
        parser.error("--motion-blur: the shutter must be positive")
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


def framing(lo, hi, fov, aspect):
    """(eye, look_at) in wisp space: in front of the box and a little above it, where its
    projection spans FILL of the picture's width or height (wisp's Camera::framing)."""
    from mathutils import Vector

    lo, hi = Vector(lo), Vector(hi)
    c = (lo + hi) * 0.5
    half = Vector([max((h - l) * 0.5, 1e-3) for l, h in zip(lo, hi)])
    toward_eye = Vector((0.0, 0.25, 1.0)).normalized()
    forward = -toward_eye
    right = forward.cross(Vector((0.0, 1.0, 0.0))).normalized()
    up = right.cross(forward)
    tan_h = math.tan(math.radians(fov) / 2.0) * FILL
    tan_v = tan_h / aspect
    dist = half.length * 1.05
    for i in range(8):
        rel = Vector([half[k] * (1.0 if i >> k & 1 else -1.0) for k in range(3)])
        z = rel.dot(forward)
        dist = max(dist, abs(rel.dot(right)) / tan_h - z, abs(rel.dot(up)) / tan_v - z)
    return tuple(c + toward_eye * dist), tuple(c)


def place_camera(scene, eye, look_at, fov):
    """A camera at ``eye`` looking at ``look_at`` (Blender space), ``fov`` degrees wide."""
    from mathutils import Vector

    cam_data = bpy.data.cameras.new("wisp_camera")
    cam_data.lens_unit = "FOV"
    cam_data.sensor_fit = "HORIZONTAL"  # the angle is the picture's width, as in POV-Ray
    cam_data.angle = math.radians(fov)
    cam = bpy.data.objects.new("wisp_camera", cam_data)
    cam.location = Vector(eye)
    _look_at(cam, look_at)
    distance = (Vector(look_at) - Vector(eye)).length
    cam_data.clip_start = max(1e-4, distance * 1e-3)
    cam_data.clip_end = distance * 1e3
    scene.collection.objects.link(cam)
    scene.camera = cam
    return cam


def camera_from_blend(scene, spec):
    """Append the camera ``FILE.blend[:OBJECT]`` (OBJECT, or the file's only camera)."""
    path, name = spec, None
    if ".blend:" in spec:
        path, _, name = spec.rpartition(":")
    if not os.path.isfile(path):
        raise ValueError(f"--camera-from {spec}: {path} is not a file")
    with bpy.data.libraries.load(path, link=False) as (src, dst):
        available = list(src.objects)
        if name is not None and name not in available:
            raise ValueError(f"--camera-from {spec}: {path} has no object {name!r} ({', '.join(available)})")
        dst.objects = [name] if name is not None else available
    loaded = [o for o in dst.objects if o is not None]
    cameras = [o for o in loaded if o.type == "CAMERA"]
    for other in loaded:
        if other not in cameras:
            bpy.data.objects.remove(other)
    if len(cameras) != 1:
        for c in cameras:
            bpy.data.objects.remove(c)
        what = "is not a camera" if name is not None else f"holds {len(cameras)} cameras: name one as FILE.blend:OBJECT"
        raise ValueError(f"--camera-from {spec}: {name or path} {what}")
    cam = cameras[0]
    scene.collection.objects.link(cam)
    scene.camera = cam
    return cam


def add_lights(scene, manifest, framed):
    """A sun, a sky light the camera does not see, and a shadow-catching ground at the floor."""
    sun_data = bpy.data.lights.new("wisp_sun", "SUN")
    sun_data.energy = 3.0
    sun = bpy.data.objects.new("wisp_sun", sun_data)
    sun.rotation_euler = (math.radians(50.0), 0.0, math.radians(20.0))
    scene.collection.objects.link(sun)
    world = bpy.data.worlds.new("wisp_world")
    if world.node_tree is None or bpy.app.version < (5, 0, 0):
        world.use_nodes = True
    nodes, links = world.node_tree.nodes, world.node_tree.links
    seen = next(n for n in nodes if n.bl_idname == "ShaderNodeBackground")
    seen.inputs["Color"].default_value = BACKGROUND + (1.0,)
    sky = nodes.new("ShaderNodeBackground")
    sky.inputs["Color"].default_value = SKY + (1.0,)
    path = nodes.new("ShaderNodeLightPath")
    mix = nodes.new("ShaderNodeMixShader")
    out = next(n for n in nodes if n.bl_idname == "ShaderNodeOutputWorld")
    links.new(path.outputs["Is Camera Ray"], mix.inputs[0])
    links.new(sky.outputs["Background"], mix.inputs[1])
    links.new(seen.outputs["Background"], mix.inputs[2])
    links.new(mix.outputs[0], out.inputs["Surface"])
    scene.world = world
    if manifest.floor is not None and framed is not None:
        size = max(max(hi - lo for lo, hi in zip(framed.min, framed.max)), 1.0) * 40.0
        bpy.ops.mesh.primitive_plane_add(size=size, location=(framed.center[0], -framed.center[2], manifest.floor))
        ground = bpy.context.active_object
        ground.name = "wisp_ground"
        ground.is_shadow_catcher = True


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
        obj = build.import_cache(bpy.context, args.cache, smoke=args.look == "smoke")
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
    framed = build.framed_bounds(manifest) or _bounds(cache, manifest)
    try:
        _camera(scene, args, framed)
    except ValueError as err:
        print(f"render.py: {err}", file=sys.stderr)
        return 2
    if manifest.instance is not None:
        instance_cache_mesh(addon, obj, manifest)
    apply_look(build, obj, args)
    add_lights(scene, manifest, framed)
    setup_render(scene, args.width, args.height, args.samples, args.denoise)
    if args.motion_blur is not None:
        # Cycles blurs the points by their velocity attribute (filled from the cache).
        scene.render.use_motion_blur = True
        scene.render.motion_blur_shutter = args.motion_blur

    out_dir = os.path.abspath(args.out)
    os.makedirs(out_dir, exist_ok=True)
    for frame in range(first, last + 1):
        scene.frame_set(frame + obj.wisp.frame_offset)
        if obj.wisp.last_error:
            print(f"render.py: frame {frame}: {obj.wisp.last_error}", file=sys.stderr)
            return 2
        scene.render.filepath = os.path.join(out_dir, "frame_%04d.png" % frame)
        bpy.ops.render.render(write_still=True)
        print(f"render.py: wrote {scene.render.filepath}", flush=True)
    return 0


def _camera(scene, args, framed):
    """The one camera of the render: from a .blend, --eye/--look-at, or framing ``framed``."""
    if args.camera_from:
        return camera_from_blend(scene, args.camera_from)
    if args.eye is not None:
        eye, at = args.eye, args.look_at
    else:
        eye, at = framing(framed.min, framed.max, args.fov, args.width / args.height)
    return place_camera(scene, _z_up(eye), _z_up(at), args.fov)


def instance_cache_mesh(addon, obj, manifest):
    """An instanced cache renders as copies of its own instance mesh (read from its first
    frame with particles), coloured by each particle's ``Cd`` and hidden itself."""
    glb = importlib.import_module(addon.__name__ + ".glb")
    frame = next((f.frame for f in manifest.frames if f.count), None)
    if frame is None:
        return
    positions, triangles = glb.read_instance_mesh(manifest.frame_path(frame))
    mesh = bpy.data.meshes.new(obj.name + "_instance")
    mesh.from_pydata([_z_up(p) for p in positions.tolist()], [], triangles.tolist())
    mesh.update()
    mat = bpy.data.materials.new(obj.name + "_instance")
    mat.use_nodes = True
    nodes, links = mat.node_tree.nodes, mat.node_tree.links
    bsdf = next(n for n in nodes if n.bl_idname == "ShaderNodeBsdfPrincipled")
    bsdf.inputs["Roughness"].default_value = 0.45
    cd = nodes.new("ShaderNodeAttribute")
    cd.attribute_type = "INSTANCER"
    cd.attribute_name = "Cd"
    links.new(cd.outputs["Color"], bsdf.inputs["Base Color"])
    mesh.materials.append(mat)
    proto = bpy.data.objects.new(obj.name + "_instance", mesh)
    obj.users_collection[0].objects.link(proto)
    proto.hide_render = True
    proto.hide_viewport = True
    obj.wisp.instance_object = proto  # its update callback builds the instancing modifier


def apply_look(build, obj, args):
    """Points keep the addon's material; sand is matte; glow emits the particles' colours;
    smoke renders only the volume, normalised (wisp render passes its scale)."""
    mat = build._points_material_of(obj)
    nodes = mat.node_tree.nodes if mat is not None and mat.node_tree is not None else None
    bsdf = nodes.get("wisp_bsdf") if nodes is not None else None
    if args.look == "sand" and bsdf is not None:
        bsdf.inputs["Roughness"].default_value = 1.0
        for name in ("Specular", "Specular IOR Level"):
            if name in bsdf.inputs:
                bsdf.inputs[name].default_value = 0.0
    elif args.look == "glow" and bsdf is not None:
        emit = nodes.new("ShaderNodeEmission")
        emit.inputs["Strength"].default_value = 3.0
        links = mat.node_tree.links
        links.new(nodes["wisp_cd"].outputs["Color"], emit.inputs["Color"])
        out = next(n for n in nodes if n.bl_idname == "ShaderNodeOutputMaterial")
        links.new(emit.outputs["Emission"], out.inputs["Surface"])
        obj.visible_shadow = False
    elif args.look == "smoke":
        obj.hide_render = True
        if args.smoke_radius is not None:
            obj.wisp.smoke_radius = args.smoke_radius
            build.apply_radius_scale(obj)
            smoke = obj.wisp.smoke_object
            if smoke is not None and smoke.type != "VOLUME":
                build.set_density_scale(obj, build.PUFF_DEPTH / (2.0 * args.smoke_radius))
        smoke = obj.wisp.smoke_object
        if args.smoke_extinction is not None and smoke is not None and smoke.type == "VOLUME":
            build.set_density_scale(obj, args.smoke_extinction)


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
