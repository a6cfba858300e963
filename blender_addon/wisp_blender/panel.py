"""3D View > Sidebar > wisp: settings of the selected wisp cache."""

import os
import textwrap

import bpy

from .operators import WISP_OT_import_cache, WISP_OT_reload, wisp_points_object


class WISP_PT_cache(bpy.types.Panel):
    bl_label = "wisp"
    bl_idname = "WISP_PT_cache"
    bl_space_type = "VIEW_3D"
    bl_region_type = "UI"
    bl_category = "wisp"

    def draw(self, context):
        layout = self.layout
        obj = wisp_points_object(context)
        if obj is None:
            layout.label(text="Select a wisp points or smoke object")
            layout.operator(WISP_OT_import_cache.bl_idname, icon="IMPORT")
            return
        settings = obj.wisp
        col = layout.column()
        manifest = bpy.path.abspath(settings.cache_path)
        col.label(text=os.path.basename(os.path.dirname(manifest)), icon="PARTICLES")
        col.label(text=f"Cache frame {settings.loaded_frame}, {len(obj.data.vertices)} points")
        if settings.last_error:
            box = layout.box()
            box.alert = True
            # Messages start with a full path: show the file name and wrap the rest.
            path, sep, reason = settings.last_error.partition(": ")
            lines = textwrap.wrap(os.path.basename(path) + sep + reason, 24) or [""]
            box.label(text=lines[0], icon="ERROR")
            for line in lines[1:]:
                box.label(text=line)
        layout.prop(settings, "radius_scale")
        layout.prop(settings, "color_source")
        if settings.color_source == "SINGLE":
            layout.prop(settings, "single_color")
        layout.prop(settings, "frame_offset")
        layout.prop(settings, "instance_object")
        if settings.instance_object is not None:
            layout.prop(settings, "instance_scale")
        if settings.smoke_object is not None:
            layout.prop(settings, "smoke_density")
            if settings.smoke_object.type != "VOLUME":
                layout.prop(settings, "smoke_radius")
        layout.operator(WISP_OT_reload.bl_idname, icon="FILE_REFRESH", text="Reload")


def register():
    bpy.utils.register_class(WISP_PT_cache)


def unregister():
    bpy.utils.unregister_class(WISP_PT_cache)
