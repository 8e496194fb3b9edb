//! Rigid motions as values: one-parameter families of poses τ(s), s ∈ [0, 1] — rotation about an
//! axis, polyline translation, screw, keyframes, and sequences of these.

use glam::{DAffine3, DQuat, DVec3};

use crate::error::{Error, Result};

/// A one-parameter family of rigid poses τ(s), s ∈ [0, 1].
#[derive(Clone, Debug, PartialEq)]
pub enum Motion {
    /// Rotation by θ(s) = from + s (to − from) radians about the line through `pivot` along the
    /// unit `axis` (right-hand rule: negative angles turn clockwise seen from +axis).
    Rotation {
        /// Unit axis direction.
        axis: DVec3,
        /// A point on the axis.
        pivot: DVec3,
        /// Start angle, radians.
        from: f64,
        /// End angle, radians.
        to: f64,
    },
    /// Translation along a polyline of displacements, at constant speed by arc length.
    Translation {
        /// Displacements at the corners (the first is usually zero).
        path: Vec<DVec3>,
    },
    /// Rotation as [`Motion::Rotation`] plus `advance · s` along the axis.
    Screw {
        /// Unit axis direction.
        axis: DVec3,
        /// A point on the axis.
        pivot: DVec3,
        /// Start angle, radians.
        from: f64,
        /// End angle, radians.
        to: f64,
        /// Total translation along the axis.
        advance: f64,
    },
    /// Poses at s = i / (n − 1), rotation interpolated by slerp and translation linearly.
    Keyframes(Vec<DAffine3>),
    /// Each part in turn; part i covers s ∈ [i/n, (i+1)/n]. The first part moves the point as it
    /// would alone; every later part moves it relative to its own start, τᵢ(t) τᵢ(0)⁻¹, from where
    /// the previous part left it, so the trajectory is continuous even when a part does not start
    /// at rest (`from_deg ≠ 0`, a path not starting at 0).
    Sequence(Vec<Motion>),
}

fn unit(axis: DVec3, what: &str) -> Result<DVec3> {
    let l = axis.length();
    if !(l.is_finite() && l > 0.0) {
        return Err(Error::Invalid(format!(
            "{what} axis {axis} must be a non-zero finite vector"
        )));
    }
    Ok(axis / l)
}

fn finite(x: f64, what: &str) -> Result<f64> {
    if x.is_finite() {
        Ok(x)
    } else {
        Err(Error::Invalid(format!("{what} {x} is not finite")))
    }
}

impl Motion {
    /// A rotation in degrees (validated; the axis is normalised).
    pub fn rotation_deg(axis: DVec3, pivot: DVec3, from_deg: f64, to_deg: f64) -> Result<Self> {
        if !pivot.is_finite() {
            return Err(Error::Invalid(format!(
                "rotation pivot {pivot} is not finite"
            )));
        }
        Ok(Motion::Rotation {
            axis: unit(axis, "rotation")?,
            pivot,
            from: finite(from_deg, "rotation from_deg")?.to_radians(),
            to: finite(to_deg, "rotation to_deg")?.to_radians(),
        })
    }

    /// A screw in degrees and length units.
    pub fn screw_deg(
        axis: DVec3,
        pivot: DVec3,
        from_deg: f64,
        to_deg: f64,
        advance: f64,
    ) -> Result<Self> {
        let Motion::Rotation {
            axis,
            pivot,
            from,
            to,
        } = Self::rotation_deg(axis, pivot, from_deg, to_deg)?
        else {
            unreachable!("rotation_deg returns a rotation")
        };
        Ok(Motion::Screw {
            axis,
            pivot,
            from,
            to,
            advance: finite(advance, "screw advance")?,
        })
    }

    /// A straight or polyline translation through the given displacements (at least two).
    pub fn translation(path: Vec<DVec3>) -> Result<Self> {
        if path.len() < 2 {
            return Err(Error::Invalid(
                "a translation path needs at least two points".into(),
            ));
        }
        if path.iter().any(|p| !p.is_finite()) {
            return Err(Error::Invalid(
                "a translation path point is not finite".into(),
            ));
        }
        Ok(Motion::Translation { path })
    }

