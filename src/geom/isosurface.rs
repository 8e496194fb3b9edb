//! Closed, oriented, manifold isosurfaces of scalar and occupancy grids (marching tetrahedra).
