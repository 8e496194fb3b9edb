//! Constraint terms and design filters of the exploration phase, each against an independent
//! brute-force computation: support volume (recount after each removal, analytic shapes),
//! stress p-norm (finite differences of punched holes, adjoint against the direct solver), tool
//! inaccessibility (direct correlation loop, known fields), filters (their defining property).

use std::path::Path;

use feasible::explore::filters::{Extrusion, FeatureSize, Mirror, build_filter};
use feasible::explore::stress::stress_sensitivity;
use feasible::explore::support::SupportRule;
use feasible::explore::terms::SignedAxis;
use feasible::explore::tool::{ToolShape, ToolTerm};
use feasible::explore::{
    DesignState, Filter, FilterSettings, StressSettings, StressTerm, SupportSettings, SupportTerm,
    Term, TermRole, ToolSettings,
};
use feasible::fea::{
    Face, Lattice, Load, LoadKind, Material, Method, Model, Region, Solution, SolverOptions,
    Support, solve,
};
use feasible::geom::polygon::{Extrusion as PolyExtrusion, Polygon};
use feasible::geom::{GridSpec, save_mesh};
use glam::{DMat3, DVec2, DVec3};

/// A small deterministic generator (xorshift), so the tests need no extra crate.
struct Rng(u64);

impl Rng {
    fn next(&mut self) -> u64 {
        self.0 ^= self.0 << 13;
        self.0 ^= self.0 >> 7;
        self.0 ^= self.0 << 17;
        self.0
    }
    fn unit(&mut self) -> f64 {
        (self.next() >> 11) as f64 / (1u64 << 53) as f64
    }
}

fn up(axis: usize, positive: bool) -> SignedAxis {
    SignedAxis { axis, positive }
}

// ---------------------------------------------------------------- support

/// Support count straight from the definition, one void cell at a time: walk up its column to
/// the first solid cell; the void cell is support iff that cell overhangs (no solid cell in its
/// cone one layer below, and it is not on the plate).
fn brute_support(dims: [usize; 3], b: SignedAxis, deg: f64, solid: &[bool]) -> u64 {
    let idx = |c: [i64; 3]| -> Option<usize> {
        if (0..3).any(|a| c[a] < 0 || c[a] >= dims[a] as i64) {
            return None;
        }
        Some(c[0] as usize + dims[0] * (c[1] as usize + dims[1] * c[2] as usize))
    };
    let upv = if b.positive { 1 } else { -1 };
    let lat: Vec<usize> = (0..3).filter(|&a| a != b.axis).collect();
    let reach = 1.0 / deg.to_radians().tan();
    let is_on_plate = |c: [i64; 3]| {
        if b.positive {
            c[b.axis] == 0
        } else {
            c[b.axis] == dims[b.axis] as i64 - 1
        }
    };
    let overhangs = |c: [i64; 3]| -> bool {
        if is_on_plate(c) {
            return false;
        }
        let r = reach.floor() as i64 + 1;
        for da in -r..=r {
            for db in -r..=r {
                if ((da * da + db * db) as f64) > reach * reach + 1e-9 {
                    continue;
                }
                let mut q = c;
                q[b.axis] -= upv;
                q[lat[0]] += da;
                q[lat[1]] += db;
                if idx(q).is_some_and(|i| solid[i]) {
                    return false;
                }
            }
        }
        true
    };
    let mut n = 0;
    for k in 0..dims[2] as i64 {
        for j in 0..dims[1] as i64 {
            for i in 0..dims[0] as i64 {
                let c = [i, j, k];
                if solid[idx(c).unwrap()] {
                    continue;
                }
                let mut q = c;
                loop {
                    q[b.axis] += upv;
                    match idx(q) {
                        None => break,
                        Some(x) if solid[x] => {
                            if overhangs(q) {
                                n += 1;
                            }
                            break;
                        }
                        _ => {}
                    }
                }
            }
        }
    }
    n
}

