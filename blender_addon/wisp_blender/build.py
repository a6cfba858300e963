"""Builds the Blender side of an imported cache: collection, points object, node groups,
materials, optional smoke, and scene settings. Works on Blender 3.4 through 5.x."""

import math
import os

import bpy
import numpy as np

from . import cache

POINTS_MODIFIER = "wisp points"
INSTANCES_MODIFIER = "wisp instances"
SMOKE_MODIFIER = "wisp smoke"
_BSDF = "wisp_bsdf"
_ATTR = "wisp_cd"
_VOLUME = "wisp_volume"
_DENSITY_SCALE = "wisp_density_scale"
_DENSITY = "wisp_density"
_ROTATION = "wisp_rotation"  # on an instances node tree: whether it reads the orientation

SMOKE_DEPTH = 0.5
"""Optical depth of a line of sight through all particles spread over the framed box's largest
face (VDB density, particles/m3): the same as wisp render's POV-Ray smoke (pov/shot.rs)."""

PUFF_DEPTH = 1.0
"""Optical depth across one puff (Points to Volume fills each particle's sphere, so overlapping
puffs do not add up: a formed sheet of smoke is one puff thick)."""


def _sorted_extents(bounds):
    if bounds is None:
        return [1.0, 1.0, 1.0]
    return sorted(max(hi - lo, 1e-3) for lo, hi in zip(bounds.min, bounds.max))


def framed_bounds(manifest):
    """What renders frame and smoke is scaled by: the keyframes' targets, else every frame."""
    return manifest.target_bounds if manifest.target_bounds is not None else manifest.bounds


def smoke_radius_for(manifest):
    """Puff radius: 1.5 x the particles' spacing over 40 % of the framed box's largest face, at
    least 1/200 of its longest side (as wisp render's shot::smoke_radius)."""
    e = _sorted_extents(framed_bounds(manifest))
    spacing = math.sqrt(0.4 * e[1] * e[2] / max(manifest.particle_count, 1))
    return max(1.5 * spacing, e[2] / 200.0)


def vdb_density_scale(manifest, radius):
    """Extinction per particle/m3 of a VDB density grid (as shot::smoke_extinction)."""
    e = _sorted_extents(framed_bounds(manifest))
    face = max(e[1], 2.0 * radius) * max(e[2], 2.0 * radius)
    return SMOKE_DEPTH * face / max(manifest.particle_count, 1)


# ---------------------------------------------------------------------------------------
# version-tolerant node helpers


def _new_socket(tree, name, in_out, socket_type):
    """Add a group socket: ``tree.interface`` in 4.0+, ``tree.inputs/outputs`` in 3.x."""
    if hasattr(tree, "interface"):
        return tree.interface.new_socket(name=name, in_out=in_out, socket_type=socket_type)
    sockets = tree.inputs if in_out == "INPUT" else tree.outputs
    return sockets.new(socket_type, name)


def _input_identifier(tree, name):
    """Identifier of the group input ``name`` (the key of the modifier's input value)."""
    if hasattr(tree, "interface"):
        for item in tree.interface.items_tree:
            if getattr(item, "in_out", None) == "INPUT" and item.name == name:
                return item.identifier
        return None
    socket = tree.inputs.get(name)
    return None if socket is None else socket.identifier


def _output(node, socket_type):
    """The enabled output of ``node`` of ``socket_type``: 3.x nodes carry one hidden output
    per data type under the same name."""
    for socket in node.outputs:
        if socket.type == socket_type and socket.enabled:
            return socket
    raise RuntimeError(f"{node.bl_idname} has no enabled {socket_type} output")


def _set_modifier_input(obj, modifier_name, input_name, value):
    mod = obj.modifiers.get(modifier_name)
    if mod is None or mod.node_group is None:
        return
    identifier = _input_identifier(mod.node_group, input_name)
    if identifier is None:
        return
    mod[identifier] = value
    # Modifier ID properties do not tag the object themselves.
    obj.update_tag()


def _new_material(name):
    mat = bpy.data.materials.new(name)
    # 5.0 gives every new material a node tree and deprecates use_nodes.
    if mat.node_tree is None or bpy.app.version < (5, 0, 0):
        mat.use_nodes = True
    mat.node_tree.nodes.clear()
    return mat


