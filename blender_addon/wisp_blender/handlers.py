"""The frame-change handler: refills each wisp points mesh with its cache's frame.

A frame that cannot be read (missing, truncated, corrupt) is reported in the status bar and
the console and leaves the previous frame on screen; it never raises out of the handler.
"""

import os

import bpy
import numpy as np
from bpy.app.handlers import persistent

from . import cache

# manifest.json path -> (mtime_ns, size, Manifest): re-read only when the file changes.
_manifests = {}


def manifest_for(path):
    """The cache's manifest, read once and again only when manifest.json changes."""
    path = os.path.abspath(bpy.path.abspath(path))
    if os.path.isdir(path):
        path = os.path.join(path, "manifest.json")
    try:
        st = os.stat(path)
        key = (st.st_mtime_ns, st.st_size)
    except OSError:
        key = None
    hit = _manifests.get(path)
    if hit is not None and key is not None and hit[0] == key:
        return hit[1]
    manifest = cache.load_manifest(path)
    if key is not None:
        _manifests[path] = (key, manifest)
    return manifest


def forget_manifests():
    """Drop every remembered manifest (the Reload operator)."""
    _manifests.clear()


def cache_frame_for(manifest, scene_frame, offset):
    """The cache frame shown at ``scene_frame``: F - offset, held at the ends of the cache."""
    return min(max(scene_frame - offset, manifest.frame_start), manifest.frame_end)


def refresh_object(obj, scene, force=False):
    """Load the cache frame for the scene's current frame into ``obj``'s mesh.

    Returns True when the mesh holds that frame afterwards, False after a reported error.
    """
    settings = obj.wisp
    try:
        manifest = manifest_for(settings.cache_path)
        frame = cache_frame_for(manifest, scene.frame_current, settings.frame_offset)
        if not force and frame == settings.loaded_frame:
            return True
        data = cache.read_frame(manifest, frame).to_z_up()
    except cache.CacheError as err:
        _report(obj, str(err))
        return False
    fill_mesh(obj.data, data, settings.default_radius)
    if settings.smoke_object is not None:
        from . import build

        build.apply_smoke_color(obj, data.colors)
    settings.loaded_frame = frame
    if settings.last_error:
        settings.last_error = ""
        _status(None)
    return True


def orientation_attribute():
    """(name, data type) of the per-point orientation, as this Blender's Instance on Points
    takes it: a QUATERNION ``orientation`` where attributes have that type (4.0+), else an
    Euler XYZ ``rotation`` (FLOAT_VECTOR, radians; Blender 3.x)."""
    types = bpy.types.Attribute.bl_rna.properties["data_type"].enum_items.keys()
    return ("orientation", "QUATERNION") if "QUATERNION" in types else ("rotation", "FLOAT_VECTOR")


def fill_mesh(mesh, data, default_radius):
    """Make ``mesh`` hold exactly the particles of ``data`` (+Z up) as loose vertices with
    POINT attributes Cd, pscale, velocity and id, and the orientation when the cache has it."""
    n = data.count
    if len(mesh.vertices) != n or len(mesh.edges) or len(mesh.polygons):
        mesh.clear_geometry()
        mesh.vertices.add(n)
    mesh.vertices.foreach_set("co", np.ascontiguousarray(data.positions, np.float32).ravel())

    radius = data.radius if data.radius is not None else np.full(n, default_radius, np.float32)
    velocity = data.velocities if data.velocities is not None else np.zeros((n, 3), np.float32)
    # INT attributes are 32-bit: ids at or above 2**31 (u16x2 caches only) wrap around.
    ids = data.ids if data.ids is not None else np.arange(n, dtype=np.int64)
    ids = (ids & 0xFFFFFFFF).astype(np.uint32).view(np.int32)

    _set_attribute(mesh, "Cd", "FLOAT_COLOR", "color", data.colors)
    _set_attribute(mesh, "pscale", "FLOAT", "value", radius)
    _set_attribute(mesh, "velocity", "FLOAT_VECTOR", "vector", velocity)
    _set_attribute(mesh, "id", "INT", "value", ids)
    if data.orientations is not None:
        name, data_type = orientation_attribute()
        if data_type == "QUATERNION":  # Blender stores w, x, y, z
            _set_attribute(mesh, name, data_type, "value", data.orientations[:, [3, 0, 1, 2]])
        else:
            _set_attribute(mesh, name, data_type, "vector", cache.quat_to_euler_xyz(data.orientations))
    mesh.update()


def _set_attribute(mesh, name, data_type, key, values):
    attr = mesh.attributes.get(name)
    if attr is not None and (attr.data_type != data_type or attr.domain != "POINT"):
        mesh.attributes.remove(attr)
        attr = None
    if attr is None:
        attr = mesh.attributes.new(name, data_type, "POINT")
    dtype = np.int32 if data_type == "INT" else np.float32
    attr.data.foreach_set(key, np.ascontiguousarray(values, dtype).ravel())


def _report(obj, message):
    """Console + status bar, once per distinct message (the handler runs every frame)."""
    settings = obj.wisp
    if settings.last_error != message:
        settings.last_error = message
        print(f"wisp: {obj.name}: {message}")
    _status(f"wisp: {message}")


def _status(text):
    # No status bar in background mode: the console line is the report there.
    context = bpy.context
    workspace = getattr(context, "workspace", None)
    if workspace is None or bpy.app.background:
        return
    try:
        workspace.status_text_set(text)
    except (RuntimeError, TypeError):
        pass


@persistent
def wisp_on_frame_change(scene, *_args):
    """frame_change_pre: refill every wisp points object of ``scene``."""
    for obj in scene.objects:
        settings = getattr(obj, "wisp", None)
        if settings is not None and settings.role == "POINTS" and obj.type == "MESH":
            refresh_object(obj, scene)


def _remove_handler():
    # Match by name so a reloaded module's older function object is removed as well.
    handlers = bpy.app.handlers.frame_change_pre
    for fn in list(handlers):
        if getattr(fn, "__name__", "") == wisp_on_frame_change.__name__:
            handlers.remove(fn)


def register():
    _remove_handler()
    bpy.app.handlers.frame_change_pre.append(wisp_on_frame_change)


def unregister():
    _remove_handler()
    forget_manifests()
