"""``Scene.wisp_setup``: the shot a user builds from the scene's objects (Properties > Scene > wisp),
and the addon preference naming the wisp binary. setup.py documents what each field becomes."""

import bpy
from bpy.props import (
    BoolProperty,
    CollectionProperty,
    EnumProperty,
    FloatProperty,
    FloatVectorProperty,
    IntProperty,
    PointerProperty,
    StringProperty,
)

from . import setup

FILL_ITEMS = (
    ("VOLUME", "Volume", "Inside the closed (or nearly closed) mesh"),
    ("SURFACE", "Surface", "On the mesh's faces, area-weighted"),
)
KIND_ITEMS = tuple((k, k.title(), f"A {k.lower()} keyframe (docs/scene-format.md)") for k in setup.KINDS)
SAMPLING_ITEMS = (
    ("UNIFORM", "Uniform", "Destinations uniform at random"),
    ("BLUE_NOISE", "Blue Noise", "Poisson-disk spaced destinations (crisp shapes)"),
)
ASSIGNMENT_ITEMS = (
    ("RANDOM", "Random", "A random permutation of destinations"),
    ("NEAREST", "Nearest", "A near-optimal matching of positions at the start (short paths)"),
    ("IN_ORDER", "In Order", "Destination j to the j-th particle"),
)
SCALING_ITEMS = tuple(
    (s, s.replace("_", " ").title(), f"Physics fades out {s.lower()}")
    for s in ("LINEAR", "EASE_IN", "EASE_OUT", "SMOOTH")
)


def _frames(name, default, description, **limits):
    """A time in Blender frames: a float, as Blender's particle Frame Start / Lifetime are."""
    return FloatProperty(name=name, default=default, description=description, **limits)


def _is_mesh(_self, obj):
    return obj.type == "MESH"


def _is_shape(_self, obj):
    return obj.type in {"MESH", "CURVE", "FONT", "SURFACE", "META"}


class WispShotGroup(bpy.types.PropertyGroup):
    """One particle group (``name`` is the PropertyGroup's own)."""

    count: IntProperty(name="Count", default=1000, min=1)
    emitter: PointerProperty(
        name="Emitter",
        type=bpy.types.Object,
        poll=_is_mesh,
        description="Mesh the particles start in (evaluated, world space)",
    )
    fill: EnumProperty(name="Fill", items=FILL_ITEMS, default="VOLUME")
    color: FloatVectorProperty(
        name="Colour", subtype="COLOR", size=4, min=0.0, max=1.0, default=(1.0, 1.0, 1.0, 1.0)
    )
    radius: FloatProperty(name="Radius", default=0.01, min=1e-6, unit="LENGTH")
    velocity: FloatVectorProperty(name="Velocity", subtype="VELOCITY", size=3, default=(0.0, 0.0, 0.0))
    velocity_jitter: FloatProperty(name="Velocity Jitter", default=0.0, min=0.0, unit="VELOCITY")
    # Births and deaths in frames, as Blender's particle settings (Emission > Frame Start, End,
    # Lifetime) have them; setup.py maps them to wisp seconds.
    use_emission: BoolProperty(
        name="Emission", default=False, description="Born over a frame range instead of all at Start"
    )
    emission_frame_start: _frames("Start", 1.0, "Frame the first particle is born")
    emission_frame_end: _frames("End", 24.0, "Frame births stop (the last is born before it)")
    emission_rate: FloatProperty(
        name="Rate",
        default=0.0,
        min=0.0,
        description="Particles per second (0: Count born evenly from Start to End)",
    )
    use_lifetime: BoolProperty(name="Lifetime", default=False, description="Particles die")
    lifetime_frames: _frames("Lifetime", 50.0, "Frames each particle lives after its birth", min=1e-3)
    lifetime_jitter_frames: _frames(
        "Lifetime Jitter", 0.0, "Each lifetime is uniform in Lifetime +- this (below Lifetime)", min=0.0
    )