# ---------------------------------------------------------------------------------------
# node groups and materials


def _points_tree(name, material):
    """Mesh to Points (radius = pscale x Radius Scale) -> Set Material."""
    tree = bpy.data.node_groups.new(name, "GeometryNodeTree")
    _new_socket(tree, "Geometry", "INPUT", "NodeSocketGeometry")
    scale = _new_socket(tree, "Radius Scale", "INPUT", "NodeSocketFloat")
    scale.default_value = 1.0
    scale.min_value = 0.0
    _new_socket(tree, "Geometry", "OUTPUT", "NodeSocketGeometry")

    nodes, links = tree.nodes, tree.links
    gin = nodes.new("NodeGroupInput")
    gout = nodes.new("NodeGroupOutput")
    radius = _pscale_times(tree, gin, "Radius Scale")
    to_points = nodes.new("GeometryNodeMeshToPoints")
    set_mat = nodes.new("GeometryNodeSetMaterial")
    set_mat.inputs["Material"].default_value = material
    links.new(gin.outputs["Geometry"], to_points.inputs["Mesh"])
    links.new(radius, to_points.inputs["Radius"])
    links.new(to_points.outputs["Points"], set_mat.inputs["Geometry"])
    links.new(set_mat.outputs["Geometry"], gout.inputs["Geometry"])
    _layout(gin, to_points, set_mat, gout)
    return tree


def _smoke_tree(name, material, smoke_radius, voxels=96.0):
    """Mesh to Points -> Points to Volume (radius = Smoke Radius x Radius Scale) -> Set Material."""
    tree = bpy.data.node_groups.new(name, "GeometryNodeTree")
    _new_socket(tree, "Geometry", "INPUT", "NodeSocketGeometry")
    scale = _new_socket(tree, "Radius Scale", "INPUT", "NodeSocketFloat")
    scale.default_value = 1.0
    scale.min_value = 0.0
    puff = _new_socket(tree, "Smoke Radius", "INPUT", "NodeSocketFloat")
    puff.default_value = smoke_radius
    puff.min_value = 0.0
    _new_socket(tree, "Geometry", "OUTPUT", "NodeSocketGeometry")

    nodes, links = tree.nodes, tree.links
    gin = nodes.new("NodeGroupInput")
    gout = nodes.new("NodeGroupOutput")
    to_points = nodes.new("GeometryNodeMeshToPoints")
    mul = nodes.new("ShaderNodeMath")
    mul.operation = "MULTIPLY"
    to_volume = nodes.new("GeometryNodePointsToVolume")
    to_volume.inputs["Density"].default_value = 1.0
    # Voxel Amount is the default resolution mode in 3.4-5.0 (a node property before 5.0,
    # a menu socket since); 96 voxels across the points' bounds.
    # About two voxels per puff radius across the framed box.
    to_volume.inputs["Voxel Amount"].default_value = voxels
    set_mat = nodes.new("GeometryNodeSetMaterial")
    set_mat.inputs["Material"].default_value = material
    links.new(gin.outputs["Geometry"], to_points.inputs["Mesh"])
    links.new(gin.outputs["Smoke Radius"], mul.inputs[0])
    links.new(gin.outputs["Radius Scale"], mul.inputs[1])
    links.new(to_points.outputs["Points"], to_volume.inputs["Points"])
    links.new(mul.outputs[0], to_volume.inputs["Radius"])
    links.new(to_volume.outputs["Volume"], set_mat.inputs["Geometry"])
    links.new(set_mat.outputs["Geometry"], gout.inputs["Geometry"])
    _layout(gin, to_points, to_volume, set_mat, gout)
    return tree