#[test]
fn support_change_on_removing_or_adding_each_cell_equals_a_brute_force_recount() {
    let mut rng = Rng(0x9e3779b97f4a7c15);
    let cases = [
        ([9, 7, 1], up(1, true), 45.0),
        ([9, 7, 1], up(1, false), 45.0),
        ([7, 9, 1], up(0, true), 60.0),
        ([10, 6, 1], up(1, true), 25.0),
        ([5, 6, 5], up(2, true), 45.0),
        ([6, 5, 5], up(0, false), 30.0),
        ([5, 5, 6], up(2, true), 20.0),
    ];
    let mut checked = 0;
    for (dims, b, deg) in cases {
        let rule = SupportRule::new(dims, b, deg).unwrap();
        for density in [0.35, 0.6] {
            let n = dims.iter().product::<usize>();
            let solid: Vec<bool> = (0..n).map(|_| rng.unit() < density).collect();
            let (count, delta) = rule.count_and_removal_change(&solid).unwrap();
            assert_eq!(
                count,
                brute_support(dims, b, deg, &solid),
                "{dims:?} {b:?} {deg}"
            );
            let cells = rule.support_cells(&solid).unwrap();
            assert_eq!(cells.iter().filter(|&&c| c).count() as u64, count);
            assert!(cells.iter().zip(&solid).all(|(&c, &s)| !(c && s)));
            for e in 0..n {
                let mut s = solid.clone();
                s[e] = !s[e];
                let other = brute_support(dims, b, deg, &s) as i64;
                // Removed: S(Ω ∖ e) = S + Δ; added back: S(Ω ∪ e) = S − Δ.
                let want = if solid[e] {
                    count as i64 + delta[e]
                } else {
                    count as i64 - delta[e]
                };
                assert_eq!(
                    other, want,
                    "{dims:?} {b:?} {deg} cell {e} solid {}",
                    solid[e]
                );
                checked += 1;
            }
        }
    }
    assert!(checked > 900, "{checked}");
}

/// Cells of a 2D `nx × ny` grid from a picture (top row first, '#' solid).
fn picture(rows: &[&str]) -> ([usize; 3], Vec<bool>) {
    let ny = rows.len();
    let nx = rows[0].len();
    let mut s = vec![false; nx * ny];
    for (r, row) in rows.iter().enumerate() {
        for (i, ch) in row.chars().enumerate() {
            s[i + nx * (ny - 1 - r)] = ch == '#';
        }
    }
    ([nx, ny, 1], s)
}

#[test]
fn t_shape_bridge_and_slab_give_the_analytic_support_volume() {
    // T: a 9-wide bar on a 3-wide stem of height 4. At 45° the bar cells next to the stem rest
    // on it diagonally; the 2 outer cells on each side overhang, each over 4 void cells.
    let (dims, t) = picture(&[
        "#########",
        "...###...",
        "...###...",
        "...###...",
        "...###...",
    ]);
    let rule = SupportRule::new(dims, up(1, true), 45.0).unwrap();
    assert_eq!(rule.support_count(&t).unwrap(), 16);
    // At 60° only the cell straight below supports: 3 overhanging cells per side.
    let rule60 = SupportRule::new(dims, up(1, true), 60.0).unwrap();
    assert_eq!(rule60.support_count(&t).unwrap(), 24);
    // Built upside down (−y) the bar lies on the plate and the stem stands on it: no support.
    let down = SupportRule::new(dims, up(1, false), 45.0).unwrap();
    assert_eq!(down.support_count(&t).unwrap(), 0);

    // Bridge: two 2-wide piers of height 4 under a 10-wide deck: the 6 deck cells between the
    // piers minus one self-supported cell at each pier overhang by 4 cells: 4 · 4 = 16.
    let (dims, bridge) = picture(&[
        "##########",
        "##......##",
        "##......##",
        "##......##",
        "##......##",
    ]);
    let rule = SupportRule::new(dims, up(1, true), 45.0).unwrap();
    assert_eq!(rule.support_count(&bridge).unwrap(), 16);

    // 3D: a 5 × 5 slab on a 1 × 1 post of height 3 (build +z): the slab cell on the post and its
    // 4 face neighbours are supported, the other 20 overhang by 3 cells each.
    let dims = [5, 5, 4];
    let mut slab = vec![false; 100];
    for j in 0..5 {
        for i in 0..5 {
            slab[i + 5 * (j + 5 * 3)] = true;
        }
    }
    for k in 0..3 {
        slab[2 + 5 * (2 + 5 * k)] = true;
    }
    let rule = SupportRule::new(dims, up(2, true), 45.0).unwrap();
    assert_eq!(rule.support_count(&slab).unwrap(), 60);
    // At 30° the diagonal neighbours (offset √2 < cot 30° = 1.73) rest on the post too.
    let rule = SupportRule::new(dims, up(2, true), 30.0).unwrap();
    assert_eq!(rule.support_count(&slab).unwrap(), 48);
}

