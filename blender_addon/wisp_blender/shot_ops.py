"""Operators of the shot setup: add/remove list entries, export the scene file, simulate.

``wisp.simulate`` exports to ``//wisp/<scene>/<scene>.json`` (a temp folder for an unsaved
file), runs ``wisp run`` on it and shows the cache: imported the first time, reloaded after.
In background mode it runs to completion; interactively it is modal (progress in the status
bar, Esc cancels with SIGINT, which makes wisp remove its partial cache).
"""

import os
import tempfile

import bpy
from bpy.props import EnumProperty, StringProperty
from bpy_extras.io_utils import ExportHelper

from . import runner, setup

LISTS = (("GROUPS", "Groups", ""), ("KEYFRAMES", "Keyframes", ""))
# The job of the modal Simulate while it runs: one at a time (they would write the same cache).
_modal = {"job": None}


def running_job():
    """The wisp run the modal Simulate is following, or None."""
    job = _modal["job"]
    return job if job is not None and job.running else None


def _list_and_index(settings, which):
    return (
        (settings.groups, "active_group")
        if which == "GROUPS"
        else (settings.keyframes, "active_keyframe")
    )


class WISP_OT_shot_add(bpy.types.Operator):
    """Add a group or keyframe to the wisp shot"""

    bl_idname = "wisp.shot_add"
    bl_label = "Add"
    bl_options = {"REGISTER", "UNDO"}
    which: EnumProperty(items=LISTS)

    def execute(self, context):
        settings = context.scene.wisp_setup
        items, index = _list_and_index(settings, self.which)
        item = items.add()
        if self.which == "GROUPS":
            item.name = f"group{len(items)}"
            # Births over the scene's range until changed, as keyframes start on it.
            item.emission_frame_start, item.emission_frame_end = (
                context.scene.frame_start,
                context.scene.frame_end,
            )
        else:
            item.group = settings.groups[settings.active_group].name if len(settings.groups) else ""
            item.frame_start, item.frame_end = context.scene.frame_start, context.scene.frame_end
        setattr(settings, index, len(items) - 1)
        return {"FINISHED"}


class WISP_OT_shot_remove(bpy.types.Operator):
    """Remove the selected group or keyframe from the wisp shot"""

    bl_idname = "wisp.shot_remove"
    bl_label = "Remove"
    bl_options = {"REGISTER", "UNDO"}
    which: EnumProperty(items=LISTS)

    def execute(self, context):
        settings = context.scene.wisp_setup
        items, index = _list_and_index(settings, self.which)
        at = getattr(settings, index)
        if 0 <= at < len(items):
            items.remove(at)
            setattr(settings, index, max(0, min(at, len(items) - 1)))
        return {"FINISHED"}


def export(context, path):
    """Write the scene file and its meshes at ``path``; returns the warnings. Raises ExportError."""
    from . import shot_gather

    shot, warnings = shot_gather.shot_from_scene(context)
    setup.write_shot(shot, path)
    return warnings


def _report_outcome(op, settings, level, message):
    settings.status = message if level == "INFO" else ""
    settings.last_error = message if level == "ERROR" else ""
    op.report({level}, message)


class WISP_OT_export_scene(bpy.types.Operator, ExportHelper):
    """Write the wisp scene file (JSON) and the meshes it needs beside it, for wisp run or wisp farm"""

    bl_idname = "wisp.export_scene"
    bl_label = "Export wisp Scene"
    filename_ext = ".json"
    filter_glob: StringProperty(default="*.json", options={"HIDDEN"})

    def execute(self, context):
        settings = context.scene.wisp_setup
        try:
            warnings = export(context, bpy.path.abspath(self.filepath))
        except (setup.ExportError, OSError) as err:
            _report_outcome(self, settings, "ERROR", f"wisp: {err}")
            return {"CANCELLED"}
        for warning in warnings:
            self.report({"WARNING"}, f"wisp: {warning}")
        _report_outcome(self, settings, "INFO", f"wisp: wrote {self.filepath}")
        return {"FINISHED"}


def shot_folder(scene):
    """``//wisp/<scene>/`` beside the .blend, or a temp folder for an unsaved file."""
    name = bpy.path.clean_name(scene.name)
    if bpy.data.filepath:
        return bpy.path.abspath(f"//wisp/{name}")
    return os.path.join(tempfile.gettempdir(), "wisp-blender", name)


def start_job(context):
    """Export the shot and start ``wisp run`` on it; returns (job, warnings)."""
    from . import shot_props

    binary = runner.find_binary(shot_props.binary_preference(context))
    folder = shot_folder(context.scene)
    path = os.path.join(folder, os.path.basename(folder) + ".json")
    warnings = export(context, path)
    # No checkpoints: a cancelled run then leaves no hidden partial cache kept for --resume.
    return runner.Job(binary, path, ["--checkpoint-every", "0"]), warnings