def _instances_tree(name, rotation):
    """Instance on Points: the Instance Object's geometry (its own space: its location,
    rotation and scale in the scene do not matter) on every point, rotated by the point's
    orientation when ``rotation`` (the cache has one) and scaled by pscale x Instance Scale
    (the object is modelled in units of the particle radius, as the glb SCALE). The points'
    attributes (Cd, pscale, velocity, id, ...) become instance attributes."""
    tree = bpy.data.node_groups.new(name, "GeometryNodeTree")
    _new_socket(tree, "Geometry", "INPUT", "NodeSocketGeometry")
    _new_socket(tree, "Instance Object", "INPUT", "NodeSocketObject")
    scale = _new_socket(tree, "Instance Scale", "INPUT", "NodeSocketFloat")
    scale.default_value = 1.0
    scale.min_value = 0.0
    _new_socket(tree, "Geometry", "OUTPUT", "NodeSocketGeometry")

    nodes, links = tree.nodes, tree.links
    gin = nodes.new("NodeGroupInput")
    gout = nodes.new("NodeGroupOutput")
    info = nodes.new("GeometryNodeObjectInfo")
    info.transform_space = "ORIGINAL"
    instance = nodes.new("GeometryNodeInstanceOnPoints")
    links.new(gin.outputs["Instance Object"], info.inputs["Object"])
    links.new(gin.outputs["Geometry"], instance.inputs["Points"])
    links.new(info.outputs["Geometry"], instance.inputs["Instance"])
    links.new(_pscale_times(tree, gin, "Instance Scale"), instance.inputs["Scale"])
    if rotation:
        from .handlers import orientation_attribute

        attr_name, data_type = orientation_attribute()
        attr = nodes.new("GeometryNodeInputNamedAttribute")
        attr.data_type = data_type
        attr.inputs["Name"].default_value = attr_name
        socket = "ROTATION" if data_type == "QUATERNION" else "VECTOR"
        links.new(_output(attr, socket), instance.inputs["Rotation"])
        attr.location = (0, -450)
    links.new(instance.outputs["Instances"], gout.inputs["Geometry"])
    _layout(gin, info, instance, gout)
    return tree


def _pscale_times(tree, gin, input_name):
    """Field output pscale x the group input ``input_name``."""
    attr = tree.nodes.new("GeometryNodeInputNamedAttribute")
    attr.data_type = "FLOAT"
    attr.inputs["Name"].default_value = "pscale"
    mul = tree.nodes.new("ShaderNodeMath")
    mul.operation = "MULTIPLY"
    tree.links.new(_output(attr, "VALUE"), mul.inputs[0])
    tree.links.new(gin.outputs[input_name], mul.inputs[1])
    attr.location = (-200, -250)
    mul.location = (0, -250)
    return mul.outputs[0]


def _layout(*nodes):
    for i, node in enumerate(nodes):
        node.location = (i * 220 - 400, 0)


def _points_material(name):
    """Principled BSDF whose base colour and alpha come from the Cd attribute."""
    mat = _new_material(name)
    nodes, links = mat.node_tree.nodes, mat.node_tree.links
    out = nodes.new("ShaderNodeOutputMaterial")
    bsdf = nodes.new("ShaderNodeBsdfPrincipled")
    bsdf.name = _BSDF
    attr = nodes.new("ShaderNodeAttribute")
    attr.name = _ATTR
    attr.attribute_name = "Cd"
    links.new(bsdf.outputs["BSDF"], out.inputs["Surface"])
    attr.location, bsdf.location, out.location = (-400, 0), (-150, 0), (200, 0)
    return mat


def _volume_material(name, density, scale=1.0):
    """Principled Volume whose Density is Smoke Density x ``scale`` (the normalisation) x a
    noise over the volume in 0..1, so smoke thins into wisps instead of reading as a solid."""
    mat = _new_material(name)
    mat[_DENSITY_SCALE] = float(scale)
    nodes, links = mat.node_tree.nodes, mat.node_tree.links
    out = nodes.new("ShaderNodeOutputMaterial")
    vol = nodes.new("ShaderNodeVolumePrincipled")
    vol.name = _VOLUME
    vol.inputs["Color"].default_value = (0.8, 0.8, 0.8, 1.0)
    coord = nodes.new("ShaderNodeTexCoord")
    noise = nodes.new("ShaderNodeTexNoise")
    noise.inputs["Scale"].default_value = 9.0  # features of about 10 cm, metres being units
    noise.inputs["Detail"].default_value = 4.0
    wisps = nodes.new("ShaderNodeMapRange")
    wisps.inputs["From Min"].default_value = 0.3
    wisps.inputs["From Max"].default_value = 0.65
    amount = nodes.new("ShaderNodeMath")
    amount.operation = "MULTIPLY"
    amount.name = _DENSITY
    amount.inputs[1].default_value = density * scale
    links.new(coord.outputs["Object"], noise.inputs["Vector"])
    links.new(noise.outputs["Fac"], wisps.inputs["Value"])
    links.new(wisps.outputs["Result"], amount.inputs[0])
    links.new(amount.outputs["Value"], vol.inputs["Density"])
    links.new(vol.outputs["Volume"], out.inputs["Volume"])
    coord.location, noise.location, wisps.location = (-900, 0), (-700, 0), (-500, 0)
    amount.location, vol.location, out.location = (-300, 0), (-100, 0), (200, 0)
    return mat