fn cantilever(dims: [usize; 3], h: f64, method: Method) -> Model {
    let grid = GridSpec::new(DVec3::ZERO, h, dims).unwrap();
    let support = Support {
        name: "wall".into(),
        region: Region::Face(Face::parse("x-").unwrap()),
        fix: [true; 3],
    };
    let load = Load {
        name: "tip".into(),
        case: "default".into(),
        region: Region::Face(Face::parse("x+").unwrap()),
        kind: LoadKind::Force(DVec3::new(0.0, -1.0, 0.0)),
    };
    // A small coarsest level, so that multigrid really has several levels on test grids.
    let options = SolverOptions {
        method,
        tolerance: 1e-10,
        multigrid: feasible::fea::MultigridOptions {
            max_coarse_dofs: 300,
            ..Default::default()
        },
        ..Default::default()
    };
    Model::new(grid, Material::default(), &[support], &[load], options).unwrap()
}

fn scales(model: &Model, density: &[f64]) -> Vec<f64> {
    density
        .iter()
        .map(|&d| d.max(model.material.void_scale))
        .collect()
}

fn state<'a>(
    model: &'a Model,
    density: &'a [f64],
    sol: &'a Solution,
    active: &'a [bool],
) -> DesignState<'a> {
    DesignState {
        model,
        density,
        solution: sol,
        stress: &[],
        active,
        volume_fraction: density.iter().sum::<f64>() / density.len() as f64,
        comm: &feasible::dist::Serial,
    }
}

#[test]
fn the_support_term_reports_volume_and_the_exact_removal_change_per_unit_volume() {
    let model = cantilever([12, 6, 1], 0.5, Method::Direct);
    let (_, t) = picture(&[
        "############",
        "############",
        "..######....",
        "...####.....",
        "...####.....",
        "...####.....",
    ]);
    let density: Vec<f64> = t.iter().map(|&s| if s { 0.9 } else { 0.2 }).collect();
    let sol = solve(&model, &scales(&model, &density), None).unwrap();
    let active = vec![true; density.len()];
    let mut term = SupportTerm::new(&SupportSettings::default(), &model).unwrap();
    assert_eq!(term.role(), TermRole::Augment);
    let ev = term
        .evaluate(&state(&model, &density, &sol, &active))
        .unwrap();
    let v = model.element.volume;
    let rule = SupportRule::new([12, 6, 1], up(1, true), 45.0).unwrap();
    assert!((ev.value - rule.support_count(&t).unwrap() as f64 * v).abs() < 1e-12);
    for e in 0..t.len() {
        if !t[e] {
            continue;
        }
        let mut s = t.clone();
        s[e] = false;
        let after = rule.support_count(&s).unwrap() as f64 * v;
        assert!(
            (after - (ev.value + ev.field[e] * v)).abs() < 1e-12,
            "cell {e}"
        );
    }
    // The overhang tip (top-right corner) is cheaper to remove than the stem.
    assert_eq!(ev.field[11 + 12 * 4], -4.0);
    assert!(ev.field[11 + 12 * 4] < ev.field[4 + 12 * 2]);
    assert!(term.weight(0.3) > term.weight(1.0));
    let bad = SupportSettings {
        build_direction: Some("+z".into()),
        ..Default::default()
    };
    let e = SupportTerm::new(&bad, &model).err().unwrap().to_string();
    assert!(e.contains("support.build_direction"), "{e}");
}

// ---------------------------------------------------------------- stress

fn p_norm(model: &Model, density: &[f64], p: f64) -> (f64, Vec<f64>) {
    let sol = solve(model, &scales(model, density), None).unwrap();
    let u = sol.cases[0].displacement.to_box();
    let s = stress_sensitivity(model, density, &[u], p, None).unwrap();
    (s.p_norm, s.field)
}

/// The cells of a disc of radius `r` cells around node `(i, j)` of a 2D lattice.
fn disc(lat: &Lattice, i: usize, j: usize, r: f64) -> Vec<usize> {
    (0..lat.num_elems())
        .filter(|&e| {
            let c = lat.elem_coords(e);
            let dx = c[0] as f64 + 0.5 - i as f64;
            let dy = c[1] as f64 + 0.5 - j as f64;
            dx * dx + dy * dy <= r * r
        })
        .collect()
}

