//! Solves of the design's stiffness system for arbitrary right-hand sides (adjoint problems).
//!
//! A constraint on a function F(u) of the displacement (e.g. a stress p-norm) needs the adjoint
//! λ with `K λ = ∂F/∂u` for its sensitivity. [`solve_rhs`] solves `K(s) x = b` for any number of
//! right-hand sides with the same stiffness as [`crate::fea::solve()`]: the same element scales,
//! the same fixed dofs (homogeneous: `x = 0` there, whatever `b` holds), the same method choice
//! (`model.options`: direct below `direct_max_dofs`, else multigrid-preconditioned CG with the
//! same hierarchy settings and tolerance `‖b − K x‖ ≤ tol ‖b‖`, dense or sparse as the forward solve). The factorisation or hierarchy
//! is built once per call and shared by all right-hand sides. The CG loop is a copy of the
//! forward solve's (kept private there); both use the public operator and hierarchy.

use crate::error::{Error, Result};
use crate::fea::active::ActiveSystem;
use crate::fea::model::{Method, Model, SolverOptions};
use crate::fea::multigrid::{DirectSolver, Hierarchy, fine_stencil};
use crate::fea::operator::FineOperator;
use crate::fea::solve::pcg;

/// Solutions of `K(element_scale) x = b` for each `b` in `rhs` (each a dof vector), with
/// `x = 0` at the fixed dofs; `warm` gives CG start vectors (one per right-hand side, ignored by
/// the direct solver). Uses `model.options`.
pub fn solve_rhs(
    model: &Model,
    element_scale: &[f64],
    rhs: &[Vec<f64>],
    warm: Option<&[Vec<f64>]>,
) -> Result<Vec<Vec<f64>>> {
    solve_rhs_with(model, element_scale, rhs, warm, &model.options)
}

/// [`solve_rhs`] with explicit solver options.
pub fn solve_rhs_with(
    model: &Model,
    element_scale: &[f64],
    rhs: &[Vec<f64>],
    warm: Option<&[Vec<f64>]>,
    opts: &SolverOptions,
) -> Result<Vec<Vec<f64>>> {
    let ne = model.lattice.num_elems();
    if element_scale.len() != ne {
        return Err(Error::Invalid(format!(
            "element_scale has {} values but the grid has {ne} elements",
            element_scale.len()
        )));
    }
    if let Some(e) = element_scale
        .iter()
        .position(|v| !(v.is_finite() && *v > 0.0))
    {
        return Err(Error::Invalid(format!(
            "element {e} has stiffness scale {}: scales must be positive and finite",
            element_scale[e]
        )));
    }
    let n = model.num_dofs();
    if let Some((i, b)) = rhs.iter().enumerate().find(|(_, b)| b.len() != n) {
        return Err(Error::Invalid(format!(
            "right-hand side {i} has {} values but the model has {n} dofs",
            b.len()
        )));
    }
    if rhs.iter().any(|b| b.iter().any(|v| !v.is_finite())) {
        return Err(Error::Numerical(
            "an adjoint right-hand side is not finite".into(),
        ));
    }
    rayon::scope(|_| solve_in_pool(model, element_scale, rhs, warm, opts))
}

