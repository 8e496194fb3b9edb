//! Whole fronts with constraint terms, filters and load cases, against the paper's qualitative
//! results and independent recomputation: the T-tool fronts of Fig. 22, the support volumes of
//! Fig. 12, 2.5D extrusions in 3D, and weighted load cases re-solved design by design.

use std::path::Path;

use feasible::explore::tool::{ToolShape, ToolTerm};
use feasible::explore::{
    self, FilterSettings, ParetoFront, Settings, Start, build_filter, build_term,
};
use feasible::fea::{Face, Load, LoadKind, Material, Model, Region, SolverOptions, Support, solve};
use feasible::geom::GridSpec;
use feasible::geom::polygon::Polygon;
use glam::{DMat3, DVec2, DVec3};

fn load(case: &str, region: Region, f: DVec3) -> Load {
    Load {
        name: format!("{case} load"),
        case: case.into(),
        region,
        kind: LoadKind::Force(f),
    }
}

/// A cantilever clamped on x−, with the given loads.
fn cantilever(dims: [usize; 3], loads: &[Load]) -> Model {
    let grid = GridSpec::new(DVec3::ZERO, 1.0, dims).unwrap();
    let wall = Support {
        name: "wall".into(),
        region: Region::Face(Face::parse("x-").unwrap()),
        fix: [true; 3],
    };
    Model::new(
        grid,
        Material::default(),
        &[wall],
        loads,
        SolverOptions::default(),
    )
    .unwrap()
}

/// The 2D cantilever of paper Fig. 20: unit load down at the middle of the right edge.
fn tip_cantilever(nx: usize, ny: usize) -> Model {
    let at = DVec3::new(nx as f64, ny as f64 / 2.0, 0.0);
    cantilever(
        [nx, ny, 1],
        &[load(
            "default",
            Region::Point(at),
            DVec3::new(0.0, -1.0, 0.0),
        )],
    )
}

fn trace_with(model: &Model, settings: &Settings) -> ParetoFront {
    let mut terms: Vec<_> = settings
        .term
        .iter()
        .map(|t| build_term(t, model, Path::new(".")).unwrap())
        .collect();
    let filters: Vec<_> = settings
        .filter
        .iter()
        .map(|f| build_filter(f, &model.grid).unwrap())
        .collect();
    explore::trace(
        model,
        &Start::domain(model),
        settings,
        &mut terms,
        &filters,
        &mut |_| {},
    )
    .unwrap()
}

/// The point traced at exactly `vf` (a `designs_at` landmark).
fn at(front: &ParetoFront, vf: f64) -> &feasible::explore::FrontPoint {
    front
        .points
        .iter()
        .find(|p| (p.volume_fraction - vf).abs() < 0.01)
        .unwrap_or_else(|| panic!("no point at vf {vf}; stop: {:?}", front.stop_reason))
}

fn solid(density: &[f64]) -> Vec<bool> {
    density.iter().map(|&d| d >= 0.5).collect()
}

// ---------------------------------------------------------------- tool access (Fig. 20–22)

/// The T-shaped tool: a thin cutter (width 1.2) from the tip at the origin to x = 4, a wide
/// holder (width 5.2) from 4 to 7, body towards +x.
const T_TOOL: &str = "polygon = [[-0.1, -0.6], [4, -0.6], [4, -2.6], [7, -2.6], [7, 2.6], [4, 2.6], [4, 0.6], [-0.1, 0.6]]";

fn t_polygon() -> Polygon {
    let p = [
        (-0.1, -0.6),
        (4.0, -0.6),
        (4.0, -2.6),
        (7.0, -2.6),
        (7.0, 2.6),
        (4.0, 2.6),
        (4.0, 0.6),
        (-0.1, 0.6),
    ];
    Polygon::new(p.iter().map(|&(x, y)| DVec2::new(x, y)).collect()).unwrap()
}