#[test]
fn stress_sensitivity_predicts_the_change_of_the_p_norm_when_holes_are_punched() {
    // A 2D cantilever 64 × 32 (direct solve), p = 4 and 8; holes of 12 cells (a disc of radius
    // 2 cells) punched at interior points, each compared with the predicted Σ_hole 𝒯 · V_e.
    let model = cantilever([64, 32, 1], 1.0, Method::Direct);
    let lat = model.lattice;
    let full = vec![1.0; lat.num_elems()];
    let points = [
        (12, 6),
        (12, 16),
        (12, 26),
        (24, 10),
        (32, 16),
        (32, 24),
        (44, 8),
        (48, 16),
        (54, 26),
        (20, 20),
    ];
    for p in [4.0, 8.0] {
        let (pn, field) = p_norm(&model, &full, p);
        let mut pred = Vec::new();
        let mut fd = Vec::new();
        for &(i, j) in &points {
            let hole = disc(&lat, i, j, 2.0);
            assert_eq!(hole.len(), 12);
            let mut d = full.clone();
            for &e in &hole {
                d[e] = 0.0;
            }
            let (pn2, _) = p_norm(&model, &d, p);
            fd.push(pn2 - pn);
            pred.push(hole.iter().map(|&e| field[e]).sum::<f64>() * model.element.volume);
        }
        let scale = fd.iter().map(|v| v.abs()).fold(0.0, f64::max);
        let mut worst: f64 = 0.0;
        for (k, (a, b)) in fd.iter().zip(&pred).enumerate() {
            eprintln!("p={p} point {:?}: fd {a:.4e} predicted {b:.4e}", points[k]);
            worst = worst.max((a - b).abs() / scale);
            if a.abs() > 0.1 * scale {
                assert_eq!(a.signum(), b.signum(), "sign at {:?}", points[k]);
            }
        }
        let ratio = fd
            .iter()
            .zip(&pred)
            .filter(|(a, _)| a.abs() > 0.1 * scale)
            .map(|(a, b)| a / b)
            .fold(1.0f64, |m, r| m.max(r).max(1.0 / r));
        eprintln!("p={p}: worst error {worst:.3} of the largest change, worst ratio {ratio:.2}");
        // The linearised adjoint misses the σ^p nonlinearity of the stress concentration around
        // the hole (it grows with p): tight at p = 4, a factor ~2.5 near peak stress at p = 8.
        if p == 4.0 {
            assert!(worst < 0.2, "p = {p}: worst error {worst}");
        } else {
            assert!(ratio < 3.0, "p = {p}: worst ratio {ratio}");
        }
        // Ranking: Spearman rank correlation of predicted and measured changes.
        let rank = |v: &[f64]| -> Vec<f64> {
            let mut ix: Vec<usize> = (0..v.len()).collect();
            ix.sort_by(|&a, &b| v[a].total_cmp(&v[b]));
            let mut r = vec![0.0; v.len()];
            for (k, &i) in ix.iter().enumerate() {
                r[i] = k as f64;
            }
            r
        };
        let (ra, rb) = (rank(&fd), rank(&pred));
        let n = ra.len() as f64;
        let d2: f64 = ra.iter().zip(&rb).map(|(a, b)| (a - b) * (a - b)).sum();
        let rho = 1.0 - 6.0 * d2 / (n * (n * n - 1.0));
        eprintln!("p={p}: rank correlation {rho:.3}");
        assert!(rho > 0.9, "p = {p}: rank correlation {rho}");
    }
}

#[test]
fn in_3d_the_stress_sensitivity_predicts_the_change_when_cavities_are_punched() {
    // A 3D cantilever 24 × 8 × 8 (multigrid), p = 4; cavities of 2 × 2 × 2 cells around
    // interior nodes, measured against Σ_cavity 𝒯 · V_e (spherical-cavity formula).
    let model = cantilever([24, 8, 8], 1.0, Method::Multigrid);
    let lat = model.lattice;
    let full = vec![1.0; lat.num_elems()];
    let p = 4.0;
    let (pn, field) = p_norm(&model, &full, p);
    let nodes = [
        (6, 2, 4),
        (6, 4, 4),
        (6, 6, 2),
        (12, 2, 4),
        (12, 4, 4),
        (18, 6, 4),
        (18, 4, 2),
        (9, 6, 6),
    ];
    let (mut fd, mut pred) = (Vec::new(), Vec::new());
    for &(i, j, k) in &nodes {
        let cells: Vec<usize> = (0..8)
            .map(|l| {
                lat.elem(
                    i - 1 + (l & 1),
                    j - 1 + ((l >> 1) & 1),
                    k - 1 + ((l >> 2) & 1),
                )
            })
            .collect();
        let mut d = full.clone();
        for &e in &cells {
            d[e] = 0.0;
        }
        fd.push(p_norm(&model, &d, p).0 - pn);
        pred.push(cells.iter().map(|&e| field[e]).sum::<f64>() * model.element.volume);
    }
    let scale = fd.iter().map(|v| v.abs()).fold(0.0, f64::max);
    let mut worst: f64 = 0.0;
    for (k, (a, b)) in fd.iter().zip(&pred).enumerate() {
        eprintln!("3D node {:?}: fd {a:.4e} predicted {b:.4e}", nodes[k]);
        worst = worst.max((a - b).abs() / scale);
        if a.abs() > 0.1 * scale {
            assert_eq!(a.signum(), b.signum(), "sign at {:?}", nodes[k]);
        }
    }
    eprintln!("3D p={p}: worst error {worst:.3} of the largest change");
    assert!(worst < 0.15, "worst error {worst}");
    // Each clearly measurable change within 15 % of its own size.
    for (k, (a, b)) in fd.iter().zip(&pred).enumerate() {
        if a.abs() > 0.1 * scale {
            assert!(
                (a - b).abs() < 0.15 * a.abs(),
                "at {:?}: {a} vs {b}",
                nodes[k]
            );
        }
    }
}