class WispShotKeyframe(bpy.types.PropertyGroup):
    """One keyframe; the frames are Blender frames (setup.Timing maps them to seconds)."""

    kind: EnumProperty(name="Kind", items=KIND_ITEMS, default="BOUNDARY")
    group: StringProperty(name="Group", description="Name of the group it acts on")
    frame_start: IntProperty(name="Start", default=1)
    frame_end: IntProperty(name="End", default=24)
    hold_frames: IntProperty(
        name="Hold", default=0, min=0, description="Frames to stay on target after End"
    )
    target: PointerProperty(
        name="Target",
        type=bpy.types.Object,
        poll=_is_shape,
        description="Mesh, curve or text object, evaluated in world space. Position: "
        "its vertices (empty: back to the initial positions); boundary, density: its shape",
    )
    fill: EnumProperty(name="Fill", items=FILL_ITEMS, default="VOLUME")
    source: PointerProperty(
        name="Source",
        type=bpy.types.Object,
        poll=_is_mesh,
        description="Density: particles inside it at Start take part (empty: all)",
    )
    sampling: EnumProperty(name="Sampling", items=SAMPLING_ITEMS, default="UNIFORM")
    assignment: EnumProperty(name="Assignment", items=ASSIGNMENT_ITEMS, default="RANDOM")
    scaling: EnumProperty(name="Scaling", items=SCALING_ITEMS, default="LINEAR")
    randomness: FloatProperty(name="Randomness", default=0.0, min=0.0, max=1.0)
    select_fraction: FloatProperty(
        name="Fraction",
        default=1.0,
        min=1e-6,
        max=1.0,
        description="A random subset of the group (1: all of it)",
    )
    color_to: FloatVectorProperty(
        name="To Colour", subtype="COLOR", size=4, min=0.0, max=1.0, default=(1.0, 1.0, 1.0, 1.0)
    )
    alpha_to: FloatProperty(name="To Alpha", default=1.0, min=0.0, max=1.0)
    radius_to: FloatProperty(name="To Radius", default=0.01, min=1e-6, unit="LENGTH")
    use_plausibility: BoolProperty(name="Plausibility", default=False)
    attempts: IntProperty(name="Attempts", default=4, min=1, max=1000)
    lookahead: IntProperty(name="Lookahead", default=8, min=1, max=1000000, description="Steps")
    accept: FloatProperty(name="Accept", default=0.5, min=1e-6)
    sigma_d: FloatProperty(name="Sigma d", default=0.3, min=1e-6, unit="LENGTH")
    plausibility_k: FloatProperty(name="k", default=10.0, min=0.0)
    plausibility_c: FloatProperty(name="c", default=1.0, min=0.0)
    plausibility_target: FloatProperty(
        name="Target Rating",
        default=0.0,
        min=0.0,
        description="Stop searching at this rating (0: try every attempt)",
    )


class WispSetup(bpy.types.PropertyGroup):
    """The shot: fps and frame range come from the scene itself."""

    seed: IntProperty(name="Seed", default=0, min=0)
    substeps: IntProperty(name="Substeps", default=4, min=1, max=1000)
    groups: CollectionProperty(type=WispShotGroup)
    keyframes: CollectionProperty(type=WispShotKeyframe)
    active_group: IntProperty(default=0)
    active_keyframe: IntProperty(default=0)
    status: StringProperty(name="Status", description="The last export or simulation's outcome")
    last_error: StringProperty(name="Last Error")


class WispPreferences(bpy.types.AddonPreferences):
    bl_idname = __package__

    wisp_binary: StringProperty(
        name="wisp Binary",
        subtype="FILE_PATH",
        description="The wisp executable (empty: $WISP_BIN, then wisp on PATH)",
    )

    def draw(self, _context):
        self.layout.prop(self, "wisp_binary")


def binary_preference(context):
    """The preference's path, or "" when the addon runs unregistered as an add-on (sys.path)."""
    addon = context.preferences.addons.get(__package__)
    return bpy.path.abspath(addon.preferences.wisp_binary) if addon and addon.preferences else ""


_CLASSES = (WispShotGroup, WispShotKeyframe, WispSetup, WispPreferences)


def register():
    for cls in _CLASSES:
        bpy.utils.register_class(cls)
    bpy.types.Scene.wisp_setup = PointerProperty(type=WispSetup)


def unregister():
    del bpy.types.Scene.wisp_setup
    for cls in reversed(_CLASSES):
        bpy.utils.unregister_class(cls)
