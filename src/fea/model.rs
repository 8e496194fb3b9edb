//! The analysis model, built once per problem: grid, material, element matrices, fixed dofs and load cases.

use glam::DVec3;

use crate::error::{Error, Result};
use crate::fea::bc::{Load, LoadKind, Region, Support, node_position};
use crate::fea::element::{Element, Material};
use crate::fea::lattice::Lattice;
use crate::fea::multigrid::{MultigridOptions, SymbolicCache};
use crate::geom::{GridSpec, Occupancy};

/// Element scale below which an element counts as void in robustness checks.
pub const VOID_LEVEL: f64 = 1e-3;

/// Which linear solver to use.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Method {
    /// Direct for small problems (at most [`SolverOptions::direct_max_dofs`]), multigrid-CG otherwise.
    Auto,
    /// Conjugate gradients preconditioned by a geometric multigrid V-cycle.
    Multigrid,
    /// Sparse Cholesky of the assembled matrix (memory grows fast: small problems only).
    Direct,
}

/// How the multigrid-preconditioned solve stores the system.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Layout {
    /// Sparse when the model has an active set ([`Model::active`]), dense otherwise.
    Auto,
    /// Every cell of the box, cells outside the model held by identity rows
    /// ([`crate::fea::multigrid`]).
    Dense,
    /// Only the active elements and their nodes, as bricks ([`crate::fea::active`]).
    Sparse,
}

/// Solver settings.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SolverOptions {
    /// Which solver.
    pub method: Method,
    /// CG stops when `‖f − K u‖ ≤ tolerance · ‖f‖`.
    pub tolerance: f64,
    /// CG iteration limit (an error past it).
    pub max_iterations: usize,
    /// `Auto` solves directly up to this many dofs.
    pub direct_max_dofs: usize,
    /// Multigrid settings.
    pub multigrid: MultigridOptions,
    /// Look for material islands not connected to a support (a connected-components pass per solve).
    pub check_islands: bool,
    /// Dense or sparse storage of the multigrid solve.
    pub layout: Layout,
}

impl Default for SolverOptions {
    fn default() -> Self {
        Self {
            method: Method::Auto,
            tolerance: 1e-8,
            max_iterations: 2000,
            direct_max_dofs: 5000,
            multigrid: MultigridOptions::default(),
            check_islands: true,
            layout: Layout::Auto,
        }
    }
}

/// A support after node selection.
#[derive(Clone, Debug)]
pub struct SupportInfo {
    /// Its name.
    pub name: String,
    /// The fixed dofs it contributes.
    pub dofs: Vec<usize>,
}

/// A load after node selection.
#[derive(Clone, Debug)]
pub struct LoadInfo {
    /// Its name.
    pub name: String,
    /// The loaded nodes (empty for gravity).
    pub nodes: Vec<usize>,
}

/// One load case: the design-independent nodal forces plus an optional body acceleration.
#[derive(Clone, Debug)]
pub struct LoadCase {
    /// Its name.
    pub name: String,
    /// Nodal forces from point, region and pressure loads (a dof vector).
    pub force: Vec<f64>,
    /// Body acceleration; the element weight is `density · g · volume · min(scale, 1)`.
    pub gravity: DVec3,
    /// The loads of this case.
    pub loads: Vec<LoadInfo>,
}