#[test]
fn the_stress_adjoint_by_multigrid_equals_the_adjoint_by_the_direct_solver() {
    for dims in [[48, 16, 1], [12, 6, 6]] {
        let md = cantilever(dims, 1.0, Method::Direct);
        let mm = cantilever(dims, 1.0, Method::Multigrid);
        let n = md.lattice.num_elems();
        let density: Vec<f64> = (0..n).map(|e| if e % 5 == 2 { 0.0 } else { 1.0 }).collect();
        let sol = solve(&md, &scales(&md, &density), None).unwrap();
        let u = sol.cases[0].displacement.to_box();
        let a = stress_sensitivity(&md, &density, &[u], 8.0, None).unwrap();
        let b = stress_sensitivity(&mm, &density, &[u], 8.0, None).unwrap();
        let m = a.adjoint[0].iter().map(|v| v.abs()).fold(0.0, f64::max);
        let err = a.adjoint[0]
            .iter()
            .zip(&b.adjoint[0])
            .map(|(x, y)| (x - y).abs())
            .fold(0.0, f64::max);
        eprintln!("{dims:?}: adjoint max difference {:.2e} of {m:.2e}", err);
        assert!(err <= 1e-6 * m, "{dims:?}: {err} vs {m}");
        let fm = a.field.iter().map(|v| v.abs()).fold(0.0, f64::max);
        let ferr = a
            .field
            .iter()
            .zip(&b.field)
            .map(|(x, y)| (x - y).abs())
            .fold(0.0, f64::max);
        assert!(ferr <= 1e-5 * fm, "{dims:?}: field {ferr} vs {fm}");
    }
}

#[test]
fn the_stress_term_reports_the_p_norm_and_a_limit() {
    let model = cantilever([24, 8, 1], 1.0, Method::Auto);
    let density = vec![1.0; model.lattice.num_elems()];
    let sol = solve(&model, &density, None).unwrap();
    let active = vec![true; density.len()];
    let settings: StressSettings = toml::from_str("limit = 2.0\np = 6").unwrap();
    let mut term = StressTerm::new(&settings, &model).unwrap();
    let ev = term
        .evaluate(&state(&model, &density, &sol, &active))
        .unwrap();
    assert_eq!(ev.limit, Some(2.0));
    let vm = feasible::fea::element_fields(&model, &density, sol.cases[0].displacement.to_box())
        .von_mises;
    let want = (vm.iter().map(|s| s.powi(6)).sum::<f64>() / vm.len() as f64).powf(1.0 / 6.0);
    assert!(
        (ev.value - want).abs() < 1e-10 * want,
        "{} vs {want}",
        ev.value
    );
    let max = vm.iter().copied().fold(0.0, f64::max);
    assert!(ev.value < max);
    assert!(toml::from_str::<StressSettings>("p = 1").is_ok());
    let bad: StressSettings = toml::from_str("p = 1").unwrap();
    let e = StressTerm::new(&bad, &model).err().unwrap().to_string();
    assert!(e.contains("stress.p"), "{e}");
}

// ---------------------------------------------------------------- tool

/// Collision count by direct summation over tool cells (no FFT).
fn brute_counts(
    dims: [usize; 3],
    solid: &[bool],
    t: &feasible::explore::tool::ToolVoxels,
) -> Vec<f64> {
    let n = dims.iter().product::<usize>();
    let mut out = vec![0.0; n];
    for (x, o) in out.iter_mut().enumerate() {
        let c = [
            x % dims[0],
            (x / dims[0]) % dims[1],
            x / (dims[0] * dims[1]),
        ];
        let mut s = 0.0;
        for mk in 0..t.dims[2] {
            for mj in 0..t.dims[1] {
                for mi in 0..t.dims[0] {
                    if t.values[mi + t.dims[0] * (mj + t.dims[1] * mk)] == 0.0 {
                        continue;
                    }
                    let m = [mi, mj, mk];
                    let mut y = [0i64; 3];
                    let mut inside = true;
                    for a in 0..3 {
                        y[a] = c[a] as i64 + m[a] as i64 - t.tip[a] as i64;
                        inside &= y[a] >= 0 && y[a] < dims[a] as i64;
                    }
                    if inside {
                        let yi =
                            y[0] as usize + dims[0] * (y[1] as usize + dims[1] * y[2] as usize);
                        if solid[yi] {
                            s += 1.0;
                        }
                    }
                }
            }
        }
        *o = s;
    }
    out
}