    /// Keyframed poses (at least two), checked to be rigid.
    pub fn keyframes(poses: Vec<DAffine3>) -> Result<Self> {
        if poses.len() < 2 {
            return Err(Error::Invalid("keyframes need at least two poses".into()));
        }
        for (i, p) in poses.iter().enumerate() {
            let m = p.matrix3;
            let err = (m.transpose() * m - glam::DMat3::IDENTITY)
                .to_cols_array()
                .iter()
                .fold(0.0f64, |a, &v| a.max(v.abs()));
            if err.is_nan() || err >= 1e-6 || m.determinant() <= 0.0 || !p.translation.is_finite() {
                return Err(Error::Invalid(format!(
                    "keyframe {i} is not a rigid motion (rotation + translation)"
                )));
            }
        }
        Ok(Motion::Keyframes(poses))
    }

    /// A rotation or screw as `(axis, pivot, from, to, advance)` (advance 0 for a rotation);
    /// `None` for other motions.
    pub fn turn(&self) -> Option<(DVec3, DVec3, f64, f64, f64)> {
        match *self {
            Motion::Rotation {
                axis,
                pivot,
                from,
                to,
            } => Some((axis, pivot, from, to, 0.0)),
            Motion::Screw {
                axis,
                pivot,
                from,
                to,
                advance,
            } => Some((axis, pivot, from, to, advance)),
            _ => None,
        }
    }

    /// The pose at parameter `s` (clamped to [0, 1]).
    pub fn pose(&self, s: f64) -> DAffine3 {
        let s = s.clamp(0.0, 1.0);
        if let Some((axis, pivot, from, to, advance)) = self.turn() {
            // (A rotation's advance is 0: the translation is the identity, exactly.)
            return DAffine3::from_translation(axis * (advance * s))
                * rotation_about(axis, pivot, from + s * (to - from));
        }
        match self {
            Motion::Rotation { .. } | Motion::Screw { .. } => DAffine3::IDENTITY, // returned above
            Motion::Translation { path } => DAffine3::from_translation(polyline_at(path, s)),
            Motion::Keyframes(k) => {
                let n = k.len() - 1;
                let u = s * n as f64;
                let i = (u.floor() as usize).min(n - 1);
                let f = u - i as f64;
                let (a, b) = (&k[i], &k[i + 1]);
                let qa = DQuat::from_mat3(&a.matrix3);
                let qb = DQuat::from_mat3(&b.matrix3);
                DAffine3::from_rotation_translation(
                    qa.slerp(qb, f),
                    a.translation.lerp(b.translation, f),
                )
            }
            Motion::Sequence(parts) => {
                let n = parts.len().max(1);
                let u = s * n as f64;
                let i = (u.floor() as usize).min(n - 1);
                let mut acc = parts[0].pose(1.0);
                for p in &parts[1..i.max(1)] {
                    acc = p.relative(1.0) * acc;
                }
                if i == 0 {
                    parts[0].pose(u)
                } else {
                    parts[i].relative(u - i as f64) * acc
                }
            }
        }
    }

    /// The pose at `s` relative to the start: τ(s) τ(0)⁻¹ (identity at s = 0). A later part of a
    /// sequence moves by this from where the previous part ended.
    pub fn relative(&self, s: f64) -> DAffine3 {
        self.pose(s) * self.pose(0.0).inverse()
    }

    /// An upper bound of the speed |d/ds τ(s) x| over s ∈ [0, 1], for certified stepping.
    pub fn speed_bound(&self, x: DVec3) -> f64 {
        match self {
            Motion::Rotation {
                axis,
                pivot,
                from,
                to,
            } => (to - from).abs() * distance_to_axis(x, *axis, *pivot),
            Motion::Screw {
                axis,
                pivot,
                from,
                to,
                advance,
            } => {
                let w = (to - from).abs() * distance_to_axis(x, *axis, *pivot);
                (w * w + advance * advance).sqrt()
            }
            Motion::Translation { path } => path.windows(2).map(|w| w[0].distance(w[1])).sum(),
            Motion::Keyframes(k) => {
                let n = (k.len() - 1) as f64;
                k.windows(2)
                    .map(|w| {
                        // Points move on the slerp about an axis through the origin, plus the lerp.
                        let qa = DQuat::from_mat3(&w[0].matrix3);
                        let qb = DQuat::from_mat3(&w[1].matrix3);
                        let angle = qa.angle_between(qb);
                        let y = w[0].transform_point3(x) - w[0].translation;
                        n * (angle * y.length() + w[0].translation.distance(w[1].translation))
                    })
                    .fold(0.0, f64::max)
            }
            Motion::Sequence(parts) => {
                let n = parts.len() as f64;
                let mut v: f64 = 0.0;
                for (p, y) in parts.iter().zip(sequence_starts(parts, x)) {
                    v = v.max(n * p.speed_bound(y));
                }
                v
            }
        }
    }