fn tool_settings(angles: &str) -> Settings {
    let text = format!(
        "min_volume_fraction = 0.7\ndesigns_at = [0.9, 0.8, 0.7]\n\
         [[term]]\nkind = \"tool\"\n{T_TOOL}\nangles_deg = {angles}\n"
    );
    toml::from_str(&text).unwrap()
}

/// Mean over the removed cells of μ, the fraction of the T tool that collides with the design
/// when its tip is at the cell, for the tool at `angles` (degrees): 0 where the tool reaches.
fn mean_mu_removed(model: &Model, density: &[f64], angles: &[f64]) -> f64 {
    let rots: Vec<DMat3> = angles
        .iter()
        .map(|d| DMat3::from_rotation_z(d.to_radians()))
        .collect();
    let term =
        ToolTerm::with_shape("t", &ToolShape::Polygon(t_polygon()), &rots, &model.grid).unwrap();
    let s = solid(density);
    let mu = term.mu(&s).unwrap();
    let removed: Vec<f64> = (0..s.len()).filter(|&e| !s[e]).map(|e| mu[e]).collect();
    removed.iter().sum::<f64>() / removed.len().max(1) as f64
}

#[test]
fn with_a_t_tool_the_fronts_order_as_in_fig_22_and_removed_material_is_reachable() {
    let model = tip_cantilever(60, 30);
    let plain = Settings {
        min_volume_fraction: 0.7,
        designs_at: vec![0.9, 0.8, 0.7],
        ..Settings::default()
    };
    let none = trace_with(&model, &plain);
    // 180°: the body extends towards −x, the tool comes from the left (the paper's 0°).
    let left = trace_with(&model, &tool_settings("[180]"));
    let both = trace_with(&model, &tool_settings("[180, 0]"));
    for vf in [0.8, 0.7] {
        let (n, b, l) = (
            at(&none, vf).compliance,
            at(&both, vf).compliance,
            at(&left, vf).compliance,
        );
        println!("vf {vf}: no tool {n:.3}, left and right {b:.3}, left only {l:.3}");
        assert!(n <= b && b <= l, "vf {vf}: {n} {b} {l}");
    }
    // Fig. 22: both orientations stay close to the unconstrained front, one alone is clearly worse.
    let (n, b, l) = (
        at(&none, 0.7).compliance,
        at(&both, 0.7).compliance,
        at(&left, 0.7).compliance,
    );
    assert!(b / n < 1.15, "{b} / {n}");
    assert!(l / n > 1.18, "{l} / {n}");
    assert!(l - n > 2.0 * (b - n), "{n} {b} {l}");
    // The tool reaches (almost) every removed cell of the designs traced with it; the
    // unconstrained design has pockets it cannot reach (so the measure can fail).
    let last = |f: &ParetoFront| f.designs.last().unwrap().density.clone();
    let mu_both = mean_mu_removed(&model, &last(&both), &[180.0, 0.0]);
    let mu_left = mean_mu_removed(&model, &last(&left), &[180.0]);
    let mu_none_both = mean_mu_removed(&model, &last(&none), &[180.0, 0.0]);
    let mu_none_left = mean_mu_removed(&model, &last(&none), &[180.0]);
    println!(
        "mean μ over removed cells: both {mu_both:.4} (no tool: {mu_none_both:.4}), \
         left {mu_left:.4} (no tool: {mu_none_left:.4})"
    );
    assert!(mu_both < 0.03, "{mu_both}");
    assert!(mu_none_both > 4.0 * mu_both, "{mu_none_both}");
    // One orientation is a penalty, not a wall (paper 5.7): it trades compliance for access,
    // so the removed cells are far more reachable than without the term, not all reachable.
    assert!(mu_left < 0.6 * mu_none_left, "{mu_left} vs {mu_none_left}");
    // The tool term's value (inaccessible removed volume) is reported at every point.
    assert!(both.points.iter().all(|p| p.terms.len() == 1));
}

// ---------------------------------------------------------------- support volume (Fig. 12)