/// Everything about a problem that does not change between designs.
pub struct Model {
    /// The voxel grid (elements are its cells).
    pub grid: GridSpec,
    /// Element/node numbering.
    pub lattice: Lattice,
    /// The material.
    pub material: Material,
    /// The shared element matrices.
    pub element: Element,
    /// The dofs the supports fix, sorted (all at nodes of the model). The dense layout also
    /// holds every dof of a node outside the model at zero ([`Model::held_dofs`]); the sparse
    /// layout has no such dof, so nothing of the size of the box is listed.
    pub fixed: Vec<usize>,
    /// [`Model::fixed_mask`] kept for a model without an active set (the box's own systems
    /// use it on every solve); a model with one computes it on demand, so that a part in a
    /// 10^8-cell box keeps no flag per box dof.
    box_mask: Option<Vec<bool>>,
    /// How many cells the model has ([`Model::num_cells`]), counted once.
    num_cells: usize,
    /// The elements in the system (`None`: all). The others have stiffness 0 whatever the
    /// design says ([`Model::system_scale`]), and a node that touches none of the active
    /// elements is no degree of freedom: it is held at zero and no support or load selects it.
    pub active: Option<Vec<bool>>,
    /// Supports after selection.
    pub supports: Vec<SupportInfo>,
    /// Load cases, in order of first appearance.
    pub cases: Vec<LoadCase>,
    /// Solver settings.
    pub options: SolverOptions,
    /// Warnings found while building (the solve adds design-dependent ones).
    pub warnings: Vec<String>,
    /// Error-level findings of the build, with which the results do not describe the part: a
    /// piece of a design, left out of the model, that carries load ([`Model::on_design_cells`]).
    pub errors: Vec<String>,
    pub(crate) mg_symbolic: SymbolicCache,
    pub(crate) direct_symbolic: SymbolicCache,
}

impl Model {
    /// Build the model: a planar grid ([`GridSpec::is_planar`], the problem's dimension) gives a
    /// 2D problem; a 3D grid of one layer gives hexahedra.
    pub fn new(
        grid: GridSpec,
        material: Material,
        supports: &[Support],
        loads: &[Load],
        options: SolverOptions,
    ) -> Result<Model> {
        Self::on_cells(grid, material, supports, loads, options, None)
    }

    /// [`Model::new`] with only the `active` elements in the system (one flag per grid cell;
    /// `None`: all): supports and loads select among the nodes of active elements only, and a
    /// region that selects none of them is an error.
    pub fn on_cells(
        grid: GridSpec,
        material: Material,
        supports: &[Support],
        loads: &[Load],
        options: SolverOptions,
        active: Option<&[bool]>,
    ) -> Result<Model> {
        let on = Cells {
            grid,
            material,
            supports,
            loads,
            options,
        };
        Ok(on.build(active, Pieces::Supported)?.0)
    }

    /// The model of a design (`analyze --design`): [`Model::on_cells`] on the design's cells
    /// (`design`, one flag per grid cell, already within the domain's), with nothing hidden by
    /// the pieces it leaves out.
    ///
    /// [`Model::on_cells`] leaves out the pieces that no face joins to a support. The solve
    /// would no longer see those among them that no node joins to one (its islands,
    /// [`crate::fea::islands`]), so where a piece is left out the islands are found first on
    /// the model with every piece in, as the solve finds them on a box model: an island that
    /// carries no load is a warning, one that carries load (a force on its nodes, or its weight
    /// under gravity) an error in [`Model::errors`]. Where a load acts on left-out pieces alone
    /// the model cannot hold it, and the error is [`Error::Numerical`] with those islands.
    ///
    /// A force acts on its region's nodes in the model, the design's: where the region holds
    /// nodes of the `domain`'s cells (`None`: the box) that touch no cell of the design, a
    /// warning says how many (a model of the domain's cells would put their share of the force
    /// on the ersatz material).
    pub fn on_design_cells(
        grid: GridSpec,
        material: Material,
        supports: &[Support],
        loads: &[Load],
        options: SolverOptions,
        design: &[bool],
        domain: Option<&[bool]>,
    ) -> Result<Model> {
        let on = Cells {
            grid,
            material,
            supports,
            loads,
            options,
        };
        let mut model = on.design_model(design)?;
        let lat = model.lattice;
        let on_design = active_nodes(&lat, design);
        let on_domain = domain.map(|d| active_nodes(&lat, d));
        let on_model = model.active.as_ref().map(|a| active_nodes(&lat, a));
        for l in loads
            .iter()
            .filter(|l| matches!(l.kind, LoadKind::Force(_)))
        {
            let Ok(nodes) = l.region.select(&grid, &lat) else {
                continue;
            };
            let (mut all, mut designed, mut held) = (0, 0, 0);
            for n in nodes {
                if on_domain.as_ref().is_none_or(|m| m[n]) {
                    all += 1;
                    designed += on_design[n] as usize;
                    held += on_model.as_ref().is_none_or(|m| m[n]) as usize;
                }
            }
            if held < designed {
                model.errors.push(format!(
                    "load '{}' (case '{}'): {} of its {designed} nodes on the design lie on pieces \
                     that no face joins to a support, left out of the model; the part cannot \
                     carry that share of the force: join those pieces to the part by faces",
                    l.name,
                    l.case,
                    designed - held
                ));
            }
            if designed < all {
                model.warnings.push(format!(
                    "load '{}' (case '{}'): {} of the {all} nodes its region holds on the domain \
                     touch no cell of the design; its force acts on the other {designed}, on the \
                     part",
                    l.name,
                    l.case,
                    all - designed
                ));
            }
        }
        Ok(model)
    }
}

