"""The bpy side of an export: ``Scene.wisp_setup`` and the scene's objects as setup.py records.

Objects are taken evaluated (modifiers, curves' and texts' fill and extrusion) in world space;
force fields are every object whose Physics > Force Field is set; colliders every mesh with a
Collision modifier. Axes stay Blender's here: setup.py converts to +Y up.
"""

import numpy as np

from . import forces, setup


def evaluated_mesh(obj, depsgraph):
    """The object's evaluated triangles in world space (Blender axes)."""
    evaluated = obj.evaluated_get(depsgraph)
    mesh = evaluated.to_mesh()
    try:
        mesh.calc_loop_triangles()
        n = len(mesh.vertices)
        co = np.empty(n * 3, np.float64)
        mesh.vertices.foreach_get("co", co)
        tris = np.empty(len(mesh.loop_triangles) * 3, np.int32)
        mesh.loop_triangles.foreach_get("vertices", tris)
        world = np.array(evaluated.matrix_world, dtype=np.float64)
        co = co.reshape(n, 3) @ world[:3, :3].T + world[:3, 3]
        return setup.MeshData(name=obj.name, vertices=co, triangles=tris.reshape(-1, 3))
    finally:
        evaluated.to_mesh_clear()


def _mesh_or_none(obj, depsgraph, cache):
    if obj is None:
        return None
    if obj.name not in cache:
        cache[obj.name] = evaluated_mesh(obj, depsgraph)
    return cache[obj.name]


def _group(g, depsgraph, meshes):
    return setup.GroupRecord(
        name=g.name,
        count=g.count,
        emitter=_mesh_or_none(g.emitter, depsgraph, meshes),
        fill=g.fill,
        color=tuple(g.color),
        radius=g.radius,
        velocity=tuple(g.velocity),
        velocity_jitter=g.velocity_jitter,
        **{name: getattr(g, name) for name in setup.LIFE_FIELDS},
    )


def _keyframe(k, depsgraph, meshes):
    plausibility = None
    if k.use_plausibility:
        plausibility = setup.Plausibility(
            attempts=k.attempts,
            lookahead=k.lookahead,
            accept=k.accept,
            sigma_d=k.sigma_d,
            k=k.plausibility_k,
            c=k.plausibility_c,
            target=k.plausibility_target,
        )
    return setup.KeyframeRecord(
        kind=k.kind,
        group=k.group,
        frame_start=k.frame_start,
        frame_end=k.frame_end,
        hold_frames=k.hold_frames,
        target=_mesh_or_none(k.target, depsgraph, meshes),
        fill=k.fill,
        source=_mesh_or_none(k.source, depsgraph, meshes) if k.kind == "DENSITY" else None,
        sampling=k.sampling,
        assignment=k.assignment,
        scaling=k.scaling,
        randomness=k.randomness,
        select_fraction=k.select_fraction,
        color_to=tuple(k.color_to),
        alpha_to=k.alpha_to,
        radius_to=k.radius_to,
        plausibility=plausibility,
    )


def field_record(obj):
    f = obj.field
    world = obj.matrix_world
    return forces.FieldRecord(
        name=obj.name,
        type=f.type,
        strength=f.strength,
        flow=f.flow,
        size=f.size,
        falloff_power=f.falloff_power,
        location=tuple(world.translation),
        axis=tuple(world.to_3x3().col[2]),
        seed=f.seed,
        linear_drag=f.linear_drag,
        quadratic_drag=f.quadratic_drag,
    )


def _forces(scene, warnings):
    entries = forces.map_gravity(scene.use_gravity, tuple(scene.gravity))
    for obj in sorted(scene.objects, key=lambda o: o.name):
        field = getattr(obj, "field", None)
        if field is None or field.type == "NONE":
            continue
        mapped, warning = forces.map_field(field_record(obj))
        entries += mapped
        if warning:
            warnings.append(warning)
    return entries


def _colliders(scene, depsgraph, meshes):
    out = []
    for obj in sorted(scene.objects, key=lambda o: o.name):
        if obj.type != "MESH" or not any(m.type == "COLLISION" for m in obj.modifiers):
            continue
        bounce, friction = forces.map_collision(
            obj.collision.damping_factor, obj.collision.friction_factor
        )
        out.append(setup.ColliderRecord(_mesh_or_none(obj, depsgraph, meshes), bounce, friction))
    return out


def shot_from_scene(context):
    """(setup.Shot, warnings) of the context's scene."""
    scene = context.scene
    depsgraph = context.evaluated_depsgraph_get()
    settings = scene.wisp_setup
    meshes, warnings = {}, []
    timing = setup.Timing(scene.frame_start, scene.frame_end, scene.render.fps / scene.render.fps_base)
    shot = setup.Shot(
        timing=timing,
        seed=settings.seed,
        substeps=settings.substeps,
        groups=[_group(g, depsgraph, meshes) for g in settings.groups],
        keyframes=[_keyframe(k, depsgraph, meshes) for k in settings.keyframes],
        forces=_forces(scene, warnings),
        colliders=_colliders(scene, depsgraph, meshes),
    )
    return shot, warnings