# ---------------------------------------------------------------------------------------
# settings -> Blender data (called by the property update callbacks)


def _points_material_of(obj):
    mod = obj.modifiers.get(POINTS_MODIFIER)
    if mod is None or mod.node_group is None:
        return None
    for node in mod.node_group.nodes:
        if node.bl_idname == "GeometryNodeSetMaterial":
            return node.inputs["Material"].default_value
    return None


def apply_color_source(obj):
    """Link Cd to the base colour, or set the single colour, per ``obj.wisp.color_source``."""
    mat = _points_material_of(obj)
    if mat is None or mat.node_tree is None:
        return
    nodes, links = mat.node_tree.nodes, mat.node_tree.links
    bsdf, attr = nodes.get(_BSDF), nodes.get(_ATTR)
    if bsdf is None or attr is None:
        return
    base, alpha = bsdf.inputs["Base Color"], bsdf.inputs["Alpha"]
    for link in list(links):
        if link.to_socket in (base, alpha):
            links.remove(link)
    settings = obj.wisp
    if settings.color_source == "CACHE":
        links.new(attr.outputs["Color"], base)
        links.new(attr.outputs["Alpha"], alpha)
    else:
        colour = tuple(settings.single_color)
        base.default_value = colour[:3] + (1.0,)
        alpha.default_value = colour[3]


def apply_instance(obj):
    """Point the *wisp instances* modifier at ``obj.wisp.instance_object`` with its Instance
    Scale (made on first use); without an object the modifier is off and the points show."""
    from . import handlers

    settings = obj.wisp
    mod = obj.modifiers.get(INSTANCES_MODIFIER)
    target = settings.instance_object
    if mod is None and target is None:
        return
    try:
        manifest = handlers.manifest_for(settings.cache_path)
    except cache.CacheError:
        manifest = None  # the frame handler reports it; keep the modifier as it is
    if mod is None:
        mod = obj.modifiers.new(INSTANCES_MODIFIER, "NODES")
    # (Re)build when the cache gained or lost orientation since (Reload after a new run).
    rotation = manifest is not None and "orientation" in manifest.attributes
    if mod.node_group is None or (manifest is not None and mod.node_group.get(_ROTATION) != rotation):
        old = mod.node_group
        name = (manifest.name if manifest is not None else obj.name) + "_instances"
        mod.node_group = _instances_tree(name, rotation)
        mod.node_group[_ROTATION] = rotation
        if old is not None and old.users == 0:
            bpy.data.node_groups.remove(old)
    mod.show_viewport = mod.show_render = target is not None
    _set_modifier_input(obj, INSTANCES_MODIFIER, "Instance Object", target)
    _set_modifier_input(obj, INSTANCES_MODIFIER, "Instance Scale", settings.instance_scale)


def apply_radius_scale(obj):
    settings = obj.wisp
    _set_modifier_input(obj, POINTS_MODIFIER, "Radius Scale", settings.radius_scale)
    smoke = settings.smoke_object
    if smoke is not None:
        _set_modifier_input(smoke, SMOKE_MODIFIER, "Radius Scale", settings.radius_scale)
        _set_modifier_input(smoke, SMOKE_MODIFIER, "Smoke Radius", settings.smoke_radius)