impl Cells<'_> {
    /// [`Model::on_design_cells`] but its warning on the loads' nodes.
    fn design_model(&self, design: &[bool]) -> Result<Model> {
        let on = self;
        // The usual model first; only a design with left-out pieces builds the whole one (one
        // model at a time: each holds arrays of the box's size).
        let kept_err = match on.build(Some(design), Pieces::Supported) {
            Ok((m, 0)) => return Ok(m),
            Ok(_) => None,
            Err(e) => Some(e.to_string()),
        };
        let whole = on.build(Some(design), Pieces::All)?.0;
        let ones = vec![1.0; whole.lattice.num_elems()];
        let (warnings, errors) = crate::fea::islands::islands(&whole, &ones);
        drop(whole);
        match on.build(Some(design), Pieces::Supported) {
            Ok((mut m, _)) => {
                m.warnings.extend(warnings);
                m.errors.extend(errors);
                Ok(m)
            }
            Err(e) if errors.is_empty() => Err(e),
            Err(_) => Err(Error::Numerical(format!(
                "{} ({}); connect the design's pieces to a support, or remove them",
                errors.join("; "),
                kept_err.unwrap_or_default()
            ))),
        }
    }
}

/// Which pieces of the active cells a model holds.
#[derive(Clone, Copy, PartialEq, Eq)]
enum Pieces {
    /// Those that faces join to a support (a model that can be solved without ersatz material).
    Supported,
    /// Every one (for finding the islands of a design; its floating pieces make it singular).
    All,
}

/// What a model is built from, but its cells.
struct Cells<'a> {
    grid: GridSpec,
    material: Material,
    supports: &'a [Support],
    loads: &'a [Load],
    options: SolverOptions,
}