/// A T-shaped tool pointing along −x from its tip: a thin cutter (length 4, width 1) from the
/// tip at the origin to x = 4, then a wide holder (width 5) from x = 4 to x = 7.
fn t_tool() -> Polygon {
    let p = [
        (0.0, -0.6),
        (4.0, -0.6),
        (4.0, -2.6),
        (7.0, -2.6),
        (7.0, 2.6),
        (4.0, 2.6),
        (4.0, 0.6),
        (0.0, 0.6),
    ];
    Polygon::new(p.iter().map(|&(x, y)| DVec2::new(x - 0.1, y)).collect()).unwrap()
}

#[test]
fn tool_collision_counts_equal_a_direct_correlation() {
    let mut rng = Rng(12345);
    // 2D: random designs, the T tool at four angles.
    let grid = GridSpec::new(DVec3::ZERO, 1.0, [17, 11, 1]).unwrap();
    let rots: Vec<DMat3> = [0.0f64, 37.0, 90.0, 180.0]
        .iter()
        .map(|d| DMat3::from_rotation_z(d.to_radians()))
        .collect();
    let term = ToolTerm::with_shape("t", &ToolShape::Polygon(t_tool()), &rots, &grid).unwrap();
    for _ in 0..3 {
        let solid: Vec<bool> = (0..grid.len()).map(|_| rng.unit() < 0.5).collect();
        let counts = term.counts(&solid).unwrap();
        for (c, t) in counts.iter().zip(term.tools()) {
            assert_eq!(c, &brute_counts(grid.dims, &solid, t));
        }
        let mu = term.mu(&solid).unwrap();
        for e in 0..grid.len() {
            let want = counts
                .iter()
                .zip(term.tools())
                .map(|(c, t)| c[e] / t.count as f64)
                .fold(f64::INFINITY, f64::min);
            assert!((mu[e] - want).abs() < 1e-15);
        }
    }
    // 3D: the T tool extruded to a slab, as a closed mesh file, rotated about y and z.
    let mesh = PolyExtrusion::new(t_tool(), 2, -1.5, 1.5)
        .unwrap()
        .to_mesh()
        .unwrap();
    let dir = tempfile::tempdir().unwrap();
    save_mesh(&mesh, dir.path().join("tool.obj")).unwrap();
    let grid = GridSpec::new(DVec3::ZERO, 1.0, [9, 8, 7]).unwrap();
    let settings: ToolSettings = toml::from_str(
        "mesh = \"tool.obj\"\nrotations = [{ axis = [0, 1, 0], deg = 90 }, { axis = [0, 0, 1], deg = 180 }]",
    )
    .unwrap();
    let term = ToolTerm::new(&settings, &grid, dir.path()).unwrap();
    assert_eq!(term.tools().len(), 2);
    let solid: Vec<bool> = (0..grid.len()).map(|_| rng.unit() < 0.4).collect();
    let counts = term.counts(&solid).unwrap();
    for (c, t) in counts.iter().zip(term.tools()) {
        assert!(t.count > 40, "{}", t.count);
        assert_eq!(c, &brute_counts(grid.dims, &solid, t));
    }
}

