"""Closed test meshes in Blender axes (+Z up) for the shot tests, and the torus's inside test.

Used by the bpy-free tests (test_setup.py) to stand in for Blender's evaluated objects, and by
the in-Blender test (test_shot.py) for the analytic check of its torus.
"""

import numpy as np


def uv_sphere(center=(0.0, 0.0, 0.0), radius=1.0, rings=12, segments=24):
    """A closed UV sphere: vertices (N, 3), triangles (M, 3), outward."""
    verts = [(0.0, 0.0, radius)]
    for i in range(1, rings):
        theta = np.pi * i / rings
        for j in range(segments):
            phi = 2 * np.pi * j / segments
            verts.append(
                (
                    radius * np.sin(theta) * np.cos(phi),
                    radius * np.sin(theta) * np.sin(phi),
                    radius * np.cos(theta),
                )
            )
    verts.append((0.0, 0.0, -radius))
    tris = []
    ring = lambda i, j: 1 + (i - 1) * segments + (j % segments)  # noqa: E731
    for j in range(segments):
        tris.append((0, ring(1, j), ring(1, j + 1)))
        tris.append((len(verts) - 1, ring(rings - 1, j + 1), ring(rings - 1, j)))
    for i in range(1, rings - 1):
        for j in range(segments):
            a, b, c, d = ring(i, j), ring(i, j + 1), ring(i + 1, j + 1), ring(i + 1, j)
            tris += [(a, d, c), (a, c, b)]
    return np.asarray(verts) + np.asarray(center), np.asarray(tris, dtype=np.int32)


def torus(center=(0.0, 0.0, 0.0), major=1.0, minor=0.25, major_segments=48, minor_segments=12):
    """A closed torus around the Z axis (as Blender's Add > Mesh > Torus)."""
    verts, tris = [], []
    for i in range(major_segments):
        u = 2 * np.pi * i / major_segments
        for j in range(minor_segments):
            v = 2 * np.pi * j / minor_segments
            r = major + minor * np.cos(v)
            verts.append((r * np.cos(u), r * np.sin(u), minor * np.sin(v)))
    idx = lambda i, j: (i % major_segments) * minor_segments + (j % minor_segments)  # noqa: E731
    for i in range(major_segments):
        for j in range(minor_segments):
            a, b, c, d = idx(i, j), idx(i + 1, j), idx(i + 1, j + 1), idx(i, j + 1)
            tris += [(a, b, c), (a, c, d)]
    return np.asarray(verts) + np.asarray(center), np.asarray(tris, dtype=np.int32)


def inside_torus(points, center, major, minor, tolerance):
    """Per point: inside the analytic torus around +Z at ``center`` (Blender axes), with slack.

    A faceted torus's flat faces cut up to minor * (1 - cos(pi / minor_segments)) inside the
    tube and its inner chords up to (major - minor) * (1 - cos(pi / major_segments)) outside
    it: ``tolerance`` covers those."""
    p = np.asarray(points, dtype=np.float64) - np.asarray(center)
    ring = np.hypot(p[:, 0], p[:, 1]) - major
    return np.hypot(ring, p[:, 2]) <= minor + tolerance