impl Cells<'_> {
    /// The model on the `active` cells (`None`: the box) holding `pieces` of them, and how many
    /// active cells it left out.
    fn build(&self, active: Option<&[bool]>, pieces: Pieces) -> Result<(Model, usize)> {
        let Cells {
            grid,
            material,
            supports,
            loads,
            options,
        } = *self;
        material.validate()?;
        if !(options.tolerance.is_finite() && options.tolerance > 0.0) {
            return Err(Error::Invalid(format!(
                "solver tolerance {} must be a positive number",
                options.tolerance
            )));
        }
        let dim = if grid.is_planar() { 2 } else { 3 };
        let lattice = Lattice::new(dim, grid.dims);
        let ndof = lattice.num_dofs();
        let element = Element::new(&material, dim, grid.spacing);
        let mut warnings = Vec::new();
        let active = match active {
            Some(a) if a.len() != lattice.num_elems() => {
                return Err(Error::Invalid(format!(
                    "the active cells have {} flags but the grid has {} cells (internal)",
                    a.len(),
                    lattice.num_elems()
                )));
            }
            Some(a) if a.iter().all(|&x| x) => None,
            Some(a) if !a.iter().any(|&x| x) => {
                return Err(Error::Invalid(
                    "the domain has no cell: no cell centre lies inside the domain mesh; use a \
                     smaller voxel"
                        .into(),
                ));
            }
            a => a.map(<[bool]>::to_vec),
        };
        // Only the pieces of the cells that are face-connected to a support are in the model
        // (a piece held by an edge or a corner turns about it: a mechanism).
        let mut left_out = 0;
        // The nodes of the given cells where pieces are left out (to say why a load on them
        // selects no node of the model).
        let mut given_nodes: Option<Vec<bool>> = None;
        let mut left_pieces = 0;
        let active = match active {
            None => None,
            Some(a) if pieces == Pieces::All => Some(a),
            Some(a) => {
                let node_active = active_nodes(&lattice, &a);
                let mut supported = Vec::new();
                for s in supports {
                    let nodes = s
                        .region
                        .select(&grid, &lattice)
                        .map_err(|e| Error::Invalid(format!("support '{}': {e}", s.name)))?;
                    supported.extend(nodes.into_iter().filter(|&n| node_active[n]));
                }
                let kept = crate::fea::mechanisms::supported_pieces(&lattice, &a, &supported);
                let (dropped, pieces) = kept.dropped;
                left_out = dropped;
                left_pieces = pieces;
                if dropped > 0 {
                    warnings.push(format!(
                        "{dropped} of the model's cells (the mesh domain's, a design's, or exploration's start set), \
                         in {pieces} piece(s) joined to the \
                         supported part by edges or corners only (no shared face), or not at all, \
                         are left out of the model: a voxel model carries no load through them"
                    ));
                }
                if dropped > 0 {
                    given_nodes = Some(node_active);
                }
                Some(kept.cells)
            }
        };
        let node_active = active.as_ref().map(|a| active_nodes(&lattice, a));
        let in_model = |n: &usize| node_active.as_ref().is_none_or(|m| m[*n]);
        let outside = if active.is_some() {
            " of the model's cells (a mesh domain's cells, whose centre is inside, or exploration's \
             start set)"
        } else {
            ""
        };

        if supports.is_empty() {
            return Err(Error::Invalid(
                "no supports: the structure is a mechanism; add a [[support]]".into(),
            ));
        }
        let mut fixed_mask = vec![false; ndof];
        let mut infos = Vec::new();
        for s in supports {
            let mut nodes = s
                .region
                .select(&grid, &lattice)
                .map_err(|e| Error::Invalid(format!("support '{}': {e}", s.name)))?;
            nodes.retain(in_model);
            if nodes.is_empty() {
                return Err(Error::Invalid(format!(
                    "support '{}' ({:?}) selects no grid node{outside}; grid nodes lie on \
                     multiples of the voxel size from {}",
                    s.name, s.region, grid.origin
                )));
            }
            if !s.fix[..dim].iter().any(|&f| f) {
                return Err(Error::Invalid(format!(
                    "support '{}' fixes no axis of this {dim}D problem",
                    s.name
                )));
            }
            let mut dofs = Vec::new();
            for &n in &nodes {
                for a in 0..dim {
                    if s.fix[a] {
                        fixed_mask[dim * n + a] = true;
                        dofs.push(dim * n + a);
                    }
                }
            }
            infos.push(SupportInfo {
                name: s.name.clone(),
                dofs,
            });
        }
        let fixed: Vec<usize> = (0..ndof).filter(|&d| fixed_mask[d]).collect();
        check_rigid_modes(&grid, &lattice, &fixed)?;
        if let Some(m) = &node_active {
            for (n, _) in m.iter().enumerate().filter(|(_, a)| !**a) {
                fixed_mask[dim * n..dim * (n + 1)].fill(true);
            }
        }

        let mut cases: Vec<LoadCase> = Vec::new();
        for l in loads {
            let ci = match cases.iter().position(|c| c.name == l.case) {
                Some(i) => i,
                None => {
                    cases.push(LoadCase {
                        name: l.case.clone(),
                        force: vec![0.0; ndof],
                        gravity: DVec3::ZERO,
                        loads: Vec::new(),
                    });
                    cases.len() - 1
                }
            };
            let case = &mut cases[ci];
            let named = |e: Error| Error::Invalid(format!("load '{}': {e}", l.name));
            let mut nodes = Vec::new();
            match l.kind {
                LoadKind::Force(f) => {
                    if !f.is_finite() {
                        return Err(named(Error::Invalid(format!("force {f} is not finite"))));
                    }
                    nodes = l.region.select(&grid, &lattice).map_err(named)?;
                    let on_given = given_nodes
                        .as_ref()
                        .map_or(0, |g| nodes.iter().filter(|&&n| g[n]).count());
                    nodes.retain(in_model);
                    if nodes.is_empty() && on_given > 0 {
                        return Err(Error::Invalid(format!(
                            "load '{}' ({:?}) lies wholly on cells left out of the model: its \
                             region holds {on_given} grid node(s) of the given cells (a design's, a mesh \
                             domain's or exploration's start set), \
                             all on the {left_out} cell(s) in {left_pieces} piece(s) that no face \
                             joins to a support (joined by edges or corners only, or not at \
                             all), through which a voxel model carries no load; join that piece \
                             to the part by a face (thicken the joint), or move the load onto \
                             the part",
                            l.name, l.region
                        )));
                    }
                    if nodes.is_empty() {
                        return Err(Error::Invalid(format!(
                            "load '{}' ({:?}) selects no grid node{outside}: it cannot act on the \
                             part; move its region onto the part",
                            l.name, l.region
                        )));
                    }
                    let share = f / nodes.len() as f64;
                    for &n in &nodes {
                        for a in 0..dim {
                            case.force[dim * n + a] += share[a];
                        }
                    }
                }
                LoadKind::Pressure(p) => {
                    if !p.is_finite() {
                        return Err(named(Error::Invalid(format!("pressure {p} is not finite"))));
                    }
                    let Region::Face(face) = l.region else {
                        return Err(named(Error::Invalid(
                            "a pressure needs a face region, e.g. region = { face = \"z+\" }"
                                .into(),
                        )));
                    };
                    if face.axis >= dim {
                        return Err(named(Error::Invalid(format!(
                            "face {face} does not exist in a 2D problem"
                        ))));
                    }
                    nodes = l.region.select(&grid, &lattice).map_err(named)?;
                    // Consistent nodal forces: each face cell gives its area / 2^(dim-1) to each corner.
                    let h = grid.spacing;
                    let cell_area = if dim == 3 {
                        h * h
                    } else {
                        h * material.thickness
                    };
                    let share = cell_area / (1 << (dim - 1)) as f64;
                    let dir = -face.normal() * p;
                    let at = lattice.nodes_per_axis()[face.axis] - 1;
                    let at = if face.max { at } else { 0 };
                    let ecount = lattice.elems;
                    for e in 0..lattice.num_elems() {
                        let c = lattice.elem_coords(e);
                        let on = if face.max {
                            c[face.axis] + 1 == ecount[face.axis]
                        } else {
                            c[face.axis] == 0
                        };
                        if !on || active.as_ref().is_some_and(|a| !a[e]) {
                            continue;
                        }
                        let en = lattice.elem_nodes(c[0], c[1], c[2]);
                        for &n in &en[..lattice.nodes_per_elem()] {
                            if lattice.node_coords(n)[face.axis] == at {
                                for a in 0..dim {
                                    case.force[dim * n + a] += share * dir[a];
                                }
                            }
                        }
                    }
                }
                LoadKind::Gravity(g) => {
                    if !g.is_finite() {
                        return Err(named(Error::Invalid(format!("gravity {g} is not finite"))));
                    }
                    if material.density == 0.0 {
                        warnings.push(format!(
                            "load '{}': gravity has no effect because the material density is 0",
                            l.name
                        ));
                    }
                    case.gravity += g;
                }
            }
            if !nodes.is_empty()
                && nodes
                    .iter()
                    .all(|&n| (0..dim).all(|a| fixed_mask[dim * n + a]))
            {
                warnings.push(format!(
                    "load '{}' acts only on supported nodes: it goes straight into the reactions",
                    l.name
                ));
            }
            case.loads.push(LoadInfo {
                name: l.name.clone(),
                nodes,
            });
        }
        if cases.is_empty() {
            warnings.push("no loads: the displacement is zero".into());
        }
        let model = Model {
            grid,
            lattice,
            material,
            element,
            fixed,
            box_mask: active.is_none().then_some(fixed_mask),
            num_cells: active
                .as_ref()
                .map_or(lattice.num_elems(), |a| a.iter().filter(|&&x| x).count()),
            active,
            supports: infos,
            cases,
            options,
            warnings,
            errors: Vec::new(),
            mg_symbolic: SymbolicCache::default(),
            direct_symbolic: SymbolicCache::default(),
        };
        Ok((model, left_out))
    }
}

