#!/usr/bin/env python3
"""Build the installable wisp Blender zip: target/blender/wisp_blender-VERSION.zip.

    python3 scripts/blender/build_zip.py [--out DIR]

The zip holds one top-level folder, wisp_blender/, with blender_manifest.toml and bl_info
inside: Blender 4.2+ installs it as an extension (Get Extensions > Install from Disk), and
Blender 3.4-4.1 as a legacy add-on (Preferences > Add-ons > Install). Entries are sorted and
timestamped 1980-01-01, so the same sources give the same bytes.
"""

import argparse
import os
import re
import sys
import zipfile

ROOT = os.path.normpath(os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", ".."))
PACKAGE = os.path.join(ROOT, "blender_addon", "wisp_blender")


def version():
    with open(os.path.join(PACKAGE, "blender_manifest.toml"), encoding="utf-8") as fh:
        match = re.search(r'^version\s*=\s*"([^"]+)"', fh.read(), re.M)
    if not match:
        raise SystemExit("build_zip: blender_manifest.toml has no version")
    return match.group(1)


def files():
    out = []
    for dirpath, dirnames, filenames in os.walk(PACKAGE):
        dirnames[:] = sorted(d for d in dirnames if d != "__pycache__")
        for name in sorted(filenames):
            if name.endswith((".pyc", ".pyo")) or name.startswith("."):
                continue
            out.append(os.path.join(dirpath, name))
    return out


def build(out_dir):
    os.makedirs(out_dir, exist_ok=True)
    target = os.path.join(out_dir, f"wisp_blender-{version()}.zip")
    tmp = target + ".tmp"
    with zipfile.ZipFile(tmp, "w", zipfile.ZIP_DEFLATED) as zf:
        for path in files():
            arc = os.path.join("wisp_blender", os.path.relpath(path, PACKAGE)).replace(os.sep, "/")
            info = zipfile.ZipInfo(arc, date_time=(1980, 1, 1, 0, 0, 0))
            info.external_attr = 0o644 << 16
            info.compress_type = zipfile.ZIP_DEFLATED
            with open(path, "rb") as fh:
                zf.writestr(info, fh.read())
    os.replace(tmp, target)
    return target


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--out", default=os.path.join(ROOT, "target", "blender"), help="output folder (default target/blender/)"
    )
    args = parser.parse_args(argv)
    print(build(args.out))
    return 0


if __name__ == "__main__":
    sys.exit(main())
