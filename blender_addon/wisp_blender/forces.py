"""Blender's force fields, gravity and Collision settings as wisp forces and colliders (no bpy).

The bpy layer reads each force-field object into a ``FieldRecord`` (world-space location and
the object's +Z axis, Blender axes); ``map_field`` gives the wisp force entries, +Y up. Units
and formulas are in docs/blender.md ("Forces from Blender"). Particles have unit mass in both,
so Blender's strengths are accelerations, m/s².
"""

from dataclasses import dataclass

from .setup import ExportError, to_y_up

# Blender field types wisp has no counterpart for: skipped with a warning.
UNSUPPORTED = (
    "MAGNET",
    "HARMONIC",
    "CHARGE",
    "LENNARDJ",
    "TEXTURE",
    "GUIDE",
    "BOID",
    "SMOKE_FLOW",
    "FLUID_FLOW",
)


@dataclass
class FieldRecord:
    """One force-field object: ``object.field`` settings, world location and +Z axis (Blender axes)."""

    name: str
    type: str
    strength: float = 1.0
    flow: float = 0.0
    size: float = 1.0
    falloff_power: float = 0.0
    location: tuple = (0.0, 0.0, 0.0)
    axis: tuple = (0.0, 0.0, 1.0)
    seed: int = 0
    linear_drag: float = 0.0
    quadratic_drag: float = 0.0


def _unit(v, where):
    x, y, z = (float(c) for c in v)
    n = (x * x + y * y + z * z) ** 0.5
    if n == 0.0:
        raise ExportError(f"{where}: the object's Z axis has zero length (scaled to 0?)")
    return [c / n for c in to_y_up((x, y, z))]


def _flow_drag(f):
    # Blender adds -flow * v to every field but Drag and Harmonic: wisp's linear drag.
    return [{"drag": {"linear": float(f.flow)}}] if f.flow > 0 else []


def _wind(f, where):
    d = _unit(f.axis, where)
    if f.flow > 0:
        # Blender: a = strength * d - flow * v = flow * (strength / flow * d - v).
        velocity = [c * f.strength / f.flow for c in d]
        return [{"wind": {"velocity": velocity, "strength": float(f.flow)}}]
    # Without flow Blender's wind is a constant push, which is wisp's constant acceleration.
    return [{"buoyancy": {"acceleration": [c * f.strength for c in d]}}]


def _turbulence(f, where):
    if f.size <= 0:
        raise ExportError(f"{where}.size: must be > 0 (wisp's frequency is 1 / size)")
    entry = {
        "amplitude": abs(float(f.strength)),
        "frequency": 1.0 / float(f.size),
        "evolution": 0.0,
        "seed": int(f.seed),
    }
    return [{"turbulence": entry}] + _flow_drag(f)


def _vortex(f, where):
    entry = {
        "center": to_y_up(f.location),
        "axis": _unit(f.axis, where),
        "strength": float(f.strength),
        "falloff": float(f.falloff_power),
    }
    return [{"vortex": entry}] + _flow_drag(f)


def _force(f, _where):
    # Blender's Force pushes away from the object for a positive strength; wisp's attractor
    # pulls toward its centre for a positive one.
    entry = {
        "center": to_y_up(f.location),
        "strength": -float(f.strength),
        "falloff": float(f.falloff_power),
    }
    return [{"attractor": entry}] + _flow_drag(f)


def _drag(f, _where):
    return [
        {
            "drag": {
                "linear": max(0.0, float(f.linear_drag)),
                "quadratic": max(0.0, float(f.quadratic_drag)),
            }
        }
    ]


_MAPPERS = {"WIND": _wind, "TURBULENCE": _turbulence, "VORTEX": _vortex, "FORCE": _force, "DRAG": _drag}


def map_field(f):
    """wisp force entries for one field; [] with a warning string for types wisp lacks.

    Returns (entries, warning or None)."""
    where = f"force field {f.name!r}"
    mapper = _MAPPERS.get(f.type)
    if mapper is None:
        return [], f"{where}: type {f.type} has no wisp force, skipped"
    return mapper(f, where), None


def map_gravity(use_gravity, gravity):
    """The scene's gravity (Blender's Scene.gravity, m/s², Z up) when ``use_gravity``."""
    return [{"gravity": {"acceleration": to_y_up(gravity)}}] if use_gravity else []


def map_collision(damping, friction):
    """(bounce, friction) of a Collision modifier's particle damping and friction (0-1 each)."""
    clamp = lambda v: min(1.0, max(0.0, float(v)))  # noqa: E731
    return 1.0 - clamp(damping), clamp(friction)