impl Model {
    /// Whether a multigrid solve with `opts` uses the sparse active grid ([`Layout`]).
    pub fn sparse(&self, opts: &SolverOptions) -> bool {
        match opts.layout {
            Layout::Auto => self.active.is_some(),
            Layout::Dense => false,
            Layout::Sparse => true,
        }
    }

    /// Spatial dimension, 2 or 3.
    pub fn dim(&self) -> usize {
        self.lattice.dim
    }

    /// Number of dofs.
    pub fn num_dofs(&self) -> usize {
        self.lattice.num_dofs()
    }

    /// Element scales for a design: 1 where solid, the material's void scale elsewhere; all solid
    /// without a design.
    pub fn element_scales(&self, design: Option<&Occupancy>) -> Result<Vec<f64>> {
        match design {
            None => Ok(vec![1.0; self.lattice.num_elems()]),
            Some(o) => {
                self.check_design_grid(o)?;
                Ok(o.cells
                    .iter()
                    .map(|&c| if c { 1.0 } else { self.material.void_scale })
                    .collect())
            }
        }
    }

    /// [`Model::element_scales`] on the model's cells only ([`Model::cells`], the order of a
    /// [`crate::fea::solve::Design::Cells`] design): nothing of the box's size.
    pub fn cell_scales(&self, design: Option<&Occupancy>) -> Result<Vec<f64>> {
        match design {
            None => Ok(vec![1.0; self.num_cells]),
            Some(o) => {
                self.check_design_grid(o)?;
                Ok(self
                    .cells()
                    .map(|e| match o.cells[e] {
                        true => 1.0,
                        false => self.material.void_scale,
                    })
                    .collect())
            }
        }
    }