def _smoke_materials(smoke):
    materials = [slot.material for slot in smoke.material_slots]
    mod = smoke.modifiers.get(SMOKE_MODIFIER)
    if mod is not None and mod.node_group is not None:
        materials += [
            node.inputs["Material"].default_value
            for node in mod.node_group.nodes
            if node.bl_idname == "GeometryNodeSetMaterial"
        ]
    for mat in materials:
        node = None if mat is None or mat.node_tree is None else mat.node_tree.nodes.get(_VOLUME)
        if node is not None:
            yield mat, node


def apply_smoke_density(obj):
    """Set the smoke material's density (VDB volume slot or Points to Volume material):
    Smoke Density x the material's normalisation."""
    smoke = obj.wisp.smoke_object
    if smoke is None:
        return
    for mat, node in _smoke_materials(smoke):
        value = obj.wisp.smoke_density * mat.get(_DENSITY_SCALE, 1.0)
        amount = mat.node_tree.nodes.get(_DENSITY)
        if amount is not None:
            amount.inputs[1].default_value = value
        else:  # a material made by an earlier addon
            node.inputs["Density"].default_value = value


def set_density_scale(obj, scale):
    """Replace the smoke's normalisation (wisp render passes its own)."""
    smoke = obj.wisp.smoke_object
    if smoke is None:
        return
    for mat, _node in _smoke_materials(smoke):
        mat[_DENSITY_SCALE] = float(scale)
    apply_smoke_density(obj)


def apply_smoke_color(obj, colors):
    """The smoke takes the particles' mean colour (``colors``: N x 3 or 4, linear)."""
    smoke = obj.wisp.smoke_object
    if smoke is None or colors is None or len(colors) == 0:
        return
    rgb = np.clip(np.asarray(colors, np.float64)[:, :3].mean(axis=0), 0.0, 1.0)
    for _mat, node in _smoke_materials(smoke):
        node.inputs["Color"].default_value = (float(rgb[0]), float(rgb[1]), float(rgb[2]), 1.0)


def apply_frame_offset(obj):
    """Keep a VDB smoke sequence in step with the points: scene frame F -> cache F - offset."""
    from . import handlers

    smoke = obj.wisp.smoke_object
    if smoke is None or smoke.type != "VOLUME":
        return
    try:
        manifest = handlers.manifest_for(obj.wisp.cache_path)
    except cache.CacheError:
        return  # refresh_object, called next by the update callback, reports it
    _time_volume(smoke.data, manifest, obj.wisp.frame_offset)


def _time_volume(volume, manifest, offset):
    # Blender shows file number F - frame_start + 1 + frame_offset at scene frame F.
    volume.is_sequence = True
    volume.frame_duration = manifest.frame_end - manifest.frame_start + 1
    volume.frame_offset = manifest.frame_start - 1
    volume.frame_start = manifest.frame_start + offset
    volume.sequence_mode = "EXTEND"


# ---------------------------------------------------------------------------------------
# import


def apply_scene_settings(scene, manifest):
    """Frame range and frame rate from the manifest; lock the interface while rendering
    (the frame handler rewrites mesh data)."""
    scene.frame_start = manifest.frame_start
    scene.frame_end = manifest.frame_end
    fps = max(1, int(round(manifest.fps)))
    scene.render.fps = fps
    scene.render.fps_base = fps / manifest.fps
    scene.render.use_lock_interface = True