    /// `n ≥ 2` poses at s = i / (n − 1).
    pub fn sample(&self, n: usize) -> Vec<DAffine3> {
        let n = n.max(2);
        (0..n)
            .map(|i| self.pose(i as f64 / (n - 1) as f64))
            .collect()
    }

    /// The inverse family {τ(s)⁻¹} (for rotations, translations, screws and keyframes).
    pub fn inverse(&self) -> Result<Motion> {
        Ok(match self {
            Motion::Rotation {
                axis,
                pivot,
                from,
                to,
            } => Motion::Rotation {
                axis: *axis,
                pivot: *pivot,
                from: -from,
                to: -to,
            },
            Motion::Screw {
                axis,
                pivot,
                from,
                to,
                advance,
            } => {
                // τ⁻¹ = R(−θ) T(−a): the same screw reversed, as keyframes would lose exactness,
                // so express it as a screw about the same axis with negated angle and advance.
                Motion::Screw {
                    axis: *axis,
                    pivot: *pivot,
                    from: -from,
                    to: -to,
                    advance: -advance,
                }
            }
            Motion::Translation { path } => Motion::Translation {
                path: path.iter().map(|p| -*p).collect(),
            },
            Motion::Keyframes(k) => Motion::Keyframes(k.iter().map(|p| p.inverse()).collect()),
            Motion::Sequence(_) => {
                return Err(Error::Invalid(
                    "the inverse of a motion sequence is not a sequence; sample its poses as keyframes instead".into(),
                ));
            }
        })
    }
}

impl std::fmt::Display for Motion {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let v = |v: &DVec3| format!("[{}, {}, {}]", v.x, v.y, v.z);
        match self {
            Motion::Rotation {
                axis,
                pivot,
                from,
                to,
            } => write!(
                f,
                "rotation about {} through {} from {}° to {}°",
                v(axis),
                v(pivot),
                crate::report::tidy(from.to_degrees()),
                crate::report::tidy(to.to_degrees())
            ),
            Motion::Screw {
                axis,
                pivot,
                from,
                to,
                advance,
            } => write!(
                f,
                "screw about {} through {} from {}° to {}°, advancing {advance}",
                v(axis),
                v(pivot),
                crate::report::tidy(from.to_degrees()),
                crate::report::tidy(to.to_degrees())
            ),
            Motion::Translation { path } => {
                write!(
                    f,
                    "translation along {}",
                    path.iter().map(v).collect::<Vec<_>>().join(" → ")
                )
            }
            Motion::Keyframes(k) => write!(f, "{} keyframed poses", k.len()),
            Motion::Sequence(parts) => {
                write!(
                    f,
                    "{}",
                    parts
                        .iter()
                        .map(|p| p.to_string())
                        .collect::<Vec<_>>()
                        .join(", then ")
                )
            }
        }
    }
}

/// For each part of a sequence, the point that the part's own pose family moves: `x` for the
/// first part, and τᵢ(0)⁻¹ y for a later one, y being where the previous parts left `x` (so that
/// τᵢ(t) applied to it is the sequence's trajectory on part i).
pub fn sequence_starts(parts: &[Motion], x: DVec3) -> Vec<DVec3> {
    let mut out = Vec::with_capacity(parts.len());
    let mut y = x;
    for (i, p) in parts.iter().enumerate() {
        let pre = if i == 0 {
            y
        } else {
            p.pose(0.0).inverse().transform_point3(y)
        };
        out.push(pre);
        y = p.pose(1.0).transform_point3(pre);
    }
    out
}