    /// A design's grid must be the model's: the same cells, not only as many (origin and
    /// spacing to rounding).
    fn check_design_grid(&self, o: &Occupancy) -> Result<()> {
        if o.spec.dims != self.grid.dims {
            return Err(Error::Invalid(format!(
                "design grid {:?} does not match the domain grid {:?}",
                o.spec.dims, self.grid.dims
            )));
        }
        let tol = 1e-9 * self.grid.spacing.max(1e-300);
        if (o.spec.origin - self.grid.origin).abs().max_element() > tol {
            return Err(Error::Invalid(format!(
                "design grid origin {} does not match the domain grid origin {}; put the design on the problem's grid",
                o.spec.origin, self.grid.origin
            )));
        }
        if (o.spec.spacing - self.grid.spacing).abs() > tol {
            return Err(Error::Invalid(format!(
                "design grid spacing {} does not match the domain grid spacing {}; use the problem's voxel",
                o.spec.spacing, self.grid.spacing
            )));
        }
        Ok(())
    }

    /// The stiffness scales the system uses for a design's `scale`: the same, but 0 on the
    /// elements outside the model ([`Model::active`]); borrowed when every element is active.
    pub fn system_scale<'s>(&self, scale: &'s [f64]) -> std::borrow::Cow<'s, [f64]> {
        match &self.active {
            None => std::borrow::Cow::Borrowed(scale),
            Some(a) => std::borrow::Cow::Owned(
                scale
                    .iter()
                    .zip(a)
                    .map(|(&s, &a)| if a { s } else { 0.0 })
                    .collect(),
            ),
        }
    }

    /// The dofs the dense layout holds at zero, sorted: [`Model::fixed`] and, with an active
    /// set, every dof of a node outside the model (listed afresh on each call, a pass over the
    /// box: for the dense layout and the direct solver, whose systems have those rows).
    pub fn held_dofs(&self) -> std::borrow::Cow<'_, [usize]> {
        match &self.active {
            None => std::borrow::Cow::Borrowed(&self.fixed),
            Some(_) => {
                let mask = self.fixed_mask();
                std::borrow::Cow::Owned((0..self.num_dofs()).filter(|&d| mask[d]).collect())
            }
        }
    }

    /// Per box dof: held at zero, i.e. in [`Model::fixed`] or at a node outside the model (the
    /// dense layout's identity rows). Kept for a model without an active set; built on each
    /// call (a pass over the box) for one with it, for the box's own systems only.
    pub fn fixed_mask(&self) -> std::borrow::Cow<'_, [bool]> {
        if let Some(m) = &self.box_mask {
            return std::borrow::Cow::Borrowed(m);
        }
        let d = self.dim();
        let mut mask = vec![false; self.num_dofs()];
        if let Some(a) = &self.active {
            let inside = active_nodes(&self.lattice, a);
            for (n, _) in inside.iter().enumerate().filter(|(_, i)| !**i) {
                mask[d * n..d * (n + 1)].fill(true);
            }
        }
        for &f in &self.fixed {
            mask[f] = true;
        }
        std::borrow::Cow::Owned(mask)
    }

    /// Whether box dof `dof` of a node of the model is fixed by a support (a binary search in
    /// [`Model::fixed`]; nothing of the box's size).
    pub fn is_support_dof(&self, dof: usize) -> bool {
        self.fixed.binary_search(&dof).is_ok()
    }

    /// The dofs the supports fix (without the nodes outside the model).
    pub fn support_dofs(&self) -> usize {
        self.supports.iter().map(|s| s.dofs.len()).sum()
    }

    /// The full force vector of case `c` for the given element scales (gravity depends on them;
    /// elements outside the model weigh nothing).
    pub fn force(&self, c: usize, scale: &[f64]) -> Vec<f64> {
        let case = &self.cases[c];
        let mut f = case.force.clone();
        let g = case.gravity;
        if g != DVec3::ZERO && self.material.density > 0.0 {
            let d = self.dim();
            let nn = self.lattice.nodes_per_elem();
            let w = self.material.density * self.element.volume / nn as f64;
            for (e, &s) in scale.iter().enumerate() {
                if self.active.as_ref().is_some_and(|a| !a[e]) {
                    continue;
                }
                let [i, j, k] = self.lattice.elem_coords(e);
                let en = self.lattice.elem_nodes(i, j, k);
                for &n in &en[..nn] {
                    for a in 0..d {
                        f[d * n + a] += w * s.min(1.0) * g[a];
                    }
                }
            }
        }
        f
    }

    /// The sum per axis of [`Model::force`]`(c, scale)` (gravity included), without building
    /// the vector: the case's nodal loads, plus each model element's weight.
    pub fn total_load(&self, c: usize, scale: &[f64]) -> DVec3 {
        // In order, so that the report's bits do not depend on the thread count.
        let w: f64 = scale
            .iter()
            .enumerate()
            .filter(|&(e, _)| self.active.as_ref().is_none_or(|a| a[e]))
            .map(|(_, &s)| s.min(1.0))
            .sum();
        self.load_with_weight(c, w)
    }

    /// [`Model::total_load`] for a design on the model's cells (one scale per cell, in
    /// [`Model::cells`] order): the same sum, so the same bits.
    pub fn total_load_cells(&self, c: usize, cell_scale: &[f64]) -> DVec3 {
        self.load_with_weight(c, cell_scale.iter().map(|&s| s.min(1.0)).sum())
    }

    /// The case's nodal loads plus the weight of `w` solid elements' worth of material.
    fn load_with_weight(&self, c: usize, w: f64) -> DVec3 {
        let case = &self.cases[c];
        let d = self.dim();
        let mut t = DVec3::ZERO;
        for (i, &f) in case.force.iter().enumerate() {
            t[i % d] += f;
        }
        let g = case.gravity;
        if g != DVec3::ZERO && self.material.density > 0.0 {
            let m = self.material.density * self.element.volume * w;
            for a in 0..d {
                t[a] += m * g[a];
            }
        }
        t
    }

    /// The model's cells ([`Model::active`]; every cell when it has none), as box element
    /// indices in ascending order: the order of a [`crate::fea::solve::Design::Cells`] design.
    pub fn cells(&self) -> impl Iterator<Item = usize> + '_ {
        let ne = self.lattice.num_elems();
        (0..ne).filter(move |&e| self.active.as_ref().is_none_or(|a| a[e]))
    }

    /// How many cells the model has ([`Model::cells`]).
    pub fn num_cells(&self) -> usize {
        self.num_cells
    }

    /// The box element scales of a design on the model's cells: its values at the model's
    /// cells, 1 at the others (which are in no system: [`Model::system_scale`] gives them 0).
    ///
    /// # Panics
    /// If `cell_scale` does not hold one value per cell (the solve checks it first).
    pub fn cells_to_box(&self, cell_scale: &[f64]) -> Vec<f64> {
        assert_eq!(
            cell_scale.len(),
            self.num_cells,
            "a design of the wrong length"
        );
        let mut out = vec![1.0; self.lattice.num_elems()];
        for (e, &s) in self.cells().zip(cell_scale) {
            out[e] = s;
        }
        out
    }

    /// Position of node `n`.
    pub fn node_position(&self, n: usize) -> DVec3 {
        node_position(&self.grid, self.lattice.node_coords(n))
    }
}

