//! The 2.5D fixture example of paper §§4.4, 5.6 (Figs. 11, 17–19), `data/fixture25d.toml`, at a
//! coarse voxel: pruning by fixture accessibility gives a through-thickness (2.5D) maximal set
//! that loses the stock around every clamp by the head's radius; 3D exploration with the
//! through-cut filter traces extrusions from it down to vf 0.4, and every kept design passes
//! every check of the problem, accessibility included (the material-removing exploration
//! cannot break a pruned constraint).

use std::path::Path;

use feasible::explore::{self, Start, build_filter};
use feasible::geom::Occupancy;
use feasible::problem::Problem;
use feasible::workflow::{Checker, DesignInput};

fn fixture() -> Problem {
    let path = Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/data/fixture25d.toml"));
    let text = std::fs::read_to_string(path)
        .unwrap()
        .replace("voxel = 1.0", "voxel = 2.0");
    Problem::parse(&text, path).unwrap()
}

/// Whether every column along z of `cells` (dims `d`) is all solid or all void.
fn is_extrusion(cells: &[bool], d: [usize; 3]) -> bool {
    (0..d[0] * d[1]).all(|c| (0..d[2]).all(|k| cells[c + k * d[0] * d[1]] == cells[c]))
}

#[test]
fn the_fixture_example_prunes_a_2_5d_set_and_explores_extrusions_that_all_stay_accessible() {
    let problem = fixture();
    let model = problem.model().unwrap();
    let d = model.grid.dims;
    let (max, _) = problem.maximal_element(|_, _, _| {}).unwrap();
    let occ = &max.occupancy;
    assert!(is_extrusion(&occ.cells, d), "the maximal set is 2.5D");
    // The head (radius 7) cannot reach within 7 mm of a clamp, nor under one: a cell at the
    // stock's rim between two left clamps is kept, one under a clamp and one beside it are not.
    let at = |x: f64, y: f64| {
        let (i, j) = ((x / 2.0) as usize, (y / 2.0) as usize);
        occ.cells[i + j * d[0]]
    };
    assert!(
        at(1.0, 30.0),
        "the rim between the left clamps is reachable"
    );
    assert!(!at(1.0, 8.0), "under clamp 1");
    assert!(!at(9.0, 13.0), "beside clamp 1, within the head's radius");
    assert!(at(10.0, 30.0), "the bolt boss");
    assert!(at(40.0, 30.0), "the middle of the plate");
    let stock = (d[0] * d[1] * d[2]) as f64;
    let kept = occ.count() as f64 / stock;
    assert!((0.4..0.9).contains(&kept), "kept {kept} of the stock");

    let mut checker = Checker::new(&problem)
        .unwrap()
        .with_start(occ.clone())
        .unwrap();
    let settings = problem.file.explore.clone();
    let filters: Vec<_> = settings
        .filter
        .iter()
        .map(|f| build_filter(f, &model.grid).unwrap())
        .collect();
    let front = explore::trace(
        &model,
        &Start::maximal(&max),
        &settings,
        &mut [],
        &filters,
        &mut |_| {},
    )
    .unwrap();
    let last = front.points.last().unwrap();
    assert!(
        (last.volume_fraction - 0.4).abs() < 0.01,
        "ends at {}",
        last.volume_fraction
    );
    assert!(
        front
            .points
            .windows(2)
            .all(|w| w[1].compliance >= w[0].compliance * (1.0 - 1e-6)),
        "the front is monotone"
    );
    assert!(
        front.designs.len() >= 4,
        "designs at 1, 0.8, 0.6, 0.5 and 0.4"
    );
    for dsg in &front.designs {
        let cells: Vec<bool> = dsg.density.iter().map(|&x| x >= 0.5).collect();
        assert!(
            is_extrusion(&cells, d),
            "vf {}: an extrusion",
            dsg.volume_fraction
        );
        let design = Occupancy {
            spec: model.grid,
            cells,
        };
        let r = checker.check(&DesignInput::new("design", design)).unwrap();
        assert!(r.all_ok, "vf {}: {:?}", dsg.volume_fraction, r.rows);
    }
}
