//! Point membership for triangle meshes: exact ray parity for closed meshes, fast winding numbers otherwise.
//!
//! * **Ray parity** (closed, manifold, oriented meshes; `parity`): a ray in a fixed, slightly
//!   irrational direction, traversed through the BVH, tested against triangles with the
//!   watertight test of Woop, Benthin and Wald 2013 (`ray`), so that a ray through an edge
//!   counts once and an exact hit on an edge or vertex is cast again in another direction. A
//!   coarse grid of cubes caches the state of every cube's centre, so most points need no ray or
//!   only a short segment.
//! * **Generalized winding number** (open or self-intersecting meshes, or on request; inside
//!   when w > 0.5), by one of two indexes that compute the same w:
//!   * **Capped** (`capped`, the default): each connected component of the boundary is capped
//!     by a cone, so that S = M ∪ C is closed and w_M = w_S − w_C, with w_S an integer — a signed
//!     count of crossings (never a parity, since S may cross itself), cached per cube of a grid
//!     — and w_C evaluated (fast winding number of the caps, exact near 0.5) only in the cubes
//!     where a bound on |w_C| reaches 0.45. Points within 1e-9 of w = 0.5, within rounding of a
//!     cap, or with no clean ray, get the plain path's answer.
//!   * **Plain** (`winding`): Barill et al. 2018, with a third-order far-field expansion per BVH
//!     node (β = 2) and exact solid angles (Van Oosterom–Strackee) near the query. Batches are
//!     decided a whole octree cell at a time where the mesh's boundary curve (`curve`) bounds
//!     how much w can vary. Used alone when the caps would be too large (more than 256
//!     triangles and more than a quarter of the mesh's, e.g. triangle soups), and behind the
//!     capped index for [`MeshSolid::winding_number`] and its fallbacks (built on first use).
//!
//! A [`MeshSolid`] holds the BVH and the index of the one method in use; batches are queried in
//! Z order (`morton`). A point on the surface itself (within rounding) may be reported either
//! way.

mod capped;
mod curve;
mod parity;
mod ray;
mod winding;

pub use winding::solid_angle;

use std::borrow::Cow;

use glam::DVec3;
use rayon::prelude::*;

use crate::error::{Error, Result};
use crate::geom::bvh::TriangleBvh;
use crate::geom::grid::{GridSpec, Occupancy};
use crate::geom::mesh::{Aabb, TriMesh};
use crate::geom::morton::morton_order;
use crate::geom::solid::Solid;
use crate::geom::validate::MeshReport;
use capped::CappedIndex;
use parity::{CellState, ParityIndex, voxelize_rows};
use winding::WindingIndex;

/// How a [`MeshSolid`] decides membership.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum PmcMethod {
    /// Ray parity if the mesh is closed, manifold and consistently oriented, else winding number.
    #[default]
    Auto,
    /// Ray parity (exact for closed meshes).
    Parity,
    /// Generalized winding number, inside when w > 0.5.
    Winding,
}

impl std::str::FromStr for PmcMethod {
    type Err = Error;
    fn from_str(s: &str) -> Result<Self> {
        match s {
            "auto" => Ok(PmcMethod::Auto),
            "parity" => Ok(PmcMethod::Parity),
            "winding" => Ok(PmcMethod::Winding),
            _ => Err(Error::Invalid(format!(
                "unknown point-membership method `{s}`; use auto, parity or winding"
            ))),
        }
    }
}

impl std::fmt::Display for PmcMethod {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            PmcMethod::Auto => "auto",
            PmcMethod::Parity => "parity",
            PmcMethod::Winding => "winding",
        })
    }
}

/// The acceleration structure of the method a [`MeshSolid`] uses.
#[derive(Clone, Debug)]
enum Index {
    /// Ray parity: the cube cache of centre states.
    Parity(ParityIndex),
    /// Winding number: far-field expansions per BVH node and the boundary curve.
    Winding(WindingIndex),
    /// Winding number through caps: w_S − w_C over the capped mesh (`capped`).
    Capped(Box<CappedIndex>),
}

/// Ray parity or winding number over one mesh, with the index of the method in use.
#[derive(Clone, Debug)]
pub struct MeshSolid {
    bvh: TriangleBvh,
    report: MeshReport,
    index: Index,
}

/// The welded mesh without its collapsed triangles, and its BVH.
struct Tree<'a> {
    mesh: Cow<'a, TriMesh>,
    bvh: TriangleBvh,
}

impl<'a> Tree<'a> {
    /// Drop the triangles of `welded` that repeat a vertex and build the BVH of the rest.
    fn new(welded: &'a TriMesh) -> Result<Tree<'a>> {
        let collapsed = |t: &[u32; 3]| t[0] == t[1] || t[1] == t[2] || t[0] == t[2];
        let mut mesh = Cow::Borrowed(welded);
        if welded.triangles.par_iter().any(collapsed) {
            mesh.to_mut().triangles.retain(|t| !collapsed(t));
        }
        if mesh.triangles.is_empty() {
            return Err(Error::Invalid(
                "the mesh has no triangles (after merging coincident vertices), so it bounds no solid"
                    .into(),
            ));
        }
        let bvh = TriangleBvh::new(&mesh);
        Ok(Tree { mesh, bvh })
    }
}

impl MeshSolid {
    /// Weld, validate and index `mesh`; `method` [`PmcMethod::Auto`] picks parity for closed meshes.
    ///
    /// The report and the BVH are built side by side from the welded mesh (the method, which
    /// the report decides, only matters for the index after them).
    pub fn new(mesh: &TriMesh, method: PmcMethod) -> Result<Self> {
        let mut lp = crate::geom::Lap::new("solid");
        mesh.check()?;
        lp.lap("check");
        let (welded, duplicates) = mesh.welded_or_same(MeshReport::weld_tolerance_of(mesh));
        lp.lap("weld");
        let (report, tree) = rayon::join(
            || MeshReport::of_welded(mesh, &welded, duplicates),
            || Tree::new(&welded),
        );
        lp.lap("report | bvh");
        Self::index(tree?, report, method)
    }

