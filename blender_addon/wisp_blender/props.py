"""Per-object settings of an imported wisp cache (``Object.wisp``), edited in the sidebar panel."""

import bpy
from bpy.props import (
    EnumProperty,
    FloatProperty,
    FloatVectorProperty,
    IntProperty,
    PointerProperty,
    StringProperty,
)


def _points_object(settings):
    """The points object owning ``settings`` (settings.id_data is the object)."""
    return settings.id_data


def _update_radius(settings, _context):
    from . import build

    build.apply_radius_scale(_points_object(settings))


def _update_color(settings, _context):
    from . import build

    build.apply_color_source(_points_object(settings))


def _update_density(settings, _context):
    from . import build

    build.apply_smoke_density(_points_object(settings))


def _update_offset(settings, context):
    from . import build, handlers

    obj = _points_object(settings)
    build.apply_frame_offset(obj)
    handlers.refresh_object(obj, context.scene, force=True)


def _update_instance(settings, _context):
    from . import build

    build.apply_instance(_points_object(settings))


def _not_own_object(settings, obj):
    # An object instancing itself would be a dependency cycle; smoke objects share its mesh.
    own = _points_object(settings)
    return obj != own and getattr(obj, "data", None) is not getattr(own, "data", 0)


def _update_default_radius(settings, context):
    from . import handlers

    handlers.refresh_object(_points_object(settings), context.scene, force=True)


class WispObjectSettings(bpy.types.PropertyGroup):
    """What the addon keeps on an object it made: which cache, how to show it."""

    role: EnumProperty(
        name="Role",
        items=(
            ("NONE", "None", "Not made by wisp"),
            ("POINTS", "Points", "Vertex-only mesh refilled from the cache every frame"),
            ("SMOKE", "Smoke", "Smoke volume of a wisp points object"),
        ),
        default="NONE",
    )
    cache_path: StringProperty(
        name="Cache", description="manifest.json of the cache", subtype="FILE_PATH"
    )
    radius_scale: FloatProperty(
        name="Point Radius Scale",
        description="Multiplies every particle's radius (pscale)",
        default=1.0,
        min=0.0,
        soft_max=10.0,
        update=_update_radius,
    )
    color_source: EnumProperty(
        name="Colour",
        items=(
            ("CACHE", "Cache Colour", "Each particle's colour from the cache (Cd)"),
            ("SINGLE", "Single Colour", "One colour for every particle"),
        ),
        default="CACHE",
        update=_update_color,
    )
    single_color: FloatVectorProperty(
        name="Single Colour",
        subtype="COLOR",
        size=4,
        min=0.0,
        max=1.0,
        default=(0.8, 0.8, 0.85, 1.0),
        update=_update_color,
    )
    smoke_density: FloatProperty(
        name="Smoke Density",
        description="Density multiplier of the smoke volume material",
        default=1.0,
        min=0.0,
        soft_max=50.0,
        update=_update_density,
    )
    smoke_radius: FloatProperty(
        name="Smoke Radius",
        description="Radius of each particle's puff of smoke (Points to Volume), metres",
        default=0.05,
        min=0.0001,
        soft_max=1.0,
        unit="LENGTH",
        update=_update_radius,
    )
    frame_offset: IntProperty(
        name="Frame Offset",
        description="Scene frame F shows cache frame F - offset",
        default=0,
        update=_update_offset,
    )
    instance_object: PointerProperty(
        name="Instance Object",
        description="Instance this object on every point (Geometry Nodes Instance on Points), "
        "rotated by the cache's orientation and scaled by radius x Instance Scale; model it in "
        "units of the particle radius. Empty: plain points",
        type=bpy.types.Object,
        poll=_not_own_object,
        update=_update_instance,
    )
    instance_scale: FloatProperty(
        name="Instance Scale",
        description="Each instance is the object scaled by its particle's radius x this",
        default=1.0,
        min=0.0,
        soft_max=10.0,
        update=_update_instance,
    )
    smoke_object: PointerProperty(name="Smoke Object", type=bpy.types.Object)
    source_object: PointerProperty(
        name="Points Object", description="For a smoke object: the points object it belongs to",
        type=bpy.types.Object,
    )
    default_radius: FloatProperty(
        name="Default Radius",
        description="pscale of particles when the cache has no radius attribute, metres",
        default=0.01,
        min=0.0,
        unit="LENGTH",
        update=_update_default_radius,
    )
    loaded_frame: IntProperty(name="Loaded Frame", default=-(2 ** 31) + 1)
    last_error: StringProperty(name="Last Error")


def register():
    bpy.utils.register_class(WispObjectSettings)
    bpy.types.Object.wisp = PointerProperty(type=WispObjectSettings)


def unregister():
    del bpy.types.Object.wisp
    bpy.utils.unregister_class(WispObjectSettings)
