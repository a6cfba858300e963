"""Running ``wisp run`` from Blender (no bpy): find the binary, follow its progress, cancel it.

wisp prints ``wisp: frame N/M (...)`` lines on stderr when stderr is not a terminal, and on
SIGINT stops, removes its partial cache and exits; ``Job`` reads those lines on a thread so the
Blender UI never blocks on the pipe.
"""

import os
import re
import shutil
import signal
import subprocess
import threading

PROGRESS = re.compile(r"^wisp: frame (\d+)/(\d+)")


class RunnerError(Exception):
    """No binary, or one that cannot be started."""


def find_binary(preference=""):
    """The wisp binary: the addon preference, then $WISP_BIN, then ``wisp`` on PATH."""
    tried = []
    for source, path in (
        ("the addon preferences", preference),
        ("WISP_BIN", os.environ.get("WISP_BIN", "")),
    ):
        if path:
            path = os.path.expanduser(path)
            if os.path.isfile(path) and os.access(path, os.X_OK):
                return path
            tried.append(f"{source} names {path!r}, which is not an executable file")
    found = shutil.which("wisp")
    if found:
        return found
    tried.append("no `wisp` on PATH")
    raise RunnerError(
        "wisp binary not found: "
        + "; ".join(tried)
        + " (set it in Preferences > Add-ons > wisp, or set WISP_BIN)"
    )


class Job:
    """One ``wisp run SCENE`` in a subprocess."""

    def __init__(self, binary, scene_path, extra_args=()):
        self.scene_path = scene_path
        self.lines = []
        self.frame, self.frames = 0, 0
        self._lock = threading.Lock()
        try:
            self.proc = subprocess.Popen(
                [binary, "run", scene_path, *extra_args],
                stdin=subprocess.DEVNULL,
                stdout=subprocess.PIPE,
                stderr=subprocess.STDOUT,
                text=True,
                errors="replace",
            )
        except OSError as err:
            raise RunnerError(f"cannot start {binary}: {err}") from err
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()

    def _read(self):
        for line in self.proc.stdout:
            line = line.rstrip("\n")
            match = PROGRESS.match(line)
            with self._lock:
                if match:
                    self.frame, self.frames = int(match.group(1)), int(match.group(2))
                else:
                    self.lines.append(line)
        self.proc.stdout.close()

    @property
    def running(self):
        return self.proc.poll() is None

    def progress(self):
        """Fraction of frames written, 0-1 (0 until the first progress line)."""
        with self._lock:
            return self.frame / self.frames if self.frames else 0.0

    def wait(self, timeout=None):
        """Wait for the exit and the last output; returns the exit code."""
        code = self.proc.wait(timeout)
        self._reader.join()
        return code

    def error_text(self):
        """What wisp printed besides progress (its error line on failure)."""
        with self._lock:
            return "\n".join(line for line in self.lines if line.strip())

    def cancel(self, timeout=30.0):
        """SIGINT (wisp removes its partial cache), then wait; SIGKILL only if it hangs.

        Returns True when wisp stopped on the SIGINT."""
        if not self.running:
            self.wait()
            return True
        self.proc.send_signal(signal.SIGINT)
        try:
            self.wait(timeout)
            return True
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.wait()
            return False
