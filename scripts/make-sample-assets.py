#!/usr/bin/env python3
"""Write the assets of the shape samples into samples/assets/ (Python 3 standard library only).

    python3 scripts/make-sample-assets.py

- sun.png    64x64 RGBA: a disc in warm concentric bands on a transparent background
             (samples/image_morph.json: the image that dissolves and re-forms).
- ocean.png  64x64 RGB: blue-green waves (the colours the particles change to).
- torus.obj  closed torus, R 0.5 m, r 0.2 m, 32 x 16 segments (samples/mesh_fill.json: volume fill).
- ball.glb   closed icosphere, radius 0.45 m, 320 triangles (samples/mesh_fill.json: surface coat).

The output is deterministic: re-running rewrites identical files, so the
committed copies can be checked against a fresh run.
"""
import json
import math
import os
import struct
import zlib

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
OUT = os.path.join(ROOT, "samples", "assets")


def png(path, width, height, channels, pixel):
    """Write an 8-bit PNG; pixel(x, y) returns a tuple of `channels` ints 0-255."""
    raw = bytearray()
    for y in range(height):
        raw.append(0)  # filter: none
        for x in range(width):
            raw.extend(pixel(x, y))
    color_type = {3: 2, 4: 6}[channels]

    def chunk(tag, data):
        body = tag + data
        return struct.pack(">I", len(data)) + body + struct.pack(">I", zlib.crc32(body) & 0xFFFFFFFF)

    ihdr = struct.pack(">IIBBBBB", width, height, 8, color_type, 0, 0, 0)
    data = b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", ihdr) + chunk(b"IDAT", zlib.compress(bytes(raw), 9)) + chunk(b"IEND", b"")
    with open(path, "wb") as f:
        f.write(data)


def sun(x, y):
    cx = cy = 31.5
    d = math.hypot(x - cx, y - cy)
    if d > 29.5:
        return (0, 0, 0, 0)
    band = int(d / 5.0) % 2
    warm = [(255, 214, 64), (240, 96, 32)][band]
    # An eye-like dark spot keeps the image asymmetric, so a mirrored re-forming would show.
    if math.hypot(x - 22, y - 22) < 4:
        warm = (60, 20, 10)
    return warm + (255,)


def ocean(x, y):
    wave = 0.5 + 0.5 * math.sin(x * 0.35 + 3.0 * math.sin(y * 0.15))
    r = int(20 + 40 * wave)
    g = int(90 + 120 * (y / 63.0))
    b = int(160 + 90 * wave)
    return (r, g, b)


def torus_obj(path, R=0.5, r=0.2, nu=32, nv=16):
    lines = ["# wisp sample asset: closed torus, R %g m, r %g m" % (R, r)]
    for i in range(nu):
        u = 2 * math.pi * i / nu
        for j in range(nv):
            v = 2 * math.pi * j / nv
            x = (R + r * math.cos(v)) * math.cos(u)
            z = (R + r * math.cos(v)) * math.sin(u)
            y = r * math.sin(v)
            lines.append("v %.6f %.6f %.6f" % (x, y, z))
    for i in range(nu):
        for j in range(nv):
            a = i * nv + j + 1
            b = ((i + 1) % nu) * nv + j + 1
            c = ((i + 1) % nu) * nv + (j + 1) % nv + 1
            d = i * nv + (j + 1) % nv + 1
            lines.append("f %d %d %d %d" % (a, d, c, b))
    with open(path, "w") as f:
        f.write("\n".join(lines) + "\n")


def icosphere(levels=2, radius=0.45):
    t = (1 + 5 ** 0.5) / 2
    verts = [(-1, t, 0), (1, t, 0), (-1, -t, 0), (1, -t, 0), (0, -1, t), (0, 1, t),
             (0, -1, -t), (0, 1, -t), (t, 0, -1), (t, 0, 1), (-t, 0, -1), (-t, 0, 1)]
    faces = [(0, 11, 5), (0, 5, 1), (0, 1, 7), (0, 7, 10), (0, 10, 11), (1, 5, 9), (5, 11, 4),
             (11, 10, 2), (10, 7, 6), (7, 1, 8), (3, 9, 4), (3, 4, 2), (3, 2, 6), (3, 6, 8),
             (3, 8, 9), (4, 9, 5), (2, 4, 11), (6, 2, 10), (8, 6, 7), (9, 8, 1)]
    verts = [tuple(c / math.sqrt(sum(k * k for k in v)) for c in v) for v in verts]
    for _ in range(levels):
        mid = {}

        def midpoint(a, b):
            key = (min(a, b), max(a, b))
            if key not in mid:
                p = [(verts[a][k] + verts[b][k]) / 2 for k in range(3)]
                n = math.sqrt(sum(c * c for c in p))
                verts.append(tuple(c / n for c in p))
                mid[key] = len(verts) - 1
            return mid[key]

        new = []
        for a, b, c in faces:
            ab, bc, ca = midpoint(a, b), midpoint(b, c), midpoint(c, a)
            new += [(a, ab, ca), (b, bc, ab), (c, ca, bc), (ab, bc, ca)]
        faces = new
    return [tuple(radius * c for c in v) for v in verts], faces


def glb(path, verts, faces):
    pos = b"".join(struct.pack("<3f", *v) for v in verts)
    idx = b"".join(struct.pack("<3I", *f) for f in faces)
    f32 = [struct.unpack("<3f", struct.pack("<3f", *v)) for v in verts]
    lo = [min(v[k] for v in f32) for k in range(3)]
    hi = [max(v[k] for v in f32) for k in range(3)]
    doc = {
        "asset": {"version": "2.0", "generator": "wisp scripts/make-sample-assets.py"},
        "scene": 0,
        "scenes": [{"nodes": [0]}],
        "nodes": [{"name": "ball", "mesh": 0}],
        "meshes": [{"name": "ball", "primitives": [{"attributes": {"POSITION": 0}, "indices": 1, "mode": 4}]}],
        "accessors": [
            {"bufferView": 0, "componentType": 5126, "count": len(verts), "type": "VEC3", "min": lo, "max": hi},
            {"bufferView": 1, "componentType": 5125, "count": 3 * len(faces), "type": "SCALAR"},
        ],
        "bufferViews": [
            {"buffer": 0, "byteOffset": 0, "byteLength": len(pos), "target": 34962},
            {"buffer": 0, "byteOffset": len(pos), "byteLength": len(idx), "target": 34963},
        ],
        "buffers": [{"byteLength": len(pos) + len(idx)}],
    }
    text = json.dumps(doc, separators=(",", ":"), sort_keys=True).encode()
    text += b" " * (-len(text) % 4)
    binary = pos + idx
    binary += b"\0" * (-len(binary) % 4)
    total = 12 + 8 + len(text) + 8 + len(binary)
    with open(path, "wb") as f:
        f.write(struct.pack("<4sII", b"glTF", 2, total))
        f.write(struct.pack("<I4s", len(text), b"JSON") + text)
        f.write(struct.pack("<I4s", len(binary), b"BIN\0") + binary)


def main():
    os.makedirs(OUT, exist_ok=True)
    png(os.path.join(OUT, "sun.png"), 64, 64, 4, sun)
    png(os.path.join(OUT, "ocean.png"), 64, 64, 3, ocean)
    torus_obj(os.path.join(OUT, "torus.obj"))
    v, f = icosphere()
    glb(os.path.join(OUT, "ball.glb"), v, f)
    for name in sorted(os.listdir(OUT)):
        print("wrote", os.path.join("samples", "assets", name))


if __name__ == "__main__":
    main()