/// `data/explore/cantilever_support.toml` at voxel 1 (60 × 30 cells), with `weight` added to its
/// support term: its model and its `[explore]` settings.
fn support_problem(weight: &str) -> (Model, Settings) {
    let path = Path::new(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/data/explore/cantilever_support.toml"
    ));
    let text = std::fs::read_to_string(path).unwrap();
    assert!(text.contains("voxel = 0.25") && text.contains("kind = \"support\""));
    let text = text.replace("voxel = 0.25", "voxel = 1.0").replace(
        "kind = \"support\"",
        &format!("kind = \"support\"\n{weight}"),
    );
    let problem = feasible::problem::Problem::parse(&text, path).unwrap();
    (problem.model().unwrap(), problem.file.explore.clone())
}

#[test]
fn below_seventy_percent_the_support_term_needs_less_support_as_in_fig_12() {
    // Weight 0: the support volume is measured at every point but does not steer the design.
    let (model, zero) = support_problem("weight = { start = 0.0, end = 0.0, end_fraction = 0.0 }");
    assert_eq!(model.grid.dims, [60, 30, 1]);
    let without = trace_with(&model, &zero);
    let (_, given) = support_problem("");
    let with = trace_with(&model, &given);
    let support = |f: &ParetoFront, vf: f64| at(f, vf).terms[0].value;
    for vf in [0.9, 0.7, 0.6, 0.5, 0.4] {
        println!(
            "vf {vf}: support {:.0} without the term, {:.0} with; compliance {:.3} / {:.3}",
            support(&without, vf),
            support(&with, vf),
            at(&without, vf).compliance,
            at(&with, vf).compliance
        );
    }
    for vf in [0.6, 0.5, 0.4] {
        assert!(
            support(&with, vf) < 0.75 * support(&without, vf),
            "vf {vf}: {} vs {}",
            support(&with, vf),
            support(&without, vf)
        );
        // Less support costs stiffness: the unconstrained trace is the stiffer one.
        assert!(at(&with, vf).compliance >= 0.99 * at(&without, vf).compliance);
    }
    // The measured support of the design equals an independent recount on the kept design.
    let rule = feasible::explore::support::SupportRule::new(
        model.grid.dims,
        feasible::explore::terms::parse_axis("b", "+y").unwrap(),
        45.0,
    )
    .unwrap();
    let d = with.designs.last().unwrap();
    let count = rule.support_count(&solid(&d.density)).unwrap() as f64;
    assert_eq!(count, support(&with, d.volume_fraction));
}

// ---------------------------------------------------------------- 2.5D in 3D

#[test]
fn the_extrusion_filter_traces_3d_designs_that_are_extrusions() {
    // A line load along z at the tip, so that the frozen cells are extruded too.
    let (nx, ny, nz) = (20, 10, 6);
    let tip = Region::Box {
        min: DVec3::new(nx as f64, ny as f64 / 2.0, 0.0),
        max: DVec3::new(nx as f64, ny as f64 / 2.0, nz as f64),
    };
    let model = cantilever(
        [nx, ny, nz],
        &[load("default", tip, DVec3::new(0.0, -1.0, 0.0))],
    );
    let settings = Settings {
        min_volume_fraction: 0.5,
        designs_at: vec![0.7],
        filter: vec![FilterSettings::Extrusion { axis: "z".into() }],
        ..Settings::default()
    };
    let front = trace_with(&model, &settings);
    assert!(front.points.last().unwrap().volume_fraction < 0.52);
    let g = model.grid;
    for d in &front.designs {
        let mut varying = 0;
        for j in 0..ny {
            for i in 0..nx {
                let base = d.density[g.index(i, j, 0)];
                varying += (1..nz)
                    .filter(|&k| (d.density[g.index(i, j, k)] - base).abs() > 1e-9)
                    .count();
            }
        }
        assert_eq!(varying, 0, "vf {}", d.volume_fraction);
    }
    // Without the filter the same problem's design is not an extrusion (the test can fail):
    // a point load in the middle of the tip edge makes the design vary along z.
    let point = Region::Point(DVec3::new(nx as f64, ny as f64 / 2.0, nz as f64 / 2.0));
    let model = cantilever(
        [nx, ny, nz],
        &[load("default", point, DVec3::new(0.0, -1.0, 0.0))],
    );
    let front = trace_with(
        &model,
        &Settings {
            filter: Vec::new(),
            ..settings
        },
    );
    let d = front.designs.last().unwrap();
    let varying = (0..nx * ny)
        .filter(|&c| {
            let (i, j) = (c % nx, c / nx);
            let base = d.density[g.index(i, j, 0)];
            (1..nz).any(|k| (d.density[g.index(i, j, k)] - base).abs() > 1e-9)
        })
        .count();
    assert!(varying > 10, "{varying}");
}

