"""wisp — import keyframed particle caches written by `wisp run` into Blender, and set up and
simulate a shot from the scene's objects (Properties > Scene > wisp Shot).

Installs as a Blender 4.2+ extension (blender_manifest.toml) and as a legacy add-on for
Blender 3.4+ (bl_info below). The package is a thin bpy layer (props, build, handlers,
operators, panel; shot_props, shot_gather, shot_ops, shot_panel) over bpy-free modules:
``cache``, a plain Python + numpy reader, and ``setup``, ``forces`` and ``runner``, which build
the scene file and run wisp. ``from wisp_blender import cache`` works in any Python.
"""

bl_info = {
    "name": "wisp",
    "author": "wisp developers",
    "version": (0, 1, 0),
    "blender": (3, 4, 0),
    "location": "File > Import > wisp cache (manifest.json); 3D View > Sidebar > wisp; "
    "Properties > Scene > wisp Shot",
    "description": "Import keyframed particle caches written by wisp (points and smoke); "
    "set up and simulate a shot",
    "category": "Import-Export",
}

# The bpy modules are imported inside register() so that importing the package (and its
# bpy-free `cache` module) works without Blender.
_MODULE_NAMES = ("props", "shot_props", "handlers", "operators", "shot_ops", "panel", "shot_panel")


def _modules():
    import importlib

    return [importlib.import_module(f".{name}", __name__) for name in _MODULE_NAMES]


def register():
    """Register classes, the File > Import entry and the frame-change handler."""
    for module in _modules():
        module.register()


def unregister():
    """Undo register(): classes, menu entry and the frame-change handler."""
    for module in reversed(_modules()):
        module.unregister()