/// Per node: whether some active element has it as a corner.
fn active_nodes(lat: &Lattice, active: &[bool]) -> Vec<bool> {
    let mut m = vec![false; lat.num_nodes()];
    let nn = lat.nodes_per_elem();
    for (e, _) in active.iter().enumerate().filter(|(_, a)| **a) {
        let [i, j, k] = lat.elem_coords(e);
        for &n in &lat.elem_nodes(i, j, k)[..nn] {
            m[n] = true;
        }
    }
    m
}

/// The rigid-body motions must all be blocked by the fixed dofs, or the problem is a mechanism.
fn check_rigid_modes(grid: &GridSpec, lat: &Lattice, fixed: &[usize]) -> Result<()> {
    let d = lat.dim;
    let center = 0.5 * (grid.origin + grid.max());
    let scale = grid.spacing * lat.elems.iter().copied().max().unwrap_or(1) as f64;
    let names: Vec<&str> = if d == 2 {
        vec![
            "translation along x",
            "translation along y",
            "rotation about z",
        ]
    } else {
        vec![
            "translation along x",
            "translation along y",
            "translation along z",
            "rotation about x",
            "rotation about y",
            "rotation about z",
        ]
    };
    let m = names.len();
    // Value of rigid mode r at dof (node, axis), rotations normalised by the domain size.
    let mode = |r: usize, n: usize, a: usize| -> f64 {
        if r < d {
            return (r == a) as u8 as f64;
        }
        let p = (node_position(grid, lat.node_coords(n)) - center) / scale;
        let axis = if d == 2 { 2 } else { r - 3 };
        let mut w = DVec3::ZERO;
        w[axis] = 1.0;
        w.cross(p)[a]
    };
    let mut g = vec![0.0; m * m];
    for &dof in fixed {
        let (n, a) = (dof / d, dof % d);
        let v: Vec<f64> = (0..m).map(|r| mode(r, n, a)).collect();
        for r in 0..m {
            for c in 0..m {
                g[r * m + c] += v[r] * v[c];
            }
        }
    }
    // Cholesky of the Gram matrix; a tiny pivot means an unblocked motion.
    let tr: f64 = (0..m).map(|r| g[r * m + r]).sum();
    let mut l = vec![0.0; m * m];
    for j in 0..m {
        let mut s = g[j * m + j];
        for k in 0..j {
            s -= l[j * m + k] * l[j * m + k];
        }
        if s <= 1e-10 * tr {
            // Report the basic motion that the supports do not touch, or the j-th as a hint.
            let free = (0..m).find(|&r| g[r * m + r] <= 1e-10 * tr).unwrap_or(j);
            return Err(Error::Invalid(format!(
                "the supports leave a rigid-body motion free (e.g. {}): the structure is a \
                 mechanism; fix more axes or more nodes",
                names[free]
            )));
        }
        let djj = s.sqrt();
        l[j * m + j] = djj;
        for i in j + 1..m {
            let mut s = g[i * m + j];
            for k in 0..j {
                s -= l[i * m + k] * l[j * m + k];
            }
            l[i * m + j] = s / djj;
        }
    }
    Ok(())
}
