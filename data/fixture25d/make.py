#!/usr/bin/env python3
"""Build the geometry of the 2.5D fixture example (data/fixture25d.toml; paper 4.4, 5.6,
Figs. 11, 17-19): six clamps around an 80 x 60 x 6 mm plate stock and the head of a 2-axis
cutting machine (a wire or beam at the tool point, x = y = 0, under a round head).

Units are mm. Every mesh is a closed, outward-oriented prism (boxes and a 24-sided cylinder).
Run it from anywhere: `python3 data/fixture25d/make.py` rewrites the OBJ files beside it.
"""
import math
import os

HERE = os.path.dirname(os.path.abspath(__file__))


def prism(polygon, z0, z1):
    """Vertices and triangles of the prism over a counter-clockwise polygon, z0 < z1."""
    n = len(polygon)
    verts = [(x, y, z0) for x, y in polygon] + [(x, y, z1) for x, y in polygon]
    tris = []
    for i in range(1, n - 1):  # fans: bottom faces down, top faces up (convex polygons)
        tris.append((0, i + 1, i))
        tris.append((n, n + i, n + i + 1))
    for i in range(n):
        j = (i + 1) % n
        tris.append((i, j, n + j))
        tris.append((i, n + j, n + i))
    return verts, tris


def box(x0, y0, x1, y1, z0, z1):
    return prism([(x0, y0), (x1, y0), (x1, y1), (x0, y1)], z0, z1)


def write_obj(name, parts, comment):
    path = os.path.join(HERE, name)
    with open(path, "w") as f:
        f.write(f"# {comment}\n# Written by data/fixture25d/make.py; units mm.\n")
        base = 1
        for verts, tris in parts:
            for v in verts:
                f.write("v %.6g %.6g %.6g\n" % v)
            for t in tris:
                f.write("f %d %d %d\n" % tuple(base + i for i in t))
            base += len(verts)


# Clamps: 10 x 8 (long sides) or 10 x 10 mm blocks 16 mm tall that press on the stock's rim (4 mm over it), two on
# each long side and one on each short side, as in the paper's Fig. 11 setup.
CLAMPS = [
    (-6, 4, 4, 12), (-6, 48, 4, 56),        # left edge
    (76, 4, 86, 12), (76, 48, 86, 56),      # right edge
    (35, -6, 45, 4), (35, 56, 45, 66),      # bottom and top edges
]
for i, (x0, y0, x1, y1) in enumerate(CLAMPS, 1):
    write_obj(f"clamp{i}.obj", [box(x0, y0, x1, y1, 0, 16)], f"Clamp {i} of the 2.5D fixture example")

# The head: a cylinder of radius 7 mm from 9 mm (3 mm above the stock's top) to 40 mm, round
# the tool point. It clears the stock but not the clamps (16 mm tall).
R, N = 7.0, 24
circle = [(R * math.cos(2 * math.pi * k / N), R * math.sin(2 * math.pi * k / N)) for k in range(N)]
write_obj("head.obj", [prism(circle, 9, 40)], "Head of the 2-axis cutter, in the tool point's frame")