/// Rotation by `angle` about the line through `pivot` along unit `axis`.
pub fn rotation_about(axis: DVec3, pivot: DVec3, angle: f64) -> DAffine3 {
    DAffine3::from_translation(pivot)
        * DAffine3::from_axis_angle(axis, angle)
        * DAffine3::from_translation(-pivot)
}

/// Distance from `x` to the line through `pivot` along unit `axis`.
pub fn distance_to_axis(x: DVec3, axis: DVec3, pivot: DVec3) -> f64 {
    let d = x - pivot;
    (d - axis * d.dot(axis)).length()
}

fn polyline_at(path: &[DVec3], s: f64) -> DVec3 {
    let total: f64 = path.windows(2).map(|w| w[0].distance(w[1])).sum();
    if total == 0.0 {
        return path[0];
    }
    let mut left = s * total;
    for w in path.windows(2) {
        let l = w[0].distance(w[1]);
        if left <= l {
            return w[0].lerp(w[1], if l > 0.0 { left / l } else { 0.0 });
        }
        left -= l;
    }
    path[path.len() - 1]
}

#[cfg(test)]
mod tests {
    use super::*;

    fn motions() -> Vec<Motion> {
        vec![
            Motion::rotation_deg(DVec3::Z, DVec3::new(6.0, 6.0, 0.0), 0.0, -21.0).unwrap(),
            Motion::screw_deg(DVec3::new(0.0, 1.0, 1.0), DVec3::X, 10.0, 50.0, 0.3).unwrap(),
            Motion::translation(vec![DVec3::ZERO, DVec3::X, DVec3::new(1.0, 2.0, 0.0)]).unwrap(),
            Motion::keyframes(vec![
                DAffine3::IDENTITY,
                DAffine3::from_rotation_translation(
                    DQuat::from_rotation_y(0.4),
                    DVec3::new(0.0, 0.0, 1.0),
                ),
                DAffine3::from_rotation_translation(
                    DQuat::from_rotation_x(-0.3),
                    DVec3::new(1.0, 0.0, 1.0),
                ),
            ])
            .unwrap(),
            Motion::Sequence(vec![
                Motion::rotation_deg(DVec3::Z, DVec3::ZERO, 0.0, 30.0).unwrap(),
                Motion::translation(vec![DVec3::ZERO, DVec3::new(0.0, 0.0, 2.0)]).unwrap(),
            ]),
        ]
    }

    #[test]
    fn speed_bounds_hold_and_poses_are_continuous() {
        let x = DVec3::new(1.0, -2.0, 0.5);
        for m in motions() {
            let v = m.speed_bound(x);
            let n = 4000;
            let mut prev = m.pose(0.0).transform_point3(x);
            for i in 1..=n {
                let y = m.pose(i as f64 / n as f64).transform_point3(x);
                let speed = y.distance(prev) * n as f64;
                assert!(
                    speed <= v * (1.0 + 1e-6) + 1e-9,
                    "{m:?}: speed {speed} > bound {v}"
                );
                prev = y;
            }
        }
    }

    #[test]
    fn inverse_undoes_every_pose() {
        for m in motions().into_iter().take(4) {
            let inv = m.inverse().unwrap();
            for s in [0.0, 0.3, 0.77, 1.0] {
                let id = inv.pose(s) * m.pose(s);
                let x = DVec3::new(0.3, 0.4, -1.2);
                let err = id.transform_point3(x).distance(x);
                // Keyframe slerp of inverses is not the inverse of the slerp between keys.
                if !matches!(m, Motion::Keyframes(_)) || s == 0.0 || s == 1.0 {
                    assert!(err < 1e-12, "{m:?} at {s}: {err}");
                }
            }
        }
        let rot = Motion::rotation_deg(DVec3::Z, DVec3::new(6.0, 6.0, 0.0), 0.0, 90.0).unwrap();
        let y = rot.pose(1.0).transform_point3(DVec3::new(7.0, 6.0, 0.0));
        assert!(
            y.distance(DVec3::new(6.0, 7.0, 0.0)) < 1e-12,
            "counter-clockwise about +z"
        );
    }
}
