#!/usr/bin/env python3
"""Write the 10^8-cell analysis of the README (issue 23): a hollow sphere as a mesh domain.

    python3 examples/big_shell.py DIR
    /usr/bin/time -v target/release/feasible analyze DIR/shell.toml --out DIR/out -v

The sphere has outer radius 232 and a wall of 7.7 (voxel 1): 464^3 = 99,897,344 cells in its
box, about 5.04 million in the part. Two UV spheres (96 x 192 segments each, the inner one
facing inwards) make one closed mesh. No dependencies beyond the standard library.
"""
import math
import pathlib
import sys


def sphere(radius, rings, segments, inward, first):
    """Vertices and triangles (0-based, offset by `first`) of a UV sphere."""
    verts = [(0.0, 0.0, radius)]
    for i in range(1, rings):
        th = math.pi * i / rings
        for j in range(segments):
            ph = 2 * math.pi * j / segments
            verts.append((radius * math.sin(th) * math.cos(ph),
                          radius * math.sin(th) * math.sin(ph),
                          radius * math.cos(th)))
    verts.append((0.0, 0.0, -radius))
    bottom = len(verts) - 1

    def at(i, j):
        return 1 + (i - 1) * segments + j % segments

    tris = [(0, at(1, j), at(1, j + 1)) for j in range(segments)]
    for i in range(1, rings - 1):
        for j in range(segments):
            a, b, c, d = at(i, j), at(i, j + 1), at(i + 1, j), at(i + 1, j + 1)
            tris += [(a, c, d), (a, d, b)]
    tris += [(at(rings - 1, j), bottom, at(rings - 1, j + 1)) for j in range(segments)]
    if inward:
        tris = [(a, c, b) for a, b, c in tris]
    return verts, [(a + first, b + first, c + first) for a, b, c in tris]


PROBLEM = """# A hollow sphere (outer radius 232, wall 7.7 voxels) as the domain: about 10^8 cells in its
# box, about 5x10^6 of them in the part (examples/big_shell.py).
material = "Ti6Al4V"
[domain]
mesh = "shell.obj"
voxel = 1.0
[[support]]
name = "base"
region = { box = { min = [-80, -80, -240], max = [80, 80, -200] } }
[[load]]
name = "top"
region = { box = { min = [-40, -40, 215], max = [40, 40, 240] } }
force = [0, 0, -1000]
"""


def main():
    out = pathlib.Path(sys.argv[1] if len(sys.argv) > 1 else ".")
    out.mkdir(parents=True, exist_ok=True)
    outer_v, outer_t = sphere(232.0, 96, 192, False, 0)
    inner_v, inner_t = sphere(224.3, 96, 192, True, len(outer_v))
    with open(out / "shell.obj", "w") as f:
        for v in outer_v + inner_v:
            f.write("v %.6f %.6f %.6f\n" % v)
        for a, b, c in outer_t + inner_t:
            f.write("f %d %d %d\n" % (a + 1, b + 1, c + 1))
    (out / "shell.toml").write_text(PROBLEM)
    print(f"wrote {out / 'shell.obj'} ({len(outer_t) + len(inner_t)} triangles) and {out / 'shell.toml'}")


if __name__ == "__main__":
    main()