    /// As [`MeshSolid::new`], reusing a validation report already computed for `mesh`.
    pub fn with_report(mesh: &TriMesh, report: &MeshReport, method: PmcMethod) -> Result<Self> {
        mesh.check()?;
        let (welded, _) = mesh.welded_or_same(report.weld_tolerance);
        Self::index(Tree::new(&welded)?, report.clone(), method)
    }

    /// Index the tree with the method `method` (parity or winding as `report` decides, for
    /// [`PmcMethod::Auto`]).
    fn index(tree: Tree<'_>, report: MeshReport, method: PmcMethod) -> Result<Self> {
        let mut lp = crate::geom::Lap::new("solid");
        let Tree { mesh: welded, bvh } = tree;
        let method = match method {
            PmcMethod::Auto if report.parity_ok() => PmcMethod::Parity,
            PmcMethod::Auto => PmcMethod::Winding,
            m => m,
        };
        let index = match method {
            PmcMethod::Parity => Index::Parity(ParityIndex::build(&bvh)),
            _ => match CappedIndex::build(&bvh, &welded, winding::DEFAULT_BETA) {
                Some(c) => Index::Capped(Box::new(c)),
                None => Index::Winding(WindingIndex::build(&bvh, &welded)),
            },
        };
        lp.lap("index");
        Ok(Self { bvh, report, index })
    }

    /// The validation report of the mesh this solid was built from.
    pub fn report(&self) -> &MeshReport {
        &self.report
    }

    /// The method in use (never `Auto`).
    pub fn method(&self) -> PmcMethod {
        match self.index {
            Index::Parity(_) => PmcMethod::Parity,
            Index::Winding(_) | Index::Capped(_) => PmcMethod::Winding,
        }
    }

    /// The triangle hierarchy.
    pub fn bvh(&self) -> &TriangleBvh {
        &self.bvh
    }

    /// Bounding box of the mesh.
    pub fn bounds(&self) -> Aabb {
        self.bvh.bounds()
    }
}

impl Solid for MeshSolid {
    fn voxelize(&self, spec: GridSpec) -> Occupancy {
        match self.index {
            Index::Parity(_) => voxelize_rows(&self.bvh, spec, |p| self.contains(p)),
            Index::Winding(_) | Index::Capped(_) => {
                crate::geom::grid::voxelize_by_slabs(self, spec)
            }
        }
    }

    /// Classify in Morton (Z-curve) order, so that neighbouring queries share BVH nodes in cache.
    fn classify(&self, points: &[DVec3]) -> Vec<bool> {
        if points.len() < 4096 {
            return points.par_iter().map(|&p| self.contains(p)).collect();
        }
        let cache = match &self.index {
            Index::Parity(cache) => cache,
            Index::Winding(_) => return self.classify_winding(points),
            Index::Capped(c) => return c.classify(&self.bvh, points),
        };
        // Points in cells free of the surface are answered by the cache at once; the rest are
        // traced in Z order so that neighbouring rays share BVH nodes.
        let cached: Vec<Option<bool>> = points
            .par_iter()
            .map(|&p| match cache.lookup(p).0 {
                CellState::Outside => Some(false),
                CellState::Inside => Some(true),
                _ => None,
            })
            .collect();
        let todo: Vec<DVec3> = points
            .iter()
            .zip(&cached)
            .filter(|(_, c)| c.is_none())
            .map(|(p, _)| *p)
            .collect();
        let order = morton_order(&todo, &self.bounds());
        let traced: Vec<bool> = order
            .par_iter()
            .with_min_len(256)
            .map(|&i| self.contains(todo[i as usize]))
            .collect();
        let mut by_todo = vec![false; todo.len()];
        for (&i, &v) in order.iter().zip(&traced) {
            by_todo[i as usize] = v;
        }
        let mut rest = by_todo.into_iter();
        cached
            .into_iter()
            .map(|c| c.unwrap_or_else(|| rest.next().unwrap_or(false)))
            .collect()
    }

    fn contains(&self, p: DVec3) -> bool {
        match &self.index {
            Index::Winding(_) => self.winding_number(p) > 0.5,
            Index::Capped(c) => c.contains(&self.bvh, p),
            Index::Parity(cache) => match cache.lookup(p) {
                (CellState::Outside, _) => false,
                (CellState::Inside, _) => true,
                (CellState::SurfaceOutside, c) => self.parity_from(c, false, p),
                (CellState::SurfaceInside, c) => self.parity_from(c, true, p),
                (CellState::Surface, _) => self.parity_contains(p),
            },
        }
    }
}