#[test]
fn a_t_tool_from_the_left_sees_an_asymmetric_field_and_two_orientations_take_the_minimum() {
    // A solid block in the middle of a 2D grid, void margins all round.
    let grid = GridSpec::new(DVec3::ZERO, 1.0, [40, 20, 1]).unwrap();
    let solid: Vec<bool> = (0..grid.len())
        .map(|e| {
            let [i, j, _] = grid.coords(e);
            (12..28).contains(&i) && (4..16).contains(&j)
        })
        .collect();
    // At 0° the tool's body extends from the tip towards +x: it reaches a point from the
    // right. Rotated by 180° it reaches from the left.
    let one = ToolTerm::with_shape(
        "t",
        &ToolShape::Polygon(t_tool()),
        &[DMat3::from_rotation_z(std::f64::consts::PI)],
        &grid,
    )
    .unwrap();
    let other = ToolTerm::with_shape(
        "t",
        &ToolShape::Polygon(t_tool()),
        &[DMat3::IDENTITY],
        &grid,
    )
    .unwrap();
    let both = ToolTerm::with_shape(
        "t",
        &ToolShape::Polygon(t_tool()),
        &[
            DMat3::from_rotation_z(std::f64::consts::PI),
            DMat3::IDENTITY,
        ],
        &grid,
    )
    .unwrap();
    let m1 = one.mu(&solid).unwrap();
    let m2 = other.mu(&solid).unwrap();
    let mb = both.mu(&solid).unwrap();
    let at = |i: usize, j: usize| grid.index(i, j, 0);
    // Just outside the left face, middle height: the left-approaching tool is free.
    assert_eq!(m1[at(11, 10)], 0.0);
    // Just outside the right face the same tool reaches over the block: blocked.
    assert!(m1[at(28, 10)] > 0.3, "{}", m1[at(28, 10)]);
    // The field is not mirror-symmetric about the block's centre (x = 20).
    let asym: f64 = (0..20)
        .flat_map(|j| (0..20).map(move |i| (i, j)))
        .map(|(i, j)| (m1[at(i, j)] - m1[at(39 - i, j)]).abs())
        .sum();
    assert!(asym > 10.0, "{asym}");
    // Two orientations: the pointwise minimum, free on both sides, symmetric.
    for e in 0..grid.len() {
        assert_eq!(mb[e], m1[e].min(m2[e]));
    }
    assert_eq!(mb[at(11, 10)], 0.0);
    assert_eq!(mb[at(28, 10)], 0.0);
    let asym2: f64 = (0..20)
        .flat_map(|j| (0..20).map(move |i| (i, j)))
        .map(|(i, j)| (mb[at(i, j)] - mb[at(39 - i, j)]).abs())
        .sum();
    assert!(asym2 < 1e-12, "{asym2}");
    // Deep inside, the tool collides with most of its volume; within [0, 1] everywhere.
    assert!(mb[at(20, 10)] > 0.6);
    assert!(mb.iter().all(|&m| (0.0..=1.0).contains(&m)));
}

#[test]
fn the_tool_term_counts_removed_cells_the_tool_cannot_reach() {
    let model = cantilever([20, 10, 1], 1.0, Method::Auto);
    // A slot cut into the block from the left (reachable), and a closed pocket (unreachable).
    let density: Vec<f64> = (0..200)
        .map(|e| {
            let [i, j, _] = model.grid.coords(e);
            let slot = j == 5 && i < 6;
            let pocket = (12..14).contains(&i) && (4..6).contains(&j);
            if slot || pocket { 0.0 } else { 1.0 }
        })
        .collect();
    let sol = solve(&model, &scales(&model, &density), None).unwrap();
    let active = vec![true; 200];
    let settings: ToolSettings = toml::from_str(
        "polygon = [[-0.1, -0.4], [30, -0.4], [30, 0.4], [-0.1, 0.4]]\nangles_deg = [180]",
    )
    .unwrap();
    let mut term =
        feasible::explore::ToolTerm::new(&settings, &model.grid, Path::new(".")).unwrap();
    assert_eq!(term.role(), TermRole::Penalty);
    let ev = term
        .evaluate(&state(&model, &density, &sol, &active))
        .unwrap();
    // A thin bar from the left: the slot is reachable along its row, the pocket is not (4 cells).
    let r = term.last_report().unwrap();
    assert_eq!(r.inaccessible_cells, 4, "{r:?}");
    assert!((ev.value - 4.0).abs() < 1e-12);
    assert!(ev.field.iter().all(|&m| (0.0..=1.0).contains(&m)));
    assert!((term.weight(1.0) - 0.01).abs() < 1e-15);
    assert!((term.weight(0.3) - 0.2).abs() < 1e-15);
    let e = toml::from_str::<ToolSettings>("polygon = [[0, 0], [1, 0], [0, 1]]\nangle = 3")
        .unwrap_err()
        .to_string();
    assert!(e.contains("angle"), "{e}");
}

// ---------------------------------------------------------------- filters

fn random_field(n: usize, rng: &mut Rng) -> Vec<f64> {
    (0..n).map(|_| rng.unit() * 2.0 - 1.0).collect()
}