/// A 2D cantilever 40×20 with two tip loads at mirror-image points, 1 down at 3/4 height and
/// 0.3 up at 1/4: the frozen cells are mirror-symmetric, the loading is not, so the unfiltered
/// designs are not symmetric about mid-height.
fn asymmetric_cantilever() -> Model {
    cantilever(
        [40, 20, 1],
        &[
            load(
                "default",
                Region::Point(DVec3::new(40.0, 15.0, 0.0)),
                DVec3::new(0.0, -1.0, 0.0),
            ),
            load(
                "default",
                Region::Point(DVec3::new(40.0, 5.0, 0.0)),
                DVec3::new(0.0, 0.3, 0.0),
            ),
        ],
    )
}

/// Cells of `d` whose mirror image about mid-height differs.
fn mirror_mismatch(d: &[f64], nx: usize, ny: usize) -> usize {
    (0..nx * ny)
        .filter(|&c| {
            let (i, j) = (c % nx, c / nx);
            (d[c] - d[i + (ny - 1 - j) * nx]).abs() > 1e-9
        })
        .count()
}

#[test]
fn the_mirror_filter_traces_mirror_equal_designs_where_the_load_is_not_symmetric() {
    let model = asymmetric_cantilever();
    let settings = Settings {
        min_volume_fraction: 0.5,
        designs_at: vec![0.7],
        filter: vec![FilterSettings::Mirror {
            axis: "y".into(),
            at: 10.0,
        }],
        ..Settings::default()
    };
    let front = trace_with(&model, &settings);
    assert!(front.points.last().unwrap().volume_fraction < 0.52);
    for d in &front.designs {
        let m = mirror_mismatch(&d.density, 40, 20);
        assert_eq!(
            m, 0,
            "vf {}: {m} cells differ from their mirror image",
            d.volume_fraction
        );
    }
    // Without the filter the designs are not symmetric (the test can fail).
    let free = trace_with(
        &model,
        &Settings {
            filter: Vec::new(),
            ..settings
        },
    );
    let m = mirror_mismatch(&free.designs.last().unwrap().density, 40, 20);
    assert!(m > 20, "without the filter only {m} cells differ");
}

/// Solid–void edges of a 2D design (density ≥ ½ solid), the domain's boundary excluded: the
/// perimeter of its holes and members.
fn perimeter(d: &[f64], nx: usize, ny: usize) -> usize {
    let solid = |i: usize, j: usize| d[i + j * nx] >= 0.5;
    let mut n = 0;
    for j in 0..ny {
        for i in 0..nx {
            n += (i + 1 < nx && solid(i, j) != solid(i + 1, j)) as usize;
            n += (j + 1 < ny && solid(i, j) != solid(i, j + 1)) as usize;
        }
    }
    n
}

