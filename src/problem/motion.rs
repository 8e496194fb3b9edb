//! Motions from their problem-file form ([`MotionSpec`]) to library values ([`Motion`]).

use glam::{DAffine3, DQuat, DVec3};

use crate::error::{Error, Result};
use crate::geom::motion::Motion;
use crate::problem::spec::MotionSpec;

/// A motion value from its problem-file form.
pub fn build_motion(m: &MotionSpec) -> Result<Motion> {
    let v = |a: &[f64; 3]| DVec3::from_array(*a);
    match m {
        MotionSpec::Rotation {
            axis,
            pivot,
            from_deg,
            to_deg,
        } => Motion::rotation_deg(v(axis), v(pivot), *from_deg, *to_deg),
        MotionSpec::Screw {
            axis,
            pivot,
            from_deg,
            to_deg,
            advance,
        } => Motion::screw_deg(v(axis), v(pivot), *from_deg, *to_deg, *advance),
        MotionSpec::Translation { by, path } => match (by, path) {
            (Some(b), None) => Motion::translation(vec![DVec3::ZERO, v(b)]),
            (None, Some(p)) => Motion::translation(p.iter().map(v).collect()),
            _ => Err(Error::Invalid(
                "a translation needs exactly one of `by` or `path`".into(),
            )),
        },
        MotionSpec::Keyframes { poses } => Motion::keyframes(
            poses
                .iter()
                .map(|p| {
                    let r = p.rotation_deg.map(f64::to_radians);
                    DAffine3::from_rotation_translation(
                        DQuat::from_euler(glam::EulerRot::XYZ, r[0], r[1], r[2]),
                        v(&p.translation),
                    )
                })
                .collect(),
        ),
        MotionSpec::Sequence { parts } => {
            if parts.is_empty() {
                return Err(Error::Invalid("a sequence needs at least one part".into()));
            }
            Ok(Motion::Sequence(
                parts.iter().map(build_motion).collect::<Result<_>>()?,
            ))
        }
    }
}
