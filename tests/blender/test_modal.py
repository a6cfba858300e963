"""The modal Simulate in Blender's window (Debian's 3.4 under a virtual display): progress, Esc.

    xvfb-run -a blender --factory-startup --enable-event-simulate -P test_modal.py -- WISP_BIN

Esc is sent with Window.event_simulate (which --enable-event-simulate allows) while wisp runs:
the operator must stop wisp with SIGINT and wait for it, leaving no cache, no partial cache and
no process. A second, small shot must then run to the end and be imported. Steps run on timers,
as the window's event loop must keep turning; the exit code is 1 when a check failed.
"""

import os
import shutil
import sys
import tempfile
import time
import traceback

import bpy

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)

import test_shot  # noqa: E402  (the same shot, registers the add-on)
from wisp_blender import shot_ops  # noqa: E402

if "--" in sys.argv[:-1]:
    os.environ["WISP_BIN"] = os.path.abspath(sys.argv[sys.argv.index("--") + 1])
TMP = tempfile.mkdtemp(prefix="wisp-modal-")
state = {"failed": 0, "deadline": 0.0}


def check(ok, what):
    print(("ok   " if ok else "FAIL ") + what, flush=True)
    state["failed"] += 0 if ok else 1


def invoke():
    window = bpy.context.window_manager.windows[0]
    with bpy.context.temp_override(window=window, area=window.screen.areas[0]):
        return bpy.ops.wisp.simulate("INVOKE_DEFAULT")


def start_long():
    scene = test_shot.make_shot(count=200_000)
    scene.frame_end = 400
    scene.wisp_setup.keyframes[0].frame_end = 390
    bpy.ops.wm.save_as_mainfile(filepath=os.path.join(TMP, "modal.blend"))
    check(invoke() == {"RUNNING_MODAL"}, "Simulate is modal in a window")
    state["job"] = shot_ops.running_job()
    check(state["job"] is not None, "the modal operator follows a running wisp")
    try:
        invoke()
        refused = False
    except RuntimeError as err:  # an operator's ERROR report raises in scripts
        refused = "already running" in str(err)
    check(refused, "a second Simulate is refused while one runs")
    state["deadline"] = time.time() + 120
    return wait_for_progress


def wait_for_progress():
    job = state["job"]
    if job.progress() == 0.0 and job.running and time.time() < state["deadline"]:
        return 0.05
    check(job.running and 0 < job.progress() < 1, f"progress from wisp's output ({job.progress():.0%})")
    bpy.context.window_manager.windows[0].event_simulate(type="ESC", value="PRESS")
    return after_esc


def after_esc():
    job, folder = state["job"], os.path.join(TMP, "wisp", "Scene")
    check(
        job.proc.returncode is not None and job.proc.pid not in test_shot.child_pids(),
        "Esc stopped wisp",
    )
    check(shot_ops.running_job() is None, "nothing left running")
    check(
        sorted(os.listdir(folder)) == ["Scene.json", "meshes"],
        f"no cache, no partial cache: {os.listdir(folder)}",
    )
    check("cancelled" in bpy.context.scene.wisp_setup.status, "the panel says cancelled")
    scene = bpy.context.scene
    scene.frame_end, scene.wisp_setup.keyframes[0].frame_end = 40, 28
    scene.wisp_setup.groups[0].count = 500
    check(invoke() == {"RUNNING_MODAL"}, "a new Simulate starts")
    state["deadline"] = time.time() + 120
    return wait_for_finish


def wait_for_finish():
    if shot_ops.running_job() is not None and time.time() < state["deadline"]:
        return 0.1
    return imported


def imported():
    points = [o for o in bpy.data.objects if o.wisp.role == "POINTS"]
    check(len(points) == 1, "the finished run is imported")
    bpy.context.scene.frame_set(test_shot.KEY_END)
    inside = test_shot.shot_meshes.inside_torus(
        test_shot.evaluated_points(points[0]), tolerance=0.01, **test_shot.TORUS
    )
    check(len(inside) == 500 and inside.all(), "every particle inside the torus at the keyframe's end")
    return None


def run(step):
    """A timer running ``step``: a float polls it again that much later, a function runs next."""

    def timer():
        try:
            following = step()
        except Exception:  # noqa: BLE001 - reported, then Blender must still quit
            traceback.print_exc()
            state["failed"] += 1
            following = None
        if isinstance(following, float):
            return following
        if following is not None:
            bpy.app.timers.register(run(following), first_interval=0.5, persistent=True)
            return None
        job = shot_ops.running_job()
        if job is not None:
            job.cancel()
        print(f"{state['failed']} failed", flush=True)
        shutil.rmtree(TMP, ignore_errors=True)
        os._exit(1 if state["failed"] else 0)  # quit_blender would exit 0 whatever happened

    return timer


# Persistent: make_shot loads factory settings, which drops ordinary timers.
bpy.app.timers.register(run(start_long), first_interval=1.0, persistent=True)