#[test]
fn the_feature_size_filter_traces_designs_with_fewer_thinner_members() {
    let model = tip_cantilever(60, 30);
    let settings = Settings {
        min_volume_fraction: 0.4,
        designs_at: vec![0.4],
        ..Settings::default()
    };
    let free = trace_with(&model, &settings);
    let filtered = trace_with(
        &model,
        &Settings {
            filter: vec![FilterSettings::FeatureSize { radius: 4.0 }],
            ..settings
        },
    );
    let p = |f: &ParetoFront| perimeter(&f.designs.last().unwrap().density, 60, 30);
    let (a, b) = (p(&free), p(&filtered));
    eprintln!("perimeter at vf 0.4: {a} cell edges without the filter, {b} with radius 4");
    assert!(
        (b as f64) < 0.85 * a as f64,
        "the filter should merge members: perimeter {b} vs {a}"
    );
}

// ---------------------------------------------------------------- load cases

/// Two load cases: "up" at the top right corner, "down" at the bottom right corner.
fn two_case_cantilever() -> Model {
    let (nx, ny) = (40, 20);
    cantilever(
        [nx, ny, 1],
        &[
            load(
                "up",
                Region::Point(DVec3::new(nx as f64, ny as f64, 0.0)),
                DVec3::new(0.0, 1.0, 0.0),
            ),
            load(
                "down",
                Region::Point(DVec3::new(nx as f64, 0.0, 0.0)),
                DVec3::new(0.0, -1.0, 0.0),
            ),
        ],
    )
}

/// Σ w_c C_c of `density`, by an independent solve of each case.
fn weighted(model: &Model, density: &[f64], w_up: f64, w_down: f64) -> f64 {
    let scale: Vec<f64> = density
        .iter()
        .map(|&d| d.max(model.material.void_scale))
        .collect();
    let sol = solve(model, &scale, None).unwrap();
    sol.cases
        .iter()
        .map(|c| c.compliance * if c.name == "up" { w_up } else { w_down })
        .sum()
}

#[test]
fn two_load_cases_trace_the_weighted_sum_of_their_compliances() {
    let model = two_case_cantilever();
    let settings = |w_down: f64| Settings {
        min_volume_fraction: 0.5,
        designs_at: vec![0.7],
        case_weights: [("down".to_string(), w_down)].into_iter().collect(),
        ..Settings::default()
    };
    let even = trace_with(&model, &settings(1.0));
    let heavy = trace_with(&model, &settings(4.0));
    // Each recorded compliance is the weighted sum, recomputed from the kept design.
    for (front, w) in [(&even, 1.0), (&heavy, 4.0)] {
        for d in &front.designs {
            let p = at(front, d.volume_fraction);
            let j = weighted(&model, &d.density, 1.0, w);
            assert!(
                (p.compliance - j).abs() <= 1e-5 * j,
                "vf {}: {} vs {j}",
                d.volume_fraction,
                p.compliance
            );
        }
    }
    // Each trace is better at its own objective than the other trace's design.
    let (de, dh) = (
        &even.designs.last().unwrap().density,
        &heavy.designs.last().unwrap().density,
    );
    let (e_on_e, h_on_e) = (
        weighted(&model, de, 1.0, 1.0),
        weighted(&model, dh, 1.0, 1.0),
    );
    let (e_on_h, h_on_h) = (
        weighted(&model, de, 1.0, 4.0),
        weighted(&model, dh, 1.0, 4.0),
    );
    println!(
        "even weights: {e_on_e:.3} (own) vs {h_on_e:.3}; 1:4 weights: {h_on_h:.3} (own) vs {e_on_h:.3}"
    );
    assert!(e_on_e < h_on_e && h_on_h < e_on_h);
    // Equal weights on mirror-image loads give a design nearly symmetric about mid-height.
    let g = model.grid;
    let [nx, ny, _] = g.dims;
    let asym = (0..ny)
        .flat_map(|j| (0..nx).map(move |i| (i, j)))
        .filter(|&(i, j)| (de[g.index(i, j, 0)] >= 0.5) != (de[g.index(i, ny - 1 - j, 0)] >= 0.5))
        .count();
    assert!(asym <= nx * ny / 50, "{asym} cells break the symmetry");
}
