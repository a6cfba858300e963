"""File > Import > wisp cache, and Reload."""

import os

import bpy
from bpy.props import BoolProperty, FloatProperty, StringProperty
from bpy_extras.io_utils import ImportHelper

from . import cache


class WISP_OT_import_cache(bpy.types.Operator, ImportHelper):
    """Import a wisp particle cache (its manifest.json) as points, optionally with smoke"""

    bl_idname = "wisp.import_cache"
    bl_label = "Import wisp Cache"
    bl_options = {"REGISTER", "UNDO"}

    filename_ext = ".json"
    filter_glob: StringProperty(default="manifest.json;*.json", options={"HIDDEN"})
    smoke: BoolProperty(
        name="Smoke",
        description="Also make a smoke volume: the cache's VDB density grids when it has "
        "them, else Geometry Nodes Points to Volume",
        default=False,
    )
    # Operators cannot hold object pointers: the object is named (picked from bpy.data.objects).
    instance_object: StringProperty(
        name="Instance Object",
        description="Instance this object on every point, rotated by the cache's orientation "
        "and scaled by radius x Instance Scale (Geometry Nodes Instance on Points); empty: points",
        default="",
    )
    instance_scale: FloatProperty(
        name="Instance Scale",
        description="Each instance is the object scaled by its particle's radius x this",
        default=1.0,
        min=0.0,
        soft_max=10.0,
    )

    def draw(self, _context):
        layout = self.layout
        layout.prop(self, "smoke")
        layout.prop_search(self, "instance_object", bpy.data, "objects")
        if self.instance_object:
            layout.prop(self, "instance_scale")

    def execute(self, context):
        from . import build

        path = self.filepath
        if not path:
            self.report({"ERROR"}, "wisp: no manifest.json chosen")
            return {"CANCELLED"}
        instance = None
        if self.instance_object:
            instance = bpy.data.objects.get(self.instance_object)
            if instance is None:
                self.report({"ERROR"}, f"wisp: instance_object: no object named {self.instance_object!r}")
                return {"CANCELLED"}
        try:
            obj = build.import_cache(
                context, path, smoke=self.smoke, instance_object=instance, instance_scale=self.instance_scale
            )
        except cache.CacheError as err:
            self.report({"ERROR"}, f"wisp: {err}")
            return {"CANCELLED"}
        manifest = cache.load_manifest(obj.wisp.cache_path)
        self.report(
            {"INFO"},
            f"wisp: imported {manifest.name} ({manifest.frame_start}..{manifest.frame_end}, "
            f"{manifest.particle_count} particles)",
        )
        return {"FINISHED"}


def wisp_points_object(context):
    """The points object the panel and Reload act on: the active one or its source."""
    obj = context.active_object
    if obj is None:
        return None
    settings = getattr(obj, "wisp", None)
    if settings is None:
        return None
    if settings.role == "SMOKE":
        return settings.source_object
    return obj if settings.role == "POINTS" else None


class WISP_OT_reload(bpy.types.Operator):
    """Re-read the cache's manifest and the current frame (after re-running wisp)"""

    bl_idname = "wisp.reload"
    bl_label = "Reload wisp Cache"
    bl_options = {"REGISTER"}

    @classmethod
    def poll(cls, context):
        return wisp_points_object(context) is not None

    def execute(self, context):
        from . import build, handlers

        obj = wisp_points_object(context)
        handlers.forget_manifests()
        try:
            manifest = handlers.manifest_for(obj.wisp.cache_path)
        except cache.CacheError as err:
            self.report({"ERROR"}, f"wisp: {err}")
            return {"CANCELLED"}
        build.apply_scene_settings(context.scene, manifest)
        build.apply_instance(obj)
        if not handlers.refresh_object(obj, context.scene, force=True):
            self.report({"ERROR"}, f"wisp: {obj.wisp.last_error}")
            return {"CANCELLED"}
        self.report({"INFO"}, f"wisp: reloaded {os.path.basename(manifest.directory)}")
        return {"FINISHED"}


def _menu_import(self, _context):
    self.layout.operator(WISP_OT_import_cache.bl_idname, text="wisp cache (manifest.json)")


_CLASSES = (WISP_OT_import_cache, WISP_OT_reload)


def register():
    for cls in _CLASSES:
        bpy.utils.register_class(cls)
    bpy.types.TOPBAR_MT_file_import.append(_menu_import)


def unregister():
    bpy.types.TOPBAR_MT_file_import.remove(_menu_import)
    for cls in reversed(_CLASSES):
        bpy.utils.unregister_class(cls)