fn solve_in_pool(
    model: &Model,
    element_scale: &[f64],
    rhs: &[Vec<f64>],
    warm: Option<&[Vec<f64>]>,
    opts: &SolverOptions,
) -> Result<Vec<Vec<f64>>> {
    let system_scale = model.system_scale(element_scale);
    let n = model.num_dofs();
    let method = match opts.method {
        Method::Auto if n <= opts.direct_max_dofs => Method::Direct,
        Method::Auto => Method::Multigrid,
        m => m,
    };
    // The sparse system has no dof outside the model; the box's systems hold them at zero.
    let held = match model.sparse(opts) && method != Method::Direct {
        true => std::borrow::Cow::Borrowed(model.fixed.as_slice()),
        false => model.held_dofs(),
    };
    let op = FineOperator {
        lat: model.lattice,
        ke: &model.element.stiffness,
        scale: &system_scale,
        fixed: &held,
    };
    let rhs: Vec<Vec<f64>> = rhs
        .iter()
        .map(|b| {
            let mut b = b.clone();
            for &d in held.iter() {
                b[d] = 0.0;
            }
            b
        })
        .collect();
    let mut out = Vec::with_capacity(rhs.len());
    match method {
        Method::Direct => {
            let mask = model.fixed_mask();
            let st = fine_stencil(&op, &mask);
            let (mut direct, sym) =
                DirectSolver::new(&st, &mask, model.direct_symbolic.get(&model.lattice))?;
            model.direct_symbolic.set(model.lattice, sym);
            for b in rhs {
                let mut x = b;
                direct.solve_in_place(&mut x);
                for &d in held.iter() {
                    x[d] = 0.0;
                }
                if x.iter().any(|v| !v.is_finite()) {
                    return Err(Error::Numerical(
                        "the direct adjoint solve produced non-finite values".into(),
                    ));
                }
                out.push(x);
            }
        }
        _ if model.sparse(opts) => {
            let mut sys = ActiveSystem::new(model, &opts.multigrid)?;
            sys.set_design(&system_scale)?;
            for (i, b) in rhs.iter().enumerate() {
                let x0 = warm
                    .and_then(|w| w.get(i))
                    .map(|w| w.as_slice())
                    .filter(|w| w.len() == n);
                out.push(sys.solve(b, x0, opts)?.displacement);
            }
        }
        _ => {
            let mut h = Hierarchy::new(
                &op,
                &model.fixed_mask(),
                &opts.multigrid,
                &model.mg_symbolic,
            )?;
            for (i, b) in rhs.iter().enumerate() {
                let x0 = warm
                    .and_then(|w| w.get(i))
                    .map(|w| w.as_slice())
                    .filter(|w| w.len() == n);
                out.push(pcg(&op, &mut h, b, x0, opts)?.x);
            }
        }
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::fea::{Face, Load, LoadKind, Material, Region, Support, solve};
    use crate::geom::GridSpec;
    use glam::DVec3;

    fn cantilever(method: Method, nx: usize, ny: usize, nz: usize) -> Model {
        let grid = GridSpec::new(DVec3::ZERO, 1.0, [nx, ny, nz]).unwrap();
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
        let options = SolverOptions {
            method,
            tolerance: 1e-10,
            multigrid: crate::fea::MultigridOptions {
                max_coarse_dofs: 200,
                ..Default::default()
            },
            ..Default::default()
        };
        Model::new(grid, Material::default(), &[support], &[load], options).unwrap()
    }

    #[test]
    fn the_load_as_right_hand_side_gives_the_forward_displacement() {
        for (method, dims) in [
            (Method::Direct, [24, 8, 1]),
            (Method::Multigrid, [24, 8, 1]),
            (Method::Multigrid, [8, 4, 4]),
        ] {
            let m = cantilever(method, dims[0], dims[1], dims[2]);
            let mut scale = vec![1.0; m.lattice.num_elems()];
            for (e, s) in scale.iter_mut().enumerate() {
                if e % 7 == 3 {
                    *s = 1e-3;
                }
            }
            let sol = solve(&m, &scale, None).unwrap();
            let f = sol.cases[0].force.to_box().to_vec();
            let x = solve_rhs(&m, &scale, &[f], None).unwrap();
            let u = sol.cases[0].displacement.to_box();
            let err = x[0]
                .iter()
                .zip(u)
                .map(|(a, b)| (a - b).abs())
                .fold(0.0, f64::max);
            let umax = u.iter().map(|v| v.abs()).fold(0.0, f64::max);
            assert!(err <= 1e-6 * umax, "{method:?} {dims:?}: {err} vs {umax}");
        }
    }

    #[test]
    fn multigrid_and_direct_agree_on_an_arbitrary_right_hand_side() {
        let md = cantilever(Method::Direct, 20, 6, 1);
        let mm = cantilever(Method::Multigrid, 20, 6, 1);
        let n = md.num_dofs();
        let b: Vec<f64> = (0..n).map(|i| ((i * 37 % 11) as f64 - 5.0) * 0.1).collect();
        let scale: Vec<f64> = (0..md.lattice.num_elems())
            .map(|e| 0.2 + 0.8 * ((e * 13 % 5) as f64 / 4.0))
            .collect();
        let xd = solve_rhs(&md, &scale, std::slice::from_ref(&b), None).unwrap();
        let xm = solve_rhs(&mm, &scale, &[b], None).unwrap();
        let scale_x = xd[0].iter().map(|v| v.abs()).fold(0.0, f64::max);
        let err = xd[0]
            .iter()
            .zip(&xm[0])
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, f64::max);
        assert!(err <= 1e-6 * scale_x, "{err} vs {scale_x}");
        for &d in &md.fixed {
            assert_eq!(xd[0][d], 0.0);
            assert_eq!(xm[0][d], 0.0);
        }
    }
}