def show_cache(context, scene_path):
    """Import the cache of ``scene_path``, or reload the points object imported from it before.

    The scene keeps its own frame range and rate: cache frame N shows at frame_start + N - 1."""
    from . import build, handlers

    scene = context.scene
    manifest_path = os.path.realpath(os.path.join(os.path.splitext(scene_path)[0], "manifest.json"))
    keep = (scene.frame_start, scene.frame_end, scene.render.fps, scene.render.fps_base)
    handlers.forget_manifests()
    obj = next(
        (
            o
            for o in bpy.data.objects
            if o.wisp.role == "POINTS"
            and os.path.realpath(bpy.path.abspath(o.wisp.cache_path)) == manifest_path
        ),
        None,
    )
    if obj is None:
        obj = build.import_cache(context, manifest_path)
    scene.frame_start, scene.frame_end, scene.render.fps, scene.render.fps_base = keep
    obj.wisp.frame_offset = scene.frame_start - 1
    build.apply_instance(obj)
    handlers.refresh_object(obj, scene, force=True)
    return obj


def _stop_ui(op, context):
    """Remove the modal operator's timer and status text (none in background mode)."""
    timer = getattr(op, "_timer", None)
    if timer is not None:
        context.window_manager.event_timer_remove(timer)
        op._timer = None
    if context.workspace is not None:
        context.workspace.status_text_set(None)


def finish(op, context, job):
    """After wisp exited: show the cache, or report wisp's error (status bar, console, panel)."""
    from . import cache

    settings = context.scene.wisp_setup
    code = job.wait()
    if code != 0:
        lines = job.error_text().splitlines() or [f"exit code {code}"]
        _report_outcome(op, settings, "ERROR", f"wisp run failed: {lines[-1]}")
        return {"CANCELLED"}
    try:
        obj = show_cache(context, job.scene_path)
    except cache.CacheError as err:
        _report_outcome(op, settings, "ERROR", f"wisp: {err}")
        return {"CANCELLED"}
    _report_outcome(
        op, settings, "INFO", f"wisp: simulated {os.path.basename(job.scene_path)} into {obj.name}"
    )
    return {"FINISHED"}


class WISP_OT_simulate(bpy.types.Operator):
    """Export the shot, run wisp on it and import (or reload) the cache. Esc cancels"""

    bl_idname = "wisp.simulate"
    bl_label = "Simulate"

    def _start(self, context):
        settings = context.scene.wisp_setup
        try:
            self._job, warnings = start_job(context)
        except (setup.ExportError, runner.RunnerError, OSError) as err:
            self._job = None
            _report_outcome(self, settings, "ERROR", f"wisp: {err}")
            return False
        for warning in warnings:
            self.report({"WARNING"}, f"wisp: {warning}")
        settings.last_error = ""
        return True

    def execute(self, context):
        # Background mode and scripts: run to completion before returning.
        if not self._start(context):
            return {"CANCELLED"}
        return finish(self, context, self._job)

    def invoke(self, context, event):
        if bpy.app.background or context.window is None:
            return self.execute(context)
        if running_job() is not None:
            self.report({"ERROR"}, "wisp: a simulation is already running (Esc cancels it)")
            return {"CANCELLED"}
        if not self._start(context):
            return {"CANCELLED"}
        _modal["job"] = self._job
        wm = context.window_manager
        self._timer = wm.event_timer_add(0.25, window=context.window)
        wm.modal_handler_add(self)
        return {"RUNNING_MODAL"}

    def modal(self, context, event):
        if event.type == "ESC":
            self.cancel(context)
            return {"CANCELLED"}
        if event.type != "TIMER":
            return {"PASS_THROUGH"}
        job = self._job
        if job.running:
            context.workspace.status_text_set(
                f"wisp: frame {job.frame}/{job.frames or '?'} ({job.progress():.0%}), Esc cancels"
            )
            return {"PASS_THROUGH"}
        _stop_ui(self, context)
        _modal["job"] = None
        return finish(self, context, job)

    def cancel(self, context):
        """Esc, or Blender ending the operator: SIGINT to wisp, which removes its partial cache."""
        _stop_ui(self, context)
        job, self._job = getattr(self, "_job", None), None
        if _modal["job"] is job:
            _modal["job"] = None
        if job is None:
            return
        stopped = job.cancel()
        message = "wisp: simulation cancelled" + (
            "" if stopped else " (wisp did not stop on SIGINT: killed)"
        )
        _report_outcome(self, context.scene.wisp_setup, "WARNING", message)
        context.scene.wisp_setup.status = message


_CLASSES = (WISP_OT_shot_add, WISP_OT_shot_remove, WISP_OT_export_scene, WISP_OT_simulate)


def register():
    for cls in _CLASSES:
        bpy.utils.register_class(cls)


def unregister():
    job = running_job()
    if job is not None:  # disabling the add-on must not leave wisp running
        job.cancel()
    _modal["job"] = None
    for cls in reversed(_CLASSES):
        bpy.utils.unregister_class(cls)