def import_cache(context, path, smoke=False, link_to=None, instance_object=None, instance_scale=1.0):
    """Import the cache at ``path`` (directory or manifest.json); returns the points object.
    With ``instance_object`` (any object) the points become instances of it (apply_instance).

    Raises cache.CacheError when the manifest or the first frame cannot be read.
    """
    from . import handlers

    manifest = cache.load_manifest(path)
    scene = context.scene
    first = cache.read_frame(manifest, manifest.frame_start)  # fail before creating anything

    collection = bpy.data.collections.new(manifest.name)
    (link_to or scene.collection).children.link(collection)

    mesh = bpy.data.meshes.new(manifest.name + "_points")
    obj = bpy.data.objects.new(manifest.name + "_points", mesh)
    collection.objects.link(obj)
    settings = obj.wisp
    settings.role = "POINTS"
    settings.cache_path = manifest.path
    if first.radius is not None and first.count:
        settings.default_radius = float(np.median(first.radius))

    material = _points_material(manifest.name + "_points")
    mesh.materials.append(material)
    tree = _points_tree(manifest.name + "_points", material)
    mod = obj.modifiers.new(POINTS_MODIFIER, "NODES")
    mod.node_group = tree
    apply_color_source(obj)
    settings.instance_scale = instance_scale
    settings.instance_object = instance_object  # its update callback calls apply_instance

    apply_scene_settings(scene, manifest)
    handlers.refresh_object(obj, scene, force=True)

    if smoke:
        smoke_obj = _import_smoke(context, manifest, obj, collection)
        settings.smoke_object = smoke_obj
        apply_radius_scale(obj)
        apply_smoke_density(obj)
        apply_smoke_color(obj, first.colors)
    return obj


def _import_smoke(context, manifest, points_obj, collection):
    """A VDB sequence when the manifest lists density grids, else Points to Volume."""
    density = manifest.density_path(manifest.frame_start)
    radius = max(smoke_radius_for(manifest), 3.0 * points_obj.wisp.default_radius)
    points_obj.wisp.smoke_radius = radius
    vdb = density is not None and os.path.isfile(density)
    scale = vdb_density_scale(manifest, radius) if vdb else PUFF_DEPTH / (2.0 * radius)
    material = _volume_material(manifest.name + "_smoke", points_obj.wisp.smoke_density, scale)
    if vdb:
        smoke = _import_vdb(context, manifest, collection)
        volume_node = material.node_tree.nodes[_VOLUME]
        volume_node.inputs["Density Attribute"].default_value = cache.vdb_density_grid(manifest)
        smoke.data.materials.append(material)
        # The grids are stored +Y up; rotating +90 degrees about X maps (x, y, z) to (x, -z, y).
        smoke.rotation_euler = (math.pi / 2.0, 0.0, 0.0)
        _time_volume(smoke.data, manifest, points_obj.wisp.frame_offset)
    else:
        # Share the points mesh: the frame handler fills one mesh for both objects.
        smoke = bpy.data.objects.new(manifest.name + "_smoke", points_obj.data)
        collection.objects.link(smoke)
        diagonal = math.sqrt(sum(x * x for x in _sorted_extents(framed_bounds(manifest))))
        voxels = min(max(diagonal / (radius / 2.0), 64.0), 600.0)
        mod = smoke.modifiers.new(SMOKE_MODIFIER, "NODES")
        mod.node_group = _smoke_tree(manifest.name + "_smoke", material, radius, voxels)
    smoke.wisp.role = "SMOKE"
    smoke.wisp.cache_path = manifest.path
    smoke.wisp.source_object = points_obj
    return smoke


def _import_vdb(context, manifest, collection):
    pattern_files = []
    for info in manifest.frames:
        path = manifest.density_path(info.frame)
        if os.path.isfile(path):
            pattern_files.append(os.path.basename(path))
    first = os.path.join(manifest.directory, pattern_files[0])
    before = set(bpy.data.objects)
    layer = _layer_collection(context.view_layer.layer_collection, collection)
    if layer is not None:
        context.view_layer.active_layer_collection = layer
    bpy.ops.object.volume_import(
        filepath=first,
        directory=manifest.directory + os.sep,
        files=[{"name": name} for name in pattern_files],
        align="WORLD",
        location=(0.0, 0.0, 0.0),
    )
    created = [o for o in bpy.data.objects if o not in before and o.type == "VOLUME"]
    if not created:
        raise cache.CacheError(f"{first}: Blender could not import the VDB density sequence")
    smoke = created[0]
    smoke.name = manifest.name + "_smoke"
    if smoke.name not in collection.objects:
        for other in list(smoke.users_collection):
            other.objects.unlink(smoke)
        collection.objects.link(smoke)
    return smoke


def _layer_collection(layer, collection):
    if layer.collection == collection:
        return layer
    for child in layer.children:
        found = _layer_collection(child, collection)
        if found is not None:
            return found
    return None
