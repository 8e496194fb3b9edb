//! Boundary conditions in physical units: regions that select grid nodes, supports and loads.

use std::fmt;
use std::sync::Arc;

use glam::DVec3;

use crate::error::{Error, Result};
use crate::fea::lattice::Lattice;
use crate::geom::{GridSpec, Solid};

/// A face of the domain box.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Face {
    /// Axis normal to the face: 0, 1 or 2.
    pub axis: usize,
    /// `true` for the face at the maximum coordinate.
    pub max: bool,
}

impl Face {
    /// Parse `"x-"`, `"x+"`, `"y-"`, `"y+"`, `"z-"`, `"z+"` (also `xmin`, `xmax`, …).
    pub fn parse(s: &str) -> Result<Face> {
        let t = s.trim().to_ascii_lowercase();
        let axis = match t.chars().next() {
            Some('x') => 0,
            Some('y') => 1,
            Some('z') => 2,
            _ => return Err(Self::bad(s)),
        };
        let max = match &t[1..] {
            "-" | "min" => false,
            "+" | "max" => true,
            _ => return Err(Self::bad(s)),
        };
        Ok(Face { axis, max })
    }

    fn bad(s: &str) -> Error {
        Error::Invalid(format!(
            "face {s:?} is not one of x-, x+, y-, y+, z-, z+ (or xmin, xmax, ...)"
        ))
    }

    /// The outward unit normal.
    pub fn normal(&self) -> DVec3 {
        let mut n = DVec3::ZERO;
        n[self.axis] = if self.max { 1.0 } else { -1.0 };
        n
    }
}

impl fmt::Display for Face {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let a = ["x", "y", "z"][self.axis];
        write!(f, "{a}{}", if self.max { "+" } else { "-" })
    }
}

/// Which grid nodes a support or load acts on.
#[derive(Clone)]
pub enum Region {
    /// The nodes inside an axis-aligned box, boundary included (with a round-off tolerance).
    Box {
        /// Minimum corner.
        min: DVec3,
        /// Maximum corner.
        max: DVec3,
    },
    /// The nodes on a face of the domain.
    Face(Face),
    /// The single node nearest to a point (which must lie in the domain).
    Point(DVec3),
    /// The nodes inside a solid (e.g. a closed mesh).
    Solid(Arc<dyn Solid + Send + Sync>),
}

impl fmt::Debug for Region {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Region::Box { min, max } => write!(f, "box {min} .. {max}"),
            Region::Face(face) => write!(f, "face {face}"),
            Region::Point(p) => write!(f, "point {p}"),
            Region::Solid(_) => write!(f, "solid"),
        }
    }
}

/// Position of node `(i, j, k)`.
pub fn node_position(grid: &GridSpec, c: [usize; 3]) -> DVec3 {
    grid.origin + DVec3::new(c[0] as f64, c[1] as f64, c[2] as f64) * grid.spacing
}

impl Region {
    /// The nodes of `lat` (on `grid`) that this region selects, in increasing order.
    pub fn select(&self, grid: &GridSpec, lat: &Lattice) -> Result<Vec<usize>> {
        let tol = 1e-6 * grid.spacing;
        let n = lat.num_nodes();
        let nodes = lat.nodes_per_axis();
        Ok(match self {
            Region::Box { min, max } => {
                if !(min.is_finite() && max.is_finite()) || max.cmplt(*min).any() {
                    return Err(Error::Invalid(format!(
                        "box {min} .. {max} is not a box with min <= max"
                    )));
                }
                (0..n)
                    .filter(|&v| {
                        let p = node_position(grid, lat.node_coords(v));
                        (0..lat.dim).all(|a| p[a] >= min[a] - tol && p[a] <= max[a] + tol)
                    })
                    .collect()
            }
            Region::Face(face) => {
                if face.axis >= lat.dim {
                    return Err(Error::Invalid(format!(
                        "face {face} does not exist in a 2D problem"
                    )));
                }
                let at = if face.max { nodes[face.axis] - 1 } else { 0 };
                (0..n)
                    .filter(|&v| lat.node_coords(v)[face.axis] == at)
                    .collect()
            }
            Region::Point(p) => {
                if !p.is_finite() {
                    return Err(Error::Invalid(format!("point {p} is not finite")));
                }
                let q = (*p - grid.origin) / grid.spacing;
                let mut c = [0usize; 3];
                for a in 0..lat.dim {
                    let r = q[a].round();
                    if r < -1e-6
                        || r > (nodes[a] - 1) as f64 + 1e-6
                        || (q[a] - r).abs() > 0.5 + 1e-9
                    {
                        return Err(Error::Invalid(format!(
                            "point {p} lies outside the domain {} .. {}",
                            grid.origin,
                            grid.max()
                        )));
                    }
                    c[a] = r.max(0.0) as usize;
                }
                vec![lat.node(c[0], c[1], c[2])]
            }
            Region::Solid(s) => {
                let pts: Vec<DVec3> = (0..n)
                    .map(|v| node_position(grid, lat.node_coords(v)))
                    .collect();
                s.classify(&pts)
                    .into_iter()
                    .enumerate()
                    .filter_map(|(v, inside)| inside.then_some(v))
                    .collect()
            }
        })
    }
}

/// A support: the selected nodes have the listed axes fixed (zero displacement).
#[derive(Clone, Debug)]
pub struct Support {
    /// Name used in messages and reports.
    pub name: String,
    /// Where.
    pub region: Region,
    /// Which axes are fixed (x, y, z); all three is a clamp, one or two a roller.
    pub fix: [bool; 3],
}

/// What a load applies.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum LoadKind {
    /// A total force (force units), shared equally by the selected nodes.
    Force(DVec3),
    /// A pressure (force per area) on a domain face, pushing inward; consistent nodal forces.
    Pressure(f64),
    /// A body acceleration (e.g. gravity), times the material density; acts on every element.
    Gravity(DVec3),
}

/// A load in a named load case.
#[derive(Clone, Debug)]
pub struct Load {
    /// Name used in messages and reports.
    pub name: String,
    /// The load case it belongs to (cases are solved one after the other).
    pub case: String,
    /// Where (ignored by gravity).
    pub region: Region,
    /// What.
    pub kind: LoadKind,
}
