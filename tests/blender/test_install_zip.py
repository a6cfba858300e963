"""Installs the built zip the way a user would and checks that the addon comes up.

    blender -b --factory-startup --python-exit-code 1 -P test_install_zip.py -- ZIP
    BPY_VENV/bin/python test_install_zip.py ZIP

Blender 4.2+ installs it as an extension (repository user_default), older Blenders as a
legacy add-on. Run it with BLENDER_USER_* pointing at a scratch folder (run.sh does) so the
user's own Blender configuration is left alone.
"""

import os
import sys

import bpy


def main(argv):
    if "--" in argv:
        argv = argv[argv.index("--") + 1 :]
    else:
        argv = argv[1:]
    zip_path = os.path.abspath(argv[0])
    tag = "install-" + bpy.app.version_string.split()[0]
    failures = []
    if bpy.app.version >= (4, 2, 0):
        kind = "extension"
        module = "bl_ext.user_default.wisp_blender"
        result = bpy.ops.extensions.package_install_files(
            filepath=zip_path, repo="user_default", enable_on_install=True
        )
    else:
        kind = "legacy add-on"
        module = "wisp_blender"
        result = bpy.ops.preferences.addon_install(filepath=zip_path)
        if result == {"FINISHED"}:
            result = bpy.ops.preferences.addon_enable(module=module)
    if result != {"FINISHED"}:
        failures.append(f"installing as {kind} returned {result}")
    import addon_utils

    enabled = {m for m in bpy.context.preferences.addons.keys()}
    if module not in enabled:
        failures.append(f"{module} is not enabled after install (enabled: {sorted(enabled)})")
    if getattr(bpy.types, "WISP_OT_import_cache", None) is None:
        failures.append("WISP_OT_import_cache is not registered")
    if not any(getattr(h, "__name__", "") == "wisp_on_frame_change" for h in bpy.app.handlers.frame_change_pre):
        failures.append("the frame handler is not registered")
    if getattr(bpy.types, "WISP_OT_simulate", None) is None or not hasattr(bpy.types.Scene, "wisp_setup"):
        failures.append("the shot setup (WISP_OT_simulate, Scene.wisp_setup) is not registered")
    # The Simulate button reads the binary from these preferences: their bl_idname must be the
    # module Blender installed the add-on as (bl_ext.<repo>.wisp_blender for an extension).
    addon = bpy.context.preferences.addons.get(module)
    if addon is None or addon.preferences is None or not hasattr(addon.preferences, "wisp_binary"):
        failures.append(f"no wisp_binary preference under {module}")
    # Disable again: the handler is removed, and bpy 4.5 would hang at exit otherwise.
    addon_utils.disable(module)
    if any(getattr(h, "__name__", "") == "wisp_on_frame_change" for h in bpy.app.handlers.frame_change_pre):
        failures.append("the frame handler survived disabling the add-on")
    for f in failures:
        print(f"FAIL {f}")
    print(f"{tag}: {0 if failures else 1} passed, {1 if failures else 0} failed")
    return 1 if failures else 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
