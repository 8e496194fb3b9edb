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

/// Why a motion leaves the plane z = 0 of a 2D problem, or `None` when it keeps it: rotations
/// and screws about an axis along z (a screw without advance), translations and keyframe
/// translations with z = 0, keyframe rotations about z only; a sequence keeps the plane when
/// every part does.
pub fn leaves_plane(m: &MotionSpec) -> Option<String> {
    let along_z = |a: &[f64; 3]| a[0] == 0.0 && a[1] == 0.0 && a[2] != 0.0;
    match m {
        MotionSpec::Rotation { axis, .. } if !along_z(axis) => Some(format!(
            "the rotation axis {axis:?} is not along z; use axis = [0, 0, 1] (or [0, 0, -1])"
        )),
        MotionSpec::Screw { axis, .. } if !along_z(axis) => Some(format!(
            "the screw axis {axis:?} is not along z; use axis = [0, 0, 1] and advance = 0, or a rotation"
        )),
        MotionSpec::Screw { advance, .. } if *advance != 0.0 => Some(format!(
            "the screw advances {advance} along z, out of the plane; use a rotation"
        )),
        MotionSpec::Translation { by, path } => {
            let bad = by
                .iter()
                .chain(path.iter().flatten())
                .find(|v| v[2] != 0.0)?;
            Some(format!(
                "the translation {bad:?} has a z component; give z = 0"
            ))
        }
        MotionSpec::Keyframes { poses } => poses.iter().enumerate().find_map(|(i, p)| {
            if p.rotation_deg[0] != 0.0 || p.rotation_deg[1] != 0.0 {
                Some(format!(
                    "keyframe {} rotates by {:?} about x or y; only the z angle may be non-zero",
                    i + 1,
                    p.rotation_deg
                ))
            } else if p.translation[2] != 0.0 {
                Some(format!(
                    "keyframe {} translates by {:?} along z; give z = 0",
                    i + 1,
                    p.translation
                ))
            } else {
                None
            }
        }),
        MotionSpec::Sequence { parts } => parts.iter().enumerate().find_map(|(i, p)| {
            leaves_plane(p).map(|why| format!("part {} of the sequence: {why}", i + 1))
        }),
        _ => None,
    }
}
