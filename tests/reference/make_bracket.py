"""Write data/bracket.obj: a CAD-like bracket (plate, two bosses, holes, a slot) with manifold3d.

The envelope of the oblique-rotation case of `cargo bench --bench unsweep`: a 40 x 30 x 8 plate
with rounded-off corners (chamfered), two cylindrical bosses 17 high on it, a hole through each
boss and the plate, four corner holes, and a slot through the plate; circles as 72-gons. Run
`python3 tests/reference/make_bracket.py` from the repository root to regenerate it.
"""

import os

import manifold3d as m3d
import numpy as np

N = 72
plate = m3d.Manifold.cube([40.0, 30.0, 8.0])
# Chamfer the four vertical edges: subtract rotated boxes at the corners.
for x, y in [(0, 0), (40, 0), (0, 30), (40, 30)]:
    c = m3d.Manifold.cube([6.0, 6.0, 20.0], center=True).rotate([0, 0, 45]).translate([x, y, 4])
    plate = plate - c
boss = lambda x, y: m3d.Manifold.cylinder(17.0, 5.0, 5.0, N).translate([x, y, 8.0])
hole = lambda x, y, r: m3d.Manifold.cylinder(40.0, r, r, N).translate([x, y, -5.0])
part = plate + boss(11.0, 15.0) + boss(29.0, 15.0)
for x, y in [(11.0, 15.0), (29.0, 15.0)]:
    part = part - hole(x, y, 2.5)
for x, y in [(5.5, 5.5), (34.5, 5.5), (5.5, 24.5), (34.5, 24.5)]:
    part = part - hole(x, y, 2.0)
slot = m3d.Manifold.cube([12.0, 4.0, 40.0]).translate([14.0, 22.0, -5.0])
slot = slot + hole(14.0, 24.0, 2.0) + hole(26.0, 24.0, 2.0)
part = part - slot
mesh = part.to_mesh()
v = np.asarray(mesh.vert_properties)[:, :3]
t = np.asarray(mesh.tri_verts)
out = os.path.join(os.path.dirname(__file__), "..", "..", "data", "bracket.obj")
with open(out, "w") as f:
    f.write("# CAD-like bracket from tests/reference/make_bracket.py (manifold3d)\n")
    for p in v:
        f.write("v %.17g %.17g %.17g\n" % tuple(p))
    for a, b, c in t:
        f.write("f %d %d %d\n" % (a + 1, b + 1, c + 1))
print(len(v), "vertices", len(t), "triangles, volume", part.volume(), "genus", part.genus())
