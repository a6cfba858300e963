"""Properties > Scene > wisp Shot: the groups and keyframes of ``Scene.wisp_setup``, Export, Simulate."""

import textwrap

import bpy

from .shot_ops import WISP_OT_export_scene, WISP_OT_shot_add, WISP_OT_shot_remove, WISP_OT_simulate

# What each keyframe kind shows besides the fields every kind has.
_KIND_FIELDS = {
    "POSITION": ("target", "assignment", "hold_frames"),
    "BOUNDARY": ("target", "fill", "sampling", "assignment", "hold_frames"),
    "DENSITY": ("target", "fill", "source", "hold_frames"),
    "COLOR": ("color_to",),
    "ALPHA": ("alpha_to",),
    "RADIUS": ("radius_to",),
}
_PLAUSIBILITY_FIELDS = (
    "attempts",
    "lookahead",
    "accept",
    "sigma_d",
    "plausibility_k",
    "plausibility_c",
    "plausibility_target",
)


class WISP_UL_groups(bpy.types.UIList):
    def draw_item(
        self, _context, layout, _data, item, _icon, _active_data, _active_prop, _index=0, _flt_flag=0
    ):
        row = layout.row(align=True)
        row.prop(item, "name", text="", emboss=False, icon="PARTICLES")
        size = (
            f"{item.emission_rate:g}/s" if item.use_emission and item.emission_rate > 0 else item.count
        )
        row.label(text=f"{size}  {item.emitter.name if item.emitter else '(no emitter)'}")


class WISP_UL_keyframes(bpy.types.UIList):
    def draw_item(
        self, _context, layout, _data, item, _icon, _active_data, _active_prop, _index=0, _flt_flag=0
    ):
        layout.label(
            text=f"{item.kind.title()} {item.group}  {item.frame_start}-{item.frame_end}",
            icon="KEYFRAME",
        )


def _list(layout, settings, which, ui_list, collection, index):
    row = layout.row()
    row.template_list(ui_list.__name__, "", settings, collection, settings, index, rows=3)
    col = row.column(align=True)
    col.operator(WISP_OT_shot_add.bl_idname, icon="ADD", text="").which = which
    col.operator(WISP_OT_shot_remove.bl_idname, icon="REMOVE", text="").which = which


def _draw_group(layout, g):
    layout.use_property_split, layout.use_property_decorate = True, False
    row = layout.row()
    row.active = not (g.use_emission and g.emission_rate > 0)  # a rate makes the count
    row.prop(g, "count")
    for name in ("emitter", "fill", "color", "radius", "velocity", "velocity_jitter"):
        layout.prop(g, name)
    layout.prop(g, "use_emission")
    if g.use_emission:
        col = layout.column(align=True)
        for name in ("emission_frame_start", "emission_frame_end", "emission_rate"):
            col.prop(g, name)
    layout.prop(g, "use_lifetime")
    if g.use_lifetime:
        col = layout.column(align=True)
        col.prop(g, "lifetime_frames")
        col.prop(g, "lifetime_jitter_frames")


def _draw_keyframe(layout, settings, k):
    layout.use_property_split, layout.use_property_decorate = True, False
    layout.prop(k, "kind")
    layout.prop_search(k, "group", settings, "groups")
    col = layout.column(align=True)
    col.prop(k, "frame_start")
    col.prop(k, "frame_end")
    for name in _KIND_FIELDS[k.kind] + ("scaling", "randomness", "select_fraction"):
        layout.prop(k, name)
    if k.kind in ("POSITION", "BOUNDARY", "DENSITY"):
        layout.prop(k, "use_plausibility")
        if k.use_plausibility:
            box = layout.box()
            for name in _PLAUSIBILITY_FIELDS:
                box.prop(k, name)


def _draw_message(layout, text, alert):
    box = layout.box()
    box.alert = alert
    lines = textwrap.wrap(text, 48) or [""]
    box.label(text=lines[0], icon="ERROR" if alert else "INFO")
    for line in lines[1:]:
        box.label(text=line)


class WISP_PT_shot(bpy.types.Panel):
    bl_label = "wisp Shot"
    bl_idname = "WISP_PT_shot"
    bl_space_type = "PROPERTIES"
    bl_region_type = "WINDOW"
    bl_context = "scene"

    def draw(self, context):
        layout = self.layout
        scene = context.scene
        settings = scene.wisp_setup
        row = layout.row(align=True)
        row.prop(settings, "seed")
        row.prop(settings, "substeps")
        fps = scene.render.fps / scene.render.fps_base
        layout.label(
            text=f"Frames {scene.frame_start}-{scene.frame_end} at {fps:g} fps (scene)", icon="TIME"
        )
        layout.label(text="Groups")
        _list(layout, settings, "GROUPS", WISP_UL_groups, "groups", "active_group")
        if 0 <= settings.active_group < len(settings.groups):
            _draw_group(layout.box(), settings.groups[settings.active_group])
        layout.label(text="Keyframes")
        _list(layout, settings, "KEYFRAMES", WISP_UL_keyframes, "keyframes", "active_keyframe")
        if 0 <= settings.active_keyframe < len(settings.keyframes):
            _draw_keyframe(layout.box(), settings, settings.keyframes[settings.active_keyframe])
        layout.label(
            text="Forces: gravity, force fields, Collision modifiers of the scene", icon="FORCE_WIND"
        )
        row = layout.row(align=True)
        row.operator(WISP_OT_export_scene.bl_idname, icon="EXPORT", text="Export Scene")
        row.operator(WISP_OT_simulate.bl_idname, icon="PLAY", text="Simulate")
        if settings.last_error:
            _draw_message(layout, settings.last_error, True)
        elif settings.status:
            _draw_message(layout, settings.status, False)


_CLASSES = (WISP_UL_groups, WISP_UL_keyframes, WISP_PT_shot)


def register():
    for cls in _CLASSES:
        bpy.utils.register_class(cls)


def unregister():
    for cls in reversed(_CLASSES):
        bpy.utils.unregister_class(cls)