#[test]
fn the_extrusion_filter_makes_the_field_constant_along_its_axis() {
    let mut rng = Rng(7);
    for (dim, dims, axis) in [(2, [8, 5, 1], 1), (3, [4, 5, 6], 2), (3, [4, 5, 6], 0)] {
        let lat = Lattice::new(dim, dims);
        let n = lat.num_elems();
        let active: Vec<bool> = (0..n).map(|_| rng.unit() < 0.8).collect();
        let orig = random_field(n, &mut rng);
        let mut f = orig.clone();
        Extrusion { axis }.apply(&lat, &active, &mut f);
        // Each element: the mean over the elements of its column with the same activity (active
        // values never mix with inactive ones).
        for e in 0..n {
            let c = lat.elem_coords(e);
            let mut sum = 0.0;
            let mut cnt = 0;
            for l in 0..dims[axis] {
                let mut q = c;
                q[axis] = l;
                let j = lat.elem(q[0], q[1], q[2]);
                if active[j] == active[e] {
                    assert!((f[j] - f[e]).abs() < 1e-14);
                    sum += orig[j];
                    cnt += 1;
                }
            }
            assert!((f[e] - sum / cnt as f64).abs() < 1e-14);
        }
    }
}

#[test]
fn the_mirror_filter_makes_the_field_mirror_equal_and_rejects_off_centre_planes() {
    let mut rng = Rng(99);
    let grid = GridSpec::new(DVec3::new(-3.0, 1.0, 0.0), 0.5, [10, 7, 4]).unwrap();
    let lat = Lattice::new(3, grid.dims);
    let n = lat.num_elems();
    let active = vec![true; n];
    for (axis, at) in [(0, -0.5), (1, 2.75), (2, 1.0)] {
        let m = Mirror::new(axis, at, &grid).unwrap();
        let orig = random_field(n, &mut rng);
        let mut f = orig.clone();
        m.apply(&lat, &active, &mut f);
        for e in 0..n {
            let mut c = lat.elem_coords(e);
            c[axis] = grid.dims[axis] - 1 - c[axis];
            let j = lat.elem(c[0], c[1], c[2]);
            assert_eq!(f[e], f[j]);
            assert!((f[e] - 0.5 * (orig[e] + orig[j])).abs() < 1e-15);
        }
    }
    let e = Mirror::new(0, 0.0, &grid).err().unwrap().to_string();
    assert!(e.contains("x = 0") && e.contains("-0.5"), "{e}");
    let bad = FilterSettings::Mirror {
        axis: "y".into(),
        at: 2.0,
    };
    assert!(build_filter(&bad, &grid).is_err());
    let e = toml::from_str::<FilterSettings>("kind = \"mirror\"\naxis = \"x\"\nplane = 3")
        .unwrap_err()
        .to_string();
    assert!(e.contains("plane"), "{e}");
}

#[test]
fn the_feature_size_filter_is_the_cone_weighted_average_and_preserves_constants() {
    let mut rng = Rng(2024);
    for (dim, dims, h, r) in [(2, [11, 9, 1], 0.5, 1.3), (3, [6, 7, 5], 1.0, 2.2)] {
        let lat = Lattice::new(dim, dims);
        let n = lat.num_elems();
        let active: Vec<bool> = (0..n).map(|_| rng.unit() < 0.85).collect();
        let filt = FeatureSize::new(r, h).unwrap();
        let orig = random_field(n, &mut rng);
        let mut f = orig.clone();
        filt.apply(&lat, &active, &mut f);
        for e in 0..n {
            if !active[e] {
                assert_eq!(f[e], orig[e]);
                continue;
            }
            let ce = lat.elem_coords(e);
            let (mut s, mut w) = (0.0, 0.0);
            for j in 0..n {
                if !active[j] {
                    continue;
                }
                let cj = lat.elem_coords(j);
                let d = (0..3)
                    .map(|a| ((ce[a] as f64 - cj[a] as f64) * h).powi(2))
                    .sum::<f64>()
                    .sqrt();
                let wt = (r - d).max(0.0);
                s += wt * orig[j];
                w += wt;
            }
            assert!((f[e] - s / w).abs() < 1e-12, "{e}: {} vs {}", f[e], s / w);
        }
        let mut c = vec![3.25; n];
        filt.apply(&lat, &active, &mut c);
        assert!(c.iter().all(|&v| (v - 3.25).abs() < 1e-12));
    }
    let grid = GridSpec::new(DVec3::ZERO, 1.0, [4, 4, 1]).unwrap();
    let f = build_filter(&FilterSettings::FeatureSize { radius: 2.0 }, &grid).unwrap();
    assert_eq!(f.name(), "feature 2");
    assert!(build_filter(&FilterSettings::FeatureSize { radius: -1.0 }, &grid).is_err());
    let e = build_filter(&FilterSettings::Extrusion { axis: "z".into() }, &grid)
        .err()
        .unwrap()
        .to_string();
    assert!(e.contains("filter.axis"), "{e}");
}
