//! The set unswept by a rotation, certified in polar coordinates about its axis: exact in angle,
//! conservative only across bands of radius and slabs along the axis.
//!
//! **Why polar.** In a frame whose w axis is the rotation's axis (through its pivot), a point
//! with polar coordinates (ρ, θ, w) is moved by the rotation by φ to (ρ, θ + φ, w). So x lies in
//! the unswept set U = {x : R(φ) x ∈ E for every φ ∈ [φ_lo, φ_hi]} iff the ring of radius ρ at
//! height w is inside E over the angles [θ + φ_lo, θ + φ_hi]. The angular direction is a plain
//! shift: the faces of U that come from the start and end poses' faces of E across the turning
//! direction (the long sides of a part swung about one end) cost nothing, whatever their slant.
//!
//! **Screws and turns about one line.** Where every pose is such a turn by φ plus a shift α
//! along the axis, after a fixed map `rest` ([`PolarTurn`]: a screw, α = s · advance; a sequence
//! or keyframes whose parts all turn about one line), a point x is taken at its rest coordinates
//! rest(x), and every pose puts a point of the slab (w0, w1) into the *widened* slab
//! (w0 + α_lo, w1 + α_hi) (α_lo ≤ 0 ≤ α_hi): the certificate below takes the triangles crossing
//! that instead, and its sectors, side tests (the rest slab lies in the widened one) and outside
//! arcs (the angles run continuously over [φ_lo, φ_hi], so an arc meeting a free outside interval
//! is there at some pose, in the widened slab) stay sound. Without the widening points are
//! certified that leave E (the tests' wrong variant). A screw, whose shift moves with its
//! angle, is cut into at most [`SCREW_PIECES`] sub-turns each advancing a whole number of
//! slabs; the first one's region is computed (widened by its own advance only) and the screw's
//! sectors are the intersection of its sectors turned back and shifted by each sub-turn's start
//! (`screw_region`), much tighter than one slab widened by the whole advance. Its outside arcs
//! are the union, over the sub-turns, of the first one's outside arcs turned back and shifted
//! the same way (a point that leaves E in any sub-turn is outside U). A sequence or keyframes
//! with shifts is cut into at most [`PART_GROUPS`] pieces (its parts, those whose shifts span
//! many slabs cut further); each piece's region is computed on the lattice shifted by its first
//! shift with its slabs widened by its own shifts, and the motion's sectors are the intersection
//! of the pieces', its outside arcs their union (`parts_region`).
//!
//! **Certificate.** The (ρ, w) half-plane is cut into closed bands [ρ0, ρ1] and open slabs
//! (w0, w1). For one band × slab B, every triangle that crosses the open slab is clipped to the
//! closed slab and projected onto the (u, v) plane (a convex polygon P); the angles of P ∩ the
//! annulus [ρ0 − ε, ρ1 + ε] form one interval (P not containing the axis spans less than π, its
//! extreme angles over the annulus are at vertices of P in the annulus or crossings of its
//! edges with the two circles, since the angle is monotone along a segment and along an arc), or
//! every angle (P within ε of the axis). Padded by ε / ρ0, these *blocked* intervals cover the
//! angles of every point of ∂E in B. Between them lie *free* intervals [a, b]: the sector
//! S = [ρ0, ρ1] × [a, b] × (w0, w1) is connected and holds no point of ∂E, so it lies wholly
//! inside E or wholly outside; its side is that of any one point of it (a point-in-mesh test), or
//! that of a free sector of the previous band of the same slab that it shares points with (their
//! union is connected and free of ∂E). A free inside sector of angular length L certifies every
//! x of B with θ + φ_lo ≥ a and θ + φ_hi ≤ b: its moved ring stays in S. That is a sector of
//! angle L − (φ_hi − φ_lo) (the whole ring when no triangle blocks B and it is inside), of volume
//! ½ (ρ1² − ρ0²)(w1 − w0)(L − Θ). Only free intervals longer than Θ can certify, so only those
//! are tested for their side.
//!
//! Slabs are independent (one thread each). A slab's triangles come from a bin of slabs (each
//! triangle in the bins its w range meets); each is clipped to the slab once, and its angular
//! range computed for every band between its polygon's least and greatest radius (the angles
//! compared by cross products, two arctangents per band). Then the bands are walked outwards,
//! so that free sectors inherit their side.
//!
//! The result is a set of sectors proved to lie in U ([`PolarUnsweep::contains`] says whether
//! a point lies in one); its volume is a lower bound of U's, converging to it as the bands and
//! slabs thin (the loss is about the area of ∂U times half the band or slab width, weighted by
//! the radial and axial components of its normal).
//!
//! **Outside.** A free interval [a, b] that lies outside E proves every point of the band × slab
//! whose arc meets it outside U: the rest angles [a − Θ, b] (shifted by φ_lo), counted once per
//! band × slab as the measure of their union ([`PolarRegion::outside`]); every point off the
//! lattice is outside E at every pose. So the volume of any set M outside U is at least
//! vol(M) − (the lattice's volume − the outside volume) ([`PolarRegion::outside_of`]). Every
//! free interval's side is therefore found (inherited, else one point test).
//!
//! **Grouped regions.** [`PolarRegion::grouped`] merges g × g bands × slabs into one, whose
//! sectors are the angles every member's sectors hold (sorted interval lists intersected): each
//! point of them lies in a member's sector, so [`PolarUnsweep::box_inside`] against the groups
//! proves what it would against the members, with g² fewer lookups.
//!
//! **Speed.** Each clipped polygon is prepared once for all its bands (its edges skip the circles
//! out of their reach, `Prepared`); the two angles per band are the angle of its vertices'
//! mean plus the turn to the extreme direction lo, and lo's plus the turn to hi, the turns by
//! `near_atan2` (`fast_atan2`'s polynomial at once where a turn is below π/8, as for polygons
//! of small angular extent, without its octant reduction; `fast_atan2` elsewhere), each
//! arctangent within a quarter of `ATAN_ERR` = 1e-9, and twice `ATAN_ERR` is added to the
//! padding; the blocked intervals are sorted by band by counting, then within each band, in
//! lists each thread reuses from slab to slab; sectors stay in per-slab lists (no copy into
//! one). Grouped regions are
//! built a row of groups (g slabs) per task, straight into the row's list, each thread reusing
//! its scratch lists (no list per group, no serial copy): on the oblique bracket the three
//! groupings of `prune::certify` take 0.13–0.17 s instead of 0.26–0.32 s (`FEASIBLE_POLAR_DEBUG=1
//! cargo bench --bench unsweep -- oblique`, alternating runs on a loaded machine), with the same
//! sectors. A crossing's parameter is kept when t·|d|² lies in [0, |d|²] (one product by the
//! stored 1/|d|² for the kept ones, no division per root), and each band's angular padding is
//! computed once per region. The first took the bracket's inner time from 2.26 to 2.21 s (best
//! of 4 alternating runs, quiet machine, `-- oblique vinf=… repeat=4`); with it inner is 2.90×
//! center (best of 6; README, issue 27's table). The turns by `near_atan2` and the reused slab
//! lists (no new, zeroed lists per slab) took the bracket's best inner time from 2.97–3.13 s
//! to 2.56–2.65 s and the rocker's from 2.58 to 2.22 s in one set (best of 6 and of 4
//! alternating runs against the code before, under load), and the bracket's from 2.18–2.20 s
//! to 2.08–2.11 s on a quiet machine (2.72× center; the same sectors; README, issue 27's
//! table).

use std::f64::consts::{PI, TAU};

use glam::{DAffine3, DMat3, DVec2, DVec3};
use rayon::prelude::*;

use crate::geom::Solid;
use crate::geom::motion::Motion;
use crate::geom::planar_motion::{Frame, Move, PlanarMotion};
use crate::geom::pmc::MeshSolid;

/// The most sub-turns a screw's region is cut into ([`PolarUnsweep::region`]): each is
/// certified with its slabs widened by its own advance (a whole number of slabs), and the
/// screw's sectors are the intersection of theirs, turned and shifted into place.
pub const SCREW_PIECES: usize = 8;

/// A triangle in the rotation's frame, relative to the pivot, with its largest radius and w range.
#[derive(Clone, Copy, Debug)]
struct PolarTri {
    p: [DVec3; 3],
    rho_hi: f64,
    w_lo: f64,
    w_hi: f64,
}

/// One certified sector: every point with radius in band `band`'s [ρ0, ρ1], w in slab
/// `slab`'s open (w0, w1) and angle (its own, at rest, in the frame) in [t0, t0 + len] is in U
/// (`len` = 2π: the whole ring). [`PolarRegion::extent`] gives the band's and slab's ends.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Sector {
    /// First angle (radians, any turn).
    pub t0: f64,
    /// Angular length (≤ 2π).
    pub len: f64,
    /// The band's index.
    pub band: u32,
    /// The slab's index.
    pub slab: u32,
}

/// The certified sectors of a rotation and what they cost.
#[derive(Clone, Debug, Default)]
pub struct PolarRegion {
    /// The sectors proved inside U, slab by slab (band by band within a slab): `chunks[k]` are
    /// slab k's (kept apart: no copy into one list).
    pub chunks: Vec<Vec<Sector>>,
    /// Their total volume.
    pub volume: f64,
    /// The volume of the points of the lattice proved *outside* U: those whose arc meets a free
    /// outside sector (an interval [a, b] outside E rules out every rest angle θ with
    /// [θ + φ_lo, θ + φ_hi] meeting it, an arc of angle b − a + Θ), counted once per band × slab
    /// (the union of these arcs). Every point of the world outside the lattice (radius past the
    /// last band, w outside the slabs) is outside E at every pose, hence outside U too.
    pub outside: f64,
    /// The sectors of rest angles proved outside U (their union has volume `outside`), slab by
    /// slab and band by band, kept only where asked for (tests, and a screw's sub-turn 0, whose
    /// arcs the screw's outside is made of).
    pub outside_sectors: Vec<Sector>,
    /// Bands × slabs examined.
    pub band_slabs: u64,
    /// Triangle clips (triangles examined against a band × slab).
    pub clips: u64,
    /// Angular ranges computed: a clipped triangle against one band (its radial span's).
    pub band_clips: u64,
    /// Point-in-mesh tests for the side of a free sector.
    pub side_tests: u64,
    /// Bands, slabs, their widths and the lowest w: the lattice of bands × slabs.
    pub bands: usize,
    /// Slabs.
    pub slabs: usize,
    /// Band width.
    pub d_rho: f64,
    /// Slab width.
    pub d_w: f64,
    /// w at the bottom of slab 0.
    pub w_min: f64,
    /// The sectors of band b of slab k are `chunks[k][starts[k][b]..starts[k][b + 1]]`.
    pub starts: Vec<Vec<u32>>,
    /// The outer radius of the last band.
    pub rho_end: f64,
    /// w at the top of the last slab.
    pub w_end: f64,
}

impl PolarRegion {
    /// The band's radii and the slab's ends of sector `s`: (ρ0, ρ1, w0, w1).
    pub fn extent(&self, s: &Sector) -> (f64, f64, f64, f64) {
        let (i, k) = (s.band as usize, s.slab as usize);
        let rho = |i: usize| {
            if i == self.bands {
                self.rho_end
            } else {
                i as f64 * self.d_rho
            }
        };
        let w = |k: usize| {
            if k == self.slabs {
                self.w_end
            } else {
                self.w_min + k as f64 * self.d_w
            }
        };
        (rho(i), rho(i + 1), w(k), w(k + 1))
    }

    /// The sectors of band `b` of slab `k`.
    pub fn at(&self, b: usize, k: usize) -> &[Sector] {
        let st = &self.starts[k];
        &self.chunks[k][st[b] as usize..st[b + 1] as usize]
    }

    /// Every sector, slab by slab.
    pub fn sectors(&self) -> impl Iterator<Item = &Sector> {
        self.chunks.iter().flatten()
    }

    /// The number of sectors.
    pub fn sector_count(&self) -> usize {
        self.chunks.iter().map(Vec::len).sum()
    }

    /// The volume of sector `s`.
    pub fn volume_of(&self, s: &Sector) -> f64 {
        let (r0, r1, w0, w1) = self.extent(s);
        0.5 * (r1 * r1 - r0 * r0) * (w1 - w0) * s.len
    }

    /// The region of `g` × `g` of this region's bands × slabs each (the last ones fewer): a
    /// group's sectors are the angles every one of its members' sectors holds (the intersection
    /// of their unions), so every point of them lies in a sector of this region. Fewer lookups
    /// for [`PolarUnsweep::box_inside`], at the price of the group's extent. Volumes and counts
    /// are not carried over (`volume` is that of the grouped sectors).
    pub fn grouped(&self, g: usize) -> PolarRegion {
        self.group_by(g, false)
    }

    /// The region of `g` × `g` of this region's bands × slabs each whose sectors are the angles
    /// *some* member's sectors hold (the union of theirs, each widened by [`SPREAD_PAD`] against
    /// the rounding of its turn into [0, 2π)): every point of this region's sectors has its
    /// angle in a sector of the group holding its band and slab. Not a certificate (a point of
    /// it need not lie in U): the region that [`PolarUnsweep::may_meet`] rules boxes out by.
    pub fn spread(&self, g: usize) -> PolarRegion {
        self.group_by(g, true)
    }

    /// The region of `g` × `g` of this region's bands × slabs each, a group's sectors being
    /// the angles every member's sectors hold ([`common_into`]) or, where `union`, those some
    /// member's do ([`union_into`]).
    fn group_by(&self, g: usize, union: bool) -> PolarRegion {
        let g = g.max(1);
        let (nb, ns) = (self.bands.div_ceil(g), self.slabs.div_ceil(g));
        // Row by row (a group of slabs, in parallel): its groups band by band into the row's
        // chunk, with one thread's scratch lists reused from group to group.
        let rows: Vec<(Vec<Sector>, Vec<u32>)> = (0..ns)
            .into_par_iter()
            .map_init(Scratch::default, |scratch, sg| {
                let mut chunk = Vec::new();
                let mut st = Vec::with_capacity(nb + 1);
                for bg in 0..nb {
                    st.push(chunk.len() as u32);
                    let members = (sg * g..((sg + 1) * g).min(self.slabs)).flat_map(|k| {
                        (bg * g..((bg + 1) * g).min(self.bands)).map(move |b| (self.at(b, k), 0.0))
                    });
                    let (band, slab) = (bg as u32, sg as u32);
                    if union {
                        union_into(members, band, slab, scratch, &mut chunk);
                    } else {
                        common_into(members, band, slab, scratch, &mut chunk);
                    }
                }
                st.push(chunk.len() as u32);
                (chunk, st)
            })
            .collect();
        let mut r = PolarRegion {
            bands: nb,
            slabs: ns,
            d_rho: self.d_rho * g as f64,
            d_w: self.d_w * g as f64,
            w_min: self.w_min,
            rho_end: self.rho_end,
            w_end: self.w_end,
            ..PolarRegion::default()
        };
        (r.chunks, r.starts) = rows.into_iter().unzip();
        r.volume = r.sectors().map(|s| r.volume_of(s)).sum();
        r
    }

    /// The volume of the lattice: the cylinder of radius `rho_end` between `w_min` and `w_end`.
    pub fn lattice_volume(&self) -> f64 {
        PI * self.rho_end * self.rho_end * (self.w_end - self.w_min)
    }

    /// A lower bound of the volume of the points of a set of volume `total` proved outside U:
    /// every point of it but those of the lattice not proved outside (vol(M ∖ N) ≥ vol(M) −
    /// vol(N), with N the lattice less [`PolarRegion::outside`]'s points).
    pub fn outside_of(&self, total: f64) -> f64 {
        (total - (self.lattice_volume() - self.outside)).max(0.0)
    }
}

/// The most groups of consecutive parts a motion of several turns with shifts is certified by
/// ([`PolarUnsweep::region`]): each group's region is computed with its slabs widened by its own
/// shifts only, and the motion's sectors are the intersection of theirs.
pub const PART_GROUPS: usize = 8;

/// One part of a [`PolarTurn`] (a rotation's or screw's whole range, a sequence's rotation or
/// screw, a keyframe segment): over the motion's parameters `s`, its poses are T(φ, α) ∘ rest
/// with φ and α linear in the parameter, from (`phi0`, `alpha0`) to (`phi0` + `delta`,
/// `alpha0` + `advance`) (a rotation's or screw's angle and advance are; a keyframe segment's
/// slerp turns about a fixed axis at a constant rate and its lerp shifts at one).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TurnPart {
    /// The motion's parameter range.
    pub s: (f64, f64),
    /// The angle at the part's first pose.
    pub phi0: f64,
    /// The angle turned over the part (signed).
    pub delta: f64,
    /// The shift at the part's first pose.
    pub alpha0: f64,
    /// The shift over the part (signed).
    pub advance: f64,
}

impl TurnPart {
    /// As a [`Piece`]: its angles' and shifts' ranges.
    fn piece(&self) -> Piece {
        let (p1, a1) = (self.phi0 + self.delta, self.alpha0 + self.advance);
        Piece {
            alpha0: self.alpha0,
            phi: (self.phi0.min(p1), self.phi0.max(p1)),
            shift: (self.alpha0.min(a1), self.alpha0.max(a1)),
        }
    }
}

/// A run of a [`PolarTurn`]'s poses: angles running continuously over `phi`, shifts within
/// `shift`, starting at the shift `alpha0` (in `shift`).
#[derive(Clone, Copy, Debug, PartialEq)]
struct Piece {
    alpha0: f64,
    phi: (f64, f64),
    shift: (f64, f64),
}

impl Piece {
    /// The run of `self` then `next` (chained: `next` starts where `self` ends).
    fn then(self, next: Piece) -> Piece {
        Piece {
            alpha0: self.alpha0,
            phi: (self.phi.0.min(next.phi.0), self.phi.1.max(next.phi.1)),
            shift: (
                self.shift.0.min(next.shift.0),
                self.shift.1.max(next.shift.1),
            ),
        }
    }
}

/// The turn by φ (in (−π, π]) about the frame's w line through `pivot`, and the shift α along
/// it, that the rigid map `m` is: where its rotation entries are within 1e-12 of such a turn's
/// and it moves the pivot across the line by at most `fine`.
fn turn_of(frame: &Frame, pivot: DVec3, m: DAffine3, fine: f64) -> Option<(f64, f64)> {
    let f = frame.rot * m.matrix3 * frame.rot.transpose();
    let raw = f.x_axis.y.atan2(f.x_axis.x);
    let (c, s) = (raw.cos(), raw.sin());
    let ideal = DMat3::from_cols(
        DVec3::new(c, s, 0.0),
        DVec3::new(-s, c, 0.0),
        DVec3::new(0.0, 0.0, 1.0),
    );
    let off = (f - ideal)
        .to_cols_array()
        .iter()
        .fold(0.0f64, |a, v| a.max(v.abs()));
    let w = frame.w();
    let d = m.transform_point3(pivot) - pivot;
    let alpha = d.dot(w);
    (off <= 1e-12 && (d - w * alpha).length() <= fine).then_some((raw, alpha))
}

/// A motion every pose of which is a turn about one fixed line, plus a shift along it, after a
/// fixed rigid map: τ(s) = T(φ(s), α(s)) ∘ `rest`, with φ(s) running continuously over exactly
/// [φ_lo, φ_lo + Θ] (Θ < 2π) and α(s) within `shift` ∋ 0 (T(0, 0) at s = 0 after `rest`, or
/// `rest` = τ(0)). What the polar unsweep certifies.
#[derive(Clone, Debug, PartialEq)]
pub struct PolarTurn {
    /// The frame whose w axis is the line's direction.
    pub frame: Frame,
    /// A point of the line (world).
    pub pivot: DVec3,
    /// The fixed map before the turns.
    pub rest: DAffine3,
    /// The least angle turned.
    pub phi_lo: f64,
    /// The angle swept, in [0, 2π).
    pub theta: f64,
    /// The least and greatest shift along the line (w).
    pub shift: (f64, f64),
    /// Its parts in order, chained (each starts where the previous one ended): one for a
    /// rotation or a screw; their ranges' unions are `phi_lo` + [0, `theta`] and `shift`.
    pub parts: Vec<TurnPart>,
}

impl PolarTurn {
    /// The turn of `motion`, or `None` where it is not one (or sweeps a full turn or more):
    /// - a rotation: `rest` the identity, φ over [from, to], no shift;
    /// - a screw: the same, α over [0, advance] (α(s) = s · advance);
    /// - a sequence or keyframes whose planar parts ([`PlanarMotion`]) all turn about one line
    ///   (one frame, pivots within `tol` / 1000 of each other, no drift past that) or stand
    ///   still: `rest` = τ(0), and each part's start pose, relative to it, a turn about the
    ///   line (rotation entries within 1e-12, across-axis offset within `tol` / 1000); the
    ///   parts' angles and shifts chained (each part starting where the previous ended, within
    ///   1e-9 rad and `tol`), their union the range.
    pub fn of(motion: &Motion, tol: f64) -> Option<PolarTurn> {
        if let Some((axis, pivot, from, to, advance)) = motion.turn() {
            let theta = (to - from).abs();
            if !(theta < TAU && advance.is_finite()) {
                return None;
            }
            return Some(PolarTurn {
                frame: Frame::about(axis),
                pivot,
                rest: DAffine3::IDENTITY,
                phi_lo: from.min(to),
                theta,
                shift: (advance.min(0.0), advance.max(0.0)),
                parts: vec![TurnPart {
                    s: (0.0, 1.0),
                    phi0: from,
                    delta: to - from,
                    alpha0: 0.0,
                    advance,
                }],
            });
        }
        if !matches!(motion, Motion::Sequence(_) | Motion::Keyframes(_)) {
            return None;
        }
        let pm = PlanarMotion::new(motion, tol)?;
        let [frame] = *pm.frames() else {
            return None;
        };
        let fine = 1e-3 * tol;
        let mut axis_uv: Option<DVec2> = None;
        for p in pm.parts() {
            match p.moves {
                Move::Turn { pivot, .. } => {
                    if p.drift > fine || axis_uv.is_some_and(|a| a.distance(pivot) > fine) {
                        return None;
                    }
                    axis_uv.get_or_insert(pivot);
                }
                Move::Slide { d } if d.length() <= fine => {}
                Move::Slide { .. } => return None,
            }
        }
        let uv = axis_uv?;
        let pivot = frame.rot.transpose() * DVec3::new(uv.x, uv.y, 0.0);
        let rest = pm.parts().first()?.start;
        let rest_inv = rest.inverse();
        let (mut lo, mut hi, mut a_lo, mut a_hi) = (0.0f64, 0.0f64, 0.0f64, 0.0f64);
        let (mut end_phi, mut end_alpha) = (0.0, 0.0);
        let mut parts = Vec::with_capacity(pm.parts().len());
        for p in pm.parts() {
            // The start pose relative to `rest`: a turn by φ about the line and a shift α.
            let (raw, alpha) = turn_of(&frame, pivot, p.start * rest_inv, fine)?;
            // The angle's turn nearest to where the previous part ended.
            let phi = raw + TAU * ((end_phi - raw) / TAU).round();
            if (phi - end_phi).abs() > 1e-9 || (alpha - end_alpha).abs() > tol {
                return None;
            }
            let (delta, advance) = match p.moves {
                Move::Turn { delta, advance, .. } => (delta, advance),
                Move::Slide { .. } => (0.0, 0.0),
            };
            (end_phi, end_alpha) = (phi + delta, alpha + advance);
            parts.push(TurnPart {
                s: (p.s0, p.s1),
                phi0: phi,
                delta,
                alpha0: alpha,
                advance,
            });
            lo = lo.min(phi.min(end_phi));
            hi = hi.max(phi.max(end_phi));
            a_lo = a_lo.min(alpha.min(end_alpha));
            a_hi = a_hi.max(alpha.max(end_alpha));
        }
        let theta = hi - lo;
        if !(theta < TAU && a_lo.is_finite() && a_hi.is_finite()) {
            return None;
        }
        Some(PolarTurn {
            frame,
            pivot,
            rest,
            phi_lo: lo,
            theta,
            shift: (a_lo, a_hi),
            parts,
        })
    }
}

/// The polar unsweep of one rotation against one envelope.
#[derive(Clone)]
pub struct PolarUnsweep<'a> {
    envelope: &'a MeshSolid,
    frame: Frame,
    pivot: DVec3,
    /// The fixed map before the turns: a point x has rest coordinates `rest(x)`.
    rest: DAffine3,
    /// Its inverse.
    rest_inv: DAffine3,
    /// The frame's rows composed with `rest`'s rotation: a world direction in the frame.
    rest_rot: DMat3,
    /// Lowest angle of the turn (the rotation turns by every angle in [phi_lo, phi_lo + theta]).
    phi_lo: f64,
    /// Angle turned, in [0, 2π).
    theta: f64,
    /// The shifts along the axis, [lo, hi] ∋ 0 (a screw's advance): each slab's triangles are
    /// those of the slab widened by them.
    shift: (f64, f64),
    tris: Vec<PolarTri>,
    rho_max: f64,
    w_min: f64,
    w_max: f64,
    eps: f64,
    start_inv: DAffine3,
    /// Whether [`PolarRegion::outside_sectors`] are kept (tests; a screw's sub-turn 0).
    record_outside: bool,
    /// Whether slabs are widened by the shifts (false only in the tests' wrong variant).
    widen: bool,
    /// A screw's (start angle, signed angle turned, signed advance), where the shift moves with
    /// the angle: its region is the intersection of its sub-turns' ([`SCREW_PIECES`]).
    screw: Option<(f64, f64, f64)>,
    /// The motion's parts ([`PolarTurn::parts`]): with shifts and more than one, its region is
    /// the intersection of its pieces' ([`PART_GROUPS`]).
    parts: Vec<TurnPart>,
    /// The motion (its poses where parts are cut).
    motion: Motion,
}

/// A free interval of one band × slab: [a, b] (b − a ≤ 2π; `full`: the whole ring) and its side
/// where known.
#[derive(Clone, Copy, Debug)]
struct Free {
    a: f64,
    b: f64,
    full: bool,
    inside: Option<bool>,
}

/// The ball about a box, in a [`PolarUnsweep`]'s frame ([`PolarUnsweep::ball`]).
struct Ball {
    /// The box's centre in the frame.
    l: DVec3,
    /// The ball's radius: the box's half-diagonal, widened by ε.
    r: f64,
    /// The box's half-extent along w (not widened).
    hw: f64,
    /// The centre's distance from the axis.
    rho_c: f64,
}

impl Ball {
    /// Where the axis lies outside the ball, the angles it spans seen from the axis as (start,
    /// length), padded by 1e-9 and `atan_errs` times [`ATAN_ERR`] each side (computed only
    /// here: the callers' early exits skip it).
    fn arc(&self, atan_errs: f64) -> Option<(f64, f64)> {
        (self.rho_c > self.r).then(|| {
            let a = (self.r / self.rho_c).asin() + 1e-9 + atan_errs * ATAN_ERR;
            (fast_atan2(self.l.y, self.l.x) - a, 2.0 * a)
        })
    }
}

impl<'a> PolarUnsweep<'a> {
    /// The unsweep of `motion` for `envelope`, where `motion` is a turn about one fixed line by
    /// less than a full turn ([`PolarTurn::of`]; `None` otherwise); `eps`: the width by which
    /// bands are widened when looking for triangles (a bound on rounding, e.g. 1e-9 of the
    /// envelope's size).
    pub fn new(envelope: &'a MeshSolid, motion: &Motion, eps: f64) -> Option<Self> {
        let turn = PolarTurn::of(motion, eps)?;
        let (frame, pivot) = (turn.frame, turn.pivot);
        let tris: Vec<PolarTri> = envelope
            .bvh()
            .tris
            .iter()
            .map(|t| {
                let p = t.map(|q| frame.apply(q - pivot));
                let uv = p.map(|q| q.truncate());
                PolarTri {
                    p,
                    rho_hi: uv.iter().map(|q| q.length()).fold(0.0, f64::max),
                    w_lo: p[0].z.min(p[1].z).min(p[2].z),
                    w_hi: p[0].z.max(p[1].z).max(p[2].z),
                }
            })
            .collect();
        let rho_max = tris.iter().map(|t| t.rho_hi).fold(0.0, f64::max);
        let w_min = tris.iter().map(|t| t.w_lo).fold(f64::INFINITY, f64::min);
        let w_max = tris
            .iter()
            .map(|t| t.w_hi)
            .fold(f64::NEG_INFINITY, f64::max);
        if tris.is_empty() || rho_max.is_nan() || rho_max <= 0.0 {
            return None;
        }
        Some(Self {
            envelope,
            frame,
            pivot,
            rest: turn.rest,
            rest_inv: turn.rest.inverse(),
            rest_rot: frame.rot * turn.rest.matrix3,
            phi_lo: turn.phi_lo,
            theta: turn.theta,
            shift: turn.shift,
            tris,
            rho_max,
            w_min,
            w_max,
            eps,
            start_inv: motion.pose(0.0).inverse(),
            record_outside: false,
            widen: true,
            screw: match *motion {
                Motion::Screw {
                    from, to, advance, ..
                } if advance != 0.0 => Some((from, to - from, advance)),
                _ => None,
            },
            parts: turn.parts,
            motion: motion.clone(),
        })
    }

    /// The frame coordinates (relative to the pivot) of the world point `x` at rest (moved by
    /// the fixed map before the turns).
    fn local(&self, x: DVec3) -> DVec3 {
        self.frame.apply(self.rest.transform_point3(x) - self.pivot)
    }

    /// The point of E's space of polar coordinates (ρ, θ, w) in the frame.
    fn world(&self, rho: f64, t: f64, w: f64) -> DVec3 {
        let l = DVec3::new(rho * t.cos(), rho * t.sin(), w);
        self.pivot + self.frame.rot.transpose() * l
    }

    /// The world point whose rest coordinates are (ρ, θ, w): where a sector's points are.
    pub fn rest_point(&self, rho: f64, t: f64, w: f64) -> DVec3 {
        self.rest_inv.transform_point3(self.world(rho, t, w))
    }

    /// A world box containing the sectors of any region: the envelope's box turned back from
    /// the start pose (every point of U starts inside E).
    pub fn bounds(&self) -> (DVec3, DVec3) {
        let b = self.envelope.bounds();
        let mut lo = DVec3::splat(f64::INFINITY);
        let mut hi = DVec3::splat(f64::NEG_INFINITY);
        for k in 0..8 {
            let c = DVec3::new(
                if k & 1 == 0 { b.min.x } else { b.max.x },
                if k & 2 == 0 { b.min.y } else { b.max.y },
                if k & 4 == 0 { b.min.z } else { b.max.z },
            );
            let p = self.start_inv.transform_point3(c);
            lo = lo.min(p);
            hi = hi.max(p);
        }
        (lo - self.eps, hi + self.eps)
    }

    /// The certified sectors with bands of width at most `d_rho` and slabs of width at most
    /// `d_w`, over the envelope's range of radius and w.
    pub fn region(&self, d_rho: f64, d_w: f64) -> PolarRegion {
        if let Some((from, turn, advance)) = self.screw {
            // Slabs per sub-turn's advance, so that at most SCREW_PIECES sub-turns cover it.
            let m = (advance.abs() / (SCREW_PIECES as f64 * d_w))
                .ceil()
                .max(1.0) as usize;
            let k = (advance.abs() / (m as f64 * d_w)).ceil() as usize;
            if k >= 2 {
                return self.screw_region(d_rho, (from, turn, advance), k, m);
            }
        }
        let ns = ((self.w_max - self.w_min) / d_w).ceil().max(1.0) as usize;
        let d_w = (self.w_max - self.w_min) / ns as f64;
        if self.parts.len() > 1 && self.shift != (0.0, 0.0) {
            return self.parts_region(d_rho, d_w, ns);
        }
        self.region_on(d_rho, d_w, ns, self.w_max)
    }

    /// A motion of several parts with shifts as the intersection of its pieces' unswept sets
    /// ([`PolarUnsweep::pieces`]): piece g's poses are T(φ, α) ∘ rest with φ running
    /// continuously over its angles and α within its shifts, starting at α_g. So with
    /// y = T(0, α_g) rest(x), whose polar coordinates are x's at rest shifted by α_g along the
    /// axis, x stays inside over the piece iff T(φ, α − α_g) y does, a turn with shifts
    /// α − α_g ∋ 0: piece g's region is computed on the rest lattice shifted by α_g (its slab q
    /// holds exactly the y of the points of rest slab q, up to rounding, padded by ε), with its
    /// slabs widened by its own shifts, and its sectors and outside arcs apply to rest slab q as
    /// they are. U is the intersection of the pieces' unswept sets (sectors: the angles every
    /// piece's hold); a point outside any piece's is outside U (outside arcs: their union).
    /// Each piece's widening spans its own shifts, not the whole motion's.
    fn parts_region(&self, d_rho: f64, d_w: f64, ns: usize) -> PolarRegion {
        let pieces = self.pieces(d_w);
        let g = pieces.len();
        let subs: Vec<PolarRegion> = pieces
            .iter()
            .map(|pc| {
                let a0 = pc.alpha0;
                let mut sub = self.clone();
                sub.parts = Vec::new();
                sub.record_outside = true;
                sub.phi_lo = pc.phi.0;
                sub.theta = pc.phi.1 - pc.phi.0;
                sub.shift = (pc.shift.0 - a0 - self.eps, pc.shift.1 - a0 + self.eps);
                sub.w_min = self.w_min + a0;
                sub.w_max = self.w_max + a0;
                sub.region_on(d_rho, d_w, ns, sub.w_max)
            })
            .collect();
        let members: Vec<(usize, isize, f64)> = (0..g).map(|i| (i, 0, 0.0)).collect();
        self.combine(subs, &members, None, d_w, ns, self.w_max)
    }

    /// The motion's parts as at most [`PART_GROUPS`] pieces: runs of consecutive whole parts
    /// where there are more parts than that; otherwise every part, those whose shifts span
    /// most slabs (more than two per piece) cut further at equal steps of their parameter (their
    /// angle and shift are linear in it, [`TurnPart`]). A cut's angle and shift are read from the
    /// motion's pose there and must agree with the part's line and with the linear values
    /// (within 1e-9 rad and ε), else the part stays whole.
    fn pieces(&self, d_w: f64) -> Vec<Piece> {
        let n = self.parts.len();
        if n >= PART_GROUPS {
            return (0..PART_GROUPS)
                .filter_map(|g| {
                    let run = &self.parts[g * n / PART_GROUPS..(g + 1) * n / PART_GROUPS];
                    run.iter().map(TurnPart::piece).reduce(Piece::then)
                })
                .collect();
        }
        let span = |i: usize, c: usize| self.parts[i].advance.abs() / c as f64;
        let mut cuts = vec![1usize; n];
        for _ in n..PART_GROUPS {
            let Some(i) = (0..n).max_by(|&a, &b| span(a, cuts[a]).total_cmp(&span(b, cuts[b])))
            else {
                break;
            };
            if span(i, cuts[i]) <= 2.0 * d_w {
                break;
            }
            cuts[i] += 1;
        }
        let mut out = Vec::with_capacity(PART_GROUPS);
        for (p, &c) in self.parts.iter().zip(&cuts) {
            match self.cut(p, c) {
                Some(ps) => out.extend(ps),
                None => out.push(p.piece()),
            }
        }
        out
    }

    /// Part `p` cut into `c` pieces at equal steps of its parameter, or `None` where a cut's
    /// pose is not the turn the part's linear angle and shift give there.
    fn cut(&self, p: &TurnPart, c: usize) -> Option<Vec<Piece>> {
        let fine = 1e-3 * self.eps;
        let ends: Vec<(f64, f64)> = (0..=c)
            .map(|j| {
                let f = j as f64 / c as f64;
                let (phi, alpha) = (p.phi0 + f * p.delta, p.alpha0 + f * p.advance);
                if j == 0 || j == c {
                    return Some((phi, alpha));
                }
                let pose = self.motion.pose(p.s.0 + f * (p.s.1 - p.s.0)) * self.rest_inv;
                let (raw, a) = turn_of(&self.frame, self.pivot, pose, fine)?;
                let t = raw + TAU * ((phi - raw) / TAU).round();
                ((t - phi).abs() <= 1e-9 && (a - alpha).abs() <= self.eps).then_some((t, a))
            })
            .collect::<Option<_>>()?;
        Some(
            ends.windows(2)
                .map(|e| Piece {
                    alpha0: e[0].1,
                    phi: (e[0].0.min(e[1].0), e[0].0.max(e[1].0)),
                    shift: (e[0].1.min(e[1].1), e[0].1.max(e[1].1)),
                })
                .collect(),
        )
    }

    /// A screw's region as the intersection of its `k` sub-turns', each advancing `m` slabs:
    /// sub-turn j is T(j δ, j a) after sub-turn 0 (δ, a: a k-th of the turn and the advance), so
    /// x ∈ U iff T(j δ, j a) x lies in sub-turn 0's unswept set U₀ for every j, and a sector of
    /// U₀'s region in slab q + j m σ (σ the advance's sign) certifies, turned back by j δ, points
    /// of slab q. The slabs are a whole fraction of a sub-turn's advance (no wider than asked)
    /// and all of one width (the lattice ends past the envelope, w_min + ns d_w).
    ///
    /// Outside: x ∉ U iff T(j δ, j a) x ∉ U₀ for some j. So a rest angle θ of band b, slab q is
    /// proved outside where θ + j δ lies in one of U₀'s outside arcs of band b, slab q + j m σ
    /// (kept for this: `record_outside`), or where that slab is off the lattice (every point
    /// beyond the envelope's w range is outside E at sub-turn 0's start, so outside U₀), or
    /// where slab q + k m σ is (the screw's last pose is T(k δ, k a) after sub-turn 0's first,
    /// which puts such a point beyond the envelope's w range). Per band
    /// × slab, the measure of the union over j of those arcs, turned back by j δ like the
    /// sectors, is what is proved outside.
    fn screw_region(
        &self,
        d_rho: f64,
        (from, turn, advance): (f64, f64, f64),
        k: usize,
        m: usize,
    ) -> PolarRegion {
        let d_w = advance.abs() / (k * m) as f64;
        let ns = ((self.w_max - self.w_min) / d_w).ceil().max(1.0) as usize;
        let (delta, a) = (turn / k as f64, advance / k as f64);
        let mut sub = self.clone();
        sub.screw = None;
        sub.record_outside = true;
        sub.phi_lo = from.min(from + delta);
        sub.theta = delta.abs();
        // Padded by the rounding bound: the shift by j sub-turns is j m slabs up to rounding.
        sub.shift = (a.min(0.0) - self.eps, a.max(0.0) + self.eps);
        let r0 = sub.region_on(d_rho, d_w, ns, self.w_min + ns as f64 * d_w);
        let step = (m as isize) * if advance < 0.0 { -1 } else { 1 };
        // Sub-turn j: U₀'s slab q + j m σ, turned back by j δ; the last pose (j = k) proves
        // only by putting a point off the lattice.
        let members: Vec<(usize, isize, f64)> = (0..k)
            .map(|j| (0, j as isize * step, -(j as f64) * delta))
            .collect();
        self.combine(
            vec![r0],
            &members,
            Some(k as isize * step),
            d_w,
            ns,
            self.w_min + ns as f64 * d_w,
        )
    }

    /// The region on the rest lattice (`ns` slabs of width `d_w` from the envelope's least w,
    /// the last ending at `w_end`; the bands of `subs`) of the points of which every member
    /// (sub-region i, slab offset o, turn t) proves: a point of rest band b, slab q, angle θ is
    /// certified where θ + t lies in a sector of band b, slab q + o of sub-region i for every
    /// member (the angles every member holds, turned back), and proved outside where, for some
    /// member, θ + t lies in one of those outside arcs ([`PolarRegion::outside_sectors`],
    /// recorded) or slab q + o is off the lattice, or where slab q + `last` is (a pose that
    /// puts the point beyond the envelope's w range). The outside volume is, per band × slab,
    /// the measure of that union.
    fn combine(
        &self,
        mut subs: Vec<PolarRegion>,
        members: &[(usize, isize, f64)],
        last: Option<isize>,
        d_w: f64,
        ns: usize,
        w_end: f64,
    ) -> PolarRegion {
        let nb = subs[0].bands;
        // Each sub-region's outside arcs by band × slab (they come slab by slab, band by band;
        // the sort only makes sure).
        let outs: Vec<(Vec<Sector>, Vec<usize>)> = subs
            .iter_mut()
            .map(|r| {
                let mut outs = std::mem::take(&mut r.outside_sectors);
                outs.sort_by_key(|s| (s.slab, s.band));
                let mut at = vec![0usize; nb * ns + 1];
                for s in &outs {
                    at[s.slab as usize * nb + s.band as usize + 1] += 1;
                }
                for i in 0..nb * ns {
                    at[i + 1] += at[i];
                }
                (outs, at)
            })
            .collect();
        let outs_of = |i: usize, b: usize, s: usize| {
            let (o, at) = &outs[i];
            &o[at[s * nb + b]..at[s * nb + b + 1]]
        };
        // A member's slab of rest slab q, none where it is off the lattice.
        let slab_of = |q: usize, o: isize| usize::try_from(q as isize + o).ok().filter(|&s| s < ns);
        let record = self.record_outside;
        type Slab = (Vec<Sector>, Vec<u32>, f64, Vec<Sector>);
        let per_slab: Vec<Slab> = (0..ns)
            .into_par_iter()
            .map(|q| {
                let mut chunk = Vec::new();
                let mut st = Vec::with_capacity(nb + 1);
                let (mut outside, mut recorded) = (0.0, Vec::new());
                let mut arcs: Vec<(f64, f64)> = Vec::new();
                let mut scratch = Scratch::default();
                for b in 0..nb {
                    st.push(chunk.len() as u32);
                    let sectors = members.iter().map(|&(i, o, t)| {
                        let sectors = slab_of(q, o).map_or(&[][..], |s| subs[i].at(b, s));
                        (sectors, t)
                    });
                    common_into(sectors, b as u32, q as u32, &mut scratch, &mut chunk);
                    arcs.clear();
                    let off = last.is_some_and(|o| slab_of(q, o).is_none());
                    for &(i, o, t) in members {
                        if off {
                            break;
                        }
                        match slab_of(q, o) {
                            Some(s) => {
                                for a in outs_of(i, b, s) {
                                    push_wrapped(&mut arcs, a.t0 + t, a.len);
                                }
                            }
                            None => {
                                arcs.clear();
                                arcs.push((0.0, TAU));
                                break;
                            }
                        }
                    }
                    if off {
                        arcs.clear();
                        arcs.push((0.0, TAU));
                    }
                    let len = merge_arcs(&mut arcs);
                    let ring = Sector {
                        t0: 0.0,
                        len,
                        band: b as u32,
                        slab: q as u32,
                    };
                    outside += subs[0].volume_of(&ring);
                    if record {
                        recorded.extend(arcs.iter().map(|&(a, e)| Sector {
                            t0: a,
                            len: e - a,
                            ..ring
                        }));
                    }
                }
                st.push(chunk.len() as u32);
                (chunk, st, outside, recorded)
            })
            .collect();
        let sum = |f: fn(&PolarRegion) -> u64| subs.iter().map(f).sum::<u64>();
        let mut r = PolarRegion {
            band_slabs: sum(|r| r.band_slabs),
            clips: sum(|r| r.clips),
            band_clips: sum(|r| r.band_clips),
            side_tests: sum(|r| r.side_tests),
            bands: nb,
            slabs: ns,
            d_rho: subs[0].d_rho,
            d_w,
            w_min: self.w_min,
            rho_end: subs[0].rho_end,
            w_end,
            ..PolarRegion::default()
        };
        for (chunk, st, outside, recorded) in per_slab {
            r.chunks.push(chunk);
            r.starts.push(st);
            r.outside += outside;
            r.outside_sectors.extend(recorded);
        }
        r.volume = r.sectors().map(|s| r.volume_of(s)).sum();
        r
    }

    /// [`PolarUnsweep::region`] on `ns` slabs of width `d_w` from the envelope's least w, the
    /// last ending at `w_end`.
    fn region_on(&self, d_rho: f64, d_w: f64, ns: usize, w_end: f64) -> PolarRegion {
        let nb = ((self.rho_max + self.eps) / d_rho).ceil().max(1.0) as usize;
        let d_rho = (self.rho_max + self.eps) / nb as f64;
        let rho_at = |i: usize| {
            if i == nb {
                self.rho_max + self.eps
            } else {
                i as f64 * d_rho
            }
        };
        let w_at = |k: usize| {
            if k == ns {
                w_end
            } else {
                self.w_min + k as f64 * d_w
            }
        };
        // Each band's padding of its blocked intervals (the rounding of the angles, and ε at
        // its inner radius), computed once for every slab.
        let pads: Vec<f64> = (0..nb)
            .map(|i| 1e-9 + 2.0 * ATAN_ERR + self.eps / rho_at(i).max(self.eps))
            .collect();
        // Slab bins of BIN slabs each: a triangle goes into those its w range meets, widened
        // by half a slab against rounding of the indices.
        const BIN: usize = 8;
        let nbw = ns.div_ceil(BIN);
        let mut bins: Vec<Vec<u32>> = vec![Vec::new(); nbw];
        let idx = |x: f64, n: usize| ((x.floor().max(0.0) as usize) / BIN).min(n - 1);
        // A slab's triangles are those crossing it widened by the shifts (a screw's advance):
        // every pose puts its points' w there. A triangle is binned by the rest w of the slabs
        // whose widened slab it may cross.
        let (s_lo, s_hi) = if self.widen { self.shift } else { (0.0, 0.0) };
        for (i, t) in self.tris.iter().enumerate() {
            let k0 = idx((t.w_lo - s_hi - self.w_min) / d_w - 0.5, nbw);
            let k1 = idx((t.w_hi - s_lo - self.w_min) / d_w + 0.5, nbw);
            for bin in &mut bins[k0..=k1] {
                bin.push(i as u32);
            }
        }
        let per_slab: Vec<PolarRegion> = (0..ns)
            .into_par_iter()
            .map_init(SlabScratch::default, |sc, k| {
                let (w0, w1) = (w_at(k), w_at(k + 1));
                // The swept slab: the open (w0 + lo, w1 + hi), which holds the rest slab.
                let (c0, c1) = (w0 + s_lo, w1 + s_hi);
                let mut out = PolarRegion::default();
                // This thread's lists, emptied: the blocked intervals (band, lo, hi), and per
                // band whether every angle is.
                let SlabScratch {
                    prev,
                    free,
                    blocked,
                    by_band,
                    starts,
                    next,
                    full,
                    poly,
                    arcs,
                } = sc;
                prev.clear();
                blocked.clear();
                full.clear();
                full.resize(nb, false);
                let mut chunk: Vec<Sector> = Vec::with_capacity(nb);
                let mut st: Vec<u32> = Vec::with_capacity(nb + 1);
                // Each triangle crossing the open slab, clipped once, into the bands it meets.
                for &ti in &bins[k / BIN] {
                    let t = &self.tris[ti as usize];
                    if !(t.w_lo < c1 && t.w_hi > c0) {
                        continue;
                    }
                    clip_to_slab(&t.p, c0, c1, poly);
                    if poly.is_empty() {
                        continue;
                    }
                    out.clips += 1;
                    let lo = origin_to_polygon(poly);
                    let hi = poly.iter().map(|q| q.length()).fold(0.0, f64::max);
                    // Bands whose widened annulus the polygon's radii may meet (one more each
                    // side against rounding: the range test below is exact per band).
                    let b0 =
                        (((lo - self.eps) / d_rho).floor().max(0.0) as usize).saturating_sub(1);
                    let b1 =
                        ((((hi + self.eps) / d_rho).floor().max(0.0) as usize) + 1).min(nb - 1);
                    if lo <= self.eps {
                        // The polygon reaches the axis: every band up to its outer radius is
                        // blocked all round.
                        for (i, f) in full[..=b1].iter_mut().enumerate() {
                            *f |= rho_at(i) - self.eps <= hi;
                        }
                        continue;
                    }
                    let prep = Prepared::new(poly);
                    #[allow(clippy::needless_range_loop)] // i is also the band's index
                    for i in b0..=b1 {
                        if full[i] {
                            continue;
                        }
                        let (r0, r1) = (rho_at(i), rho_at(i + 1));
                        if hi < r0 - self.eps {
                            continue; // within the band's inner circle
                        }
                        if lo > r1 + self.eps {
                            continue; // beyond the band's outer circle
                        }
                        out.band_clips += 1;
                        if let Some((lo, hi)) = prep.angular_range(r0 - self.eps, r1 + self.eps) {
                            let pad = pads[i];
                            push_cyclic(blocked, i as u32, lo - pad, hi + pad);
                        }
                    }
                }
                // By band (a counting sort), then by start within each band. `by_band` only
                // grows (every entry below blocked.len() is written here before it is read).
                starts.clear();
                starts.resize(nb + 1, 0);
                for b in blocked.iter() {
                    starts[b.0 as usize + 1] += 1;
                }
                for i in 0..nb {
                    starts[i + 1] += starts[i];
                }
                if by_band.len() < blocked.len() {
                    by_band.resize(blocked.len(), (0.0, 0.0));
                }
                next.clear();
                next.extend_from_slice(starts);
                for &(i, lo, hi) in blocked.iter() {
                    by_band[next[i as usize] as usize] = (lo, hi);
                    next[i as usize] += 1;
                }
                #[allow(clippy::needless_range_loop)] // i is also the band's index
                for i in 0..nb {
                    let (r0, r1) = (rho_at(i), rho_at(i + 1));
                    out.band_slabs += 1;
                    st.push(chunk.len() as u32);
                    let here = &mut by_band[starts[i] as usize..starts[i + 1] as usize];
                    here.sort_unstable_by(|a, b| a.0.total_cmp(&b.0));
                    free.clear();
                    if !full[i] {
                        free_intervals(here.iter().copied(), free);
                    }
                    let cell = Cell {
                        r0,
                        r1,
                        w0,
                        w1,
                        band: i as u32,
                        slab: k as u32,
                    };
                    self.sides(&cell, free, prev, &mut out);
                    out.volume += self.emit(&cell, free, &mut chunk);
                    out.outside += cell.volume() * self.outside_arcs(&cell, free, arcs, &mut out);
                    std::mem::swap(prev, free);
                }
                st.push(chunk.len() as u32);
                out.chunks.push(chunk);
                out.starts.push(st);
                out
            })
            .collect();
        let mut all = PolarRegion {
            bands: nb,
            slabs: ns,
            d_rho,
            d_w,
            w_min: self.w_min,
            rho_end: self.rho_max + self.eps,
            w_end,
            ..PolarRegion::default()
        };
        for r in per_slab {
            all.volume += r.volume;
            all.outside += r.outside;
            all.outside_sectors.extend(r.outside_sectors);
            all.band_slabs += r.band_slabs;
            all.clips += r.clips;
            all.band_clips += r.band_clips;
            all.side_tests += r.side_tests;
            all.chunks.extend(r.chunks);
            all.starts.extend(r.starts);
        }
        all
    }

    /// A world box containing the sector `s`.
    pub fn sector_bounds(&self, region: &PolarRegion, s: &Sector) -> (DVec3, DVec3) {
        let (rho0, rho1, w0, w1) = region.extent(s);
        // In the frame: the arc's box (its ends at both radii, and the outer radius at every
        // axis direction the arc passes), times the slab.
        let (mut lo, mut hi) = (DVec2::splat(f64::INFINITY), DVec2::splat(f64::NEG_INFINITY));
        let mut add = |p: DVec2| {
            lo = lo.min(p);
            hi = hi.max(p);
        };
        if s.len >= TAU {
            add(DVec2::splat(-rho1));
            add(DVec2::splat(rho1));
        } else {
            for t in [s.t0, s.t0 + s.len] {
                let d = DVec2::new(t.cos(), t.sin());
                add(d * rho0);
                add(d * rho1);
            }
            let first = (s.t0 / (0.5 * PI)).ceil() as i64;
            let mut q = first;
            while (q as f64) * 0.5 * PI <= s.t0 + s.len {
                let t = q as f64 * 0.5 * PI;
                add(DVec2::new(t.cos(), t.sin()) * rho1);
                q += 1;
            }
        }
        // Rounding of the directions: widen by eps.
        let (lo, hi) = (lo - self.eps, hi + self.eps);
        let (mut wlo, mut whi) = (DVec3::splat(f64::INFINITY), DVec3::splat(f64::NEG_INFINITY));
        for k in 0..8 {
            let l = DVec3::new(
                if k & 1 == 0 { lo.x } else { hi.x },
                if k & 2 == 0 { lo.y } else { hi.y },
                if k & 4 == 0 { w0 } else { w1 },
            );
            let p = self
                .rest_inv
                .transform_point3(self.pivot + self.frame.rot.transpose() * l);
            wlo = wlo.min(p);
            whi = whi.max(p);
        }
        (wlo - self.eps, whi + self.eps)
    }

    /// How much of the world box of centre `c` and half-extents `h` the sectors of `region`
    /// hold: the box if [`PolarUnsweep::box_inside`] holds it, else (while `levels` > 0) each of
    /// its 8 halves by this, one level fewer. Every box counted as held lies in the sectors, so
    /// a [`Held::fraction`] of 1 certifies the whole box. A leaf left undecided whose centre no
    /// sector of `fine` may hold ([`PolarUnsweep::may_hold`]; `fine` is `region` or a region
    /// whose sectors hold `region`'s) marks the box [`Held::hopeless`]: no box containing that
    /// point is held by either at any depth.
    pub fn box_held(
        &self,
        region: &PolarRegion,
        fine: &PolarRegion,
        c: DVec3,
        h: DVec3,
        levels: u32,
    ) -> Held {
        let mut held = Held {
            fraction: 0.0,
            tests: 1,
            undecided: 0,
            hopeless: false,
        };
        if self.box_inside(region, c, h) {
            held.fraction = 1.0;
        } else if levels == 0 {
            held.undecided = 1;
            held.hopeless = !self.may_hold(fine, c);
        } else {
            let q = 0.5 * h;
            for k in 0..8 {
                let e = self.box_held(region, fine, box_corner(c, q, k), q, levels - 1);
                held.fraction += 0.125 * e.fraction;
                held.tests += e.tests;
                held.undecided += e.undecided;
                held.hopeless |= e.hopeless;
                if held.hopeless {
                    break; // the box cannot be held whole: the rest is not worth testing
                }
            }
        }
        held
    }

    /// The ball about the world box of centre `c` and half-extents `h`, in the frame: what
    /// [`PolarUnsweep::ball_holds`] and [`PolarUnsweep::may_meet`] test against sectors.
    fn ball(&self, c: DVec3, h: DVec3) -> Ball {
        let l = self.local(c);
        let m = self.rest_rot;
        let r = h.length() + self.eps;
        let rho_c = l.truncate().length();
        Ball {
            l,
            r,
            hw: (0..3).map(|j| m.row(2)[j].abs() * h[j]).sum::<f64>(),
            rho_c,
        }
    }

    /// [`PolarUnsweep::box_inside`] with the box taken as its ball in the plane (radius |h|)
    /// and its w range: looser than its corners' hull (every band and angle the hull meets, the
    /// ball does), but cheaper, so tried first.
    fn ball_holds(&self, region: &PolarRegion, c: DVec3, h: DVec3) -> bool {
        let ball = self.ball(c, h);
        let Ball { l, r, hw, rho_c } = ball;
        let (w_lo, w_hi) = (l.z - hw - self.eps, l.z + hw + self.eps);
        if w_lo < region.w_min - 4.0 * self.eps || w_hi > region.w_end + 4.0 * self.eps {
            return false;
        }
        let idx = |x: f64| x.floor().max(0.0) as usize;
        let b0 = idx((rho_c - r).max(0.0) / region.d_rho - 1e-6);
        let b1 = idx((rho_c + r) / region.d_rho + 1e-6);
        let k0 = idx((w_lo - region.w_min) / region.d_w - 1e-6);
        let k1 = idx((w_hi - region.w_min) / region.d_w + 1e-6).min(region.slabs - 1);
        if b1 >= region.bands {
            return false;
        }
        let arc = ball.arc(1.0);
        (k0..=k1).all(|k| {
            (b0..=b1).all(|b| {
                region.at(b, k).iter().any(|s| {
                    s.len >= TAU || arc.is_some_and(|(t, len)| turn_from(s.t0, t) + len <= s.len)
                })
            })
        })
    }

    /// Whether every point of the world box of centre `c` and half-extents `h` lies in
    /// `region`'s sectors (or their closure: the planes between slabs, limits of points of both,
    /// are in U, a closed set). The box's points in the frame have (u, v) in the convex hull P
    /// of its corners' and w in its corners' range; for every band whose annulus P meets, its
    /// angles over the band (widened by ε) are an interval ([`Prepared::angular_range`], as for
    /// a clipped triangle, padded alike), and for every slab the w range meets one sector of
    /// that band and slab must hold it. A box whose P reaches the axis needs every band it
    /// meets whole all round. The ball of the box ([`PolarUnsweep::ball_holds`]) is tried first.
    pub fn box_inside(&self, region: &PolarRegion, c: DVec3, h: DVec3) -> bool {
        region.bands > 0 && (self.ball_holds(region, c, h) || self.hull_holds(region, c, h))
    }

    /// [`PolarUnsweep::box_inside`] by the box's corners' hull alone.
    fn hull_holds(&self, region: &PolarRegion, c: DVec3, h: DVec3) -> bool {
        let mut uv = [DVec2::ZERO; 8];
        let (mut w_lo, mut w_hi) = (f64::INFINITY, f64::NEG_INFINITY);
        for (k, q) in uv.iter_mut().enumerate() {
            let l = self.local(box_corner(c, h, k));
            *q = l.truncate();
            w_lo = w_lo.min(l.z);
            w_hi = w_hi.max(l.z);
        }
        let (w_lo, w_hi) = (w_lo - self.eps, w_hi + self.eps);
        // The box may pass the lattice's ends (the envelope's least and greatest w) by the
        // contact tolerance, 4 ε: a grid fitted to the envelope's box has its faces there (a
        // flat face across the axis, like the latch's top and bottom), and the box's range is
        // padded by ε against rounding. Its slabs are then clamped to the lattice's.
        if w_lo < region.w_min - 4.0 * self.eps || w_hi > region.w_end + 4.0 * self.eps {
            return false;
        }
        let (hull, n) = convex_hull(uv);
        let hull = &hull[..n];
        let rho_lo = origin_to_polygon(hull);
        let rho_hi = uv.iter().map(|q| q.length()).fold(0.0, f64::max);
        let idx = |x: f64| x.floor().max(0.0) as usize;
        let b0 = idx((rho_lo - self.eps) / region.d_rho - 1e-6);
        let b1 = idx((rho_hi + self.eps) / region.d_rho + 1e-6);
        let k0 = idx((w_lo - region.w_min) / region.d_w - 1e-6);
        let k1 = idx((w_hi - region.w_min) / region.d_w + 1e-6).min(region.slabs - 1);
        if b1 >= region.bands {
            return false;
        }
        let slabs_hold = |b: usize, arc: Option<(f64, f64)>| {
            (k0..=k1).all(|k| {
                region.at(b, k).iter().any(|s| {
                    s.len >= TAU || arc.is_some_and(|(t, len)| turn_from(s.t0, t) + len <= s.len)
                })
            })
        };
        if rho_lo <= self.eps {
            return (0..=b1).all(|b| slabs_hold(b, None));
        }
        let prep = Prepared::new(hull);
        (b0..=b1).all(|b| {
            let r0 = b as f64 * region.d_rho;
            let r1 = r0 + region.d_rho;
            match prep.angular_range(r0 - self.eps, r1 + self.eps) {
                None => true, // P does not meet this band's annulus
                Some((lo, hi)) => {
                    let pad = 1e-9 + 2.0 * ATAN_ERR + self.eps / r0.max(self.eps);
                    slabs_hold(b, Some((lo - pad, hi - lo + 2.0 * pad)))
                }
            }
        })
    }

    /// The sides of the free intervals `free` of `cell`: inherited from a free sector of `prev`
    /// (the previous band, or the parent) they share an angle with, else tested where the
    /// interval can certify.
    fn sides(&self, cell: &Cell, free: &mut [Free], prev: &[Free], out: &mut PolarRegion) {
        for f in free.iter_mut() {
            f.inside = prev
                .iter()
                .find(|p| p.inside.is_some() && overlaps(p, f))
                .and_then(|p| p.inside);
            // Every free interval's side is wanted: the long inside ones certify, every outside
            // one proves the arcs meeting it outside.
            if f.inside.is_none() {
                let (rm, wm) = (0.5 * (cell.r0 + cell.r1), 0.5 * (cell.w0 + cell.w1));
                let tm = if f.full { 0.0 } else { 0.5 * (f.a + f.b) };
                out.side_tests += 1;
                f.inside = Some(self.envelope.contains(self.world(rm, tm, wm)));
            }
        }
    }

    /// The sectors certified by the free inside intervals of `cell` into `out`; their volume.
    fn emit(&self, cell: &Cell, free: &[Free], out: &mut Vec<Sector>) -> f64 {
        let mut volume = 0.0;
        for f in free.iter().filter(|f| f.inside == Some(true)) {
            let (t0, len) = if f.full {
                (0.0, TAU)
            } else {
                (wrap_pi(f.a - self.phi_lo), f.b - f.a - self.theta)
            };
            if len > 0.0 {
                volume += cell.volume() * len;
                out.push(Sector {
                    t0,
                    len,
                    band: cell.band,
                    slab: cell.slab,
                });
            }
        }
        volume
    }

    /// The angle (≤ 2π) of the rest angles θ whose arc [θ + φ_lo, θ + φ_hi] meets one of the
    /// free outside intervals of `free` (one band × slab): the measure of the union, on the
    /// circle, of the intervals [a − Θ, b]. `arcs` is scratch space.
    fn outside_arcs(
        &self,
        cell: &Cell,
        free: &[Free],
        arcs: &mut Vec<(f64, f64)>,
        out: &mut PolarRegion,
    ) -> f64 {
        arcs.clear();
        for f in free.iter().filter(|f| f.inside == Some(false)) {
            let len = f.b - f.a + self.theta;
            if self.record_outside {
                out.outside_sectors.push(Sector {
                    t0: f.a - self.theta - self.phi_lo,
                    len: if f.full { TAU } else { len.min(TAU) },
                    band: cell.band,
                    slab: cell.slab,
                });
            }
            if f.full || len >= TAU {
                return TAU;
            }
            push_wrapped(arcs, f.a - self.theta, len);
        }
        merge_arcs(arcs)
    }

    /// The polar coordinates (ρ, θ ∈ (−π, π], w) of the world point `x` in the frame.
    pub fn polar(&self, x: DVec3) -> (f64, f64, f64) {
        let l = self.local(x);
        (l.truncate().length(), l.y.atan2(l.x), l.z)
    }

    /// Whether the world point `x` may lie in one of `region`'s sectors: whether a sector of the
    /// band and slab holding `x` holds its angle (the slab taken closed). A necessary condition
    /// of [`PolarUnsweep::box_inside`] for a box containing `x`, tested in constant time.
    pub fn may_hold(&self, region: &PolarRegion, x: DVec3) -> bool {
        if region.bands == 0 {
            return false;
        }
        let l = self.local(x);
        let (rho, t, w) = (l.truncate().length(), fast_atan2(l.y, l.x), l.z);
        let b = (rho / region.d_rho).floor();
        let k = ((w - region.w_min) / region.d_w).floor();
        if !(b >= 0.0 && k >= 0.0 && (b as usize) < region.bands && (k as usize) < region.slabs) {
            return false;
        }
        region
            .at(b as usize, k as usize)
            .iter()
            .any(|s| s.len >= TAU || turn_from(s.t0, t) <= s.len)
    }

    /// Whether a point of the world box of centre `c` and half-extents `h` may lie in one of
    /// `region`'s sectors: whether some band × slab that the box's ball in the plane (radius
    /// |h|) and its w range meet has a sector meeting the ball's angles (all of them where the
    /// ball reaches the axis). Against [`PolarRegion::spread`] of a region `r`, a box this
    /// rules out has no point that [`PolarUnsweep::may_hold`] finds in `r`: the cheap test that
    /// rules out whole blocks of cells far from U.
    pub fn may_meet(&self, region: &PolarRegion, c: DVec3, h: DVec3) -> bool {
        if region.bands == 0 {
            return false;
        }
        let ball = self.ball(c, h);
        let Ball { l, r, hw, rho_c } = ball;
        let hw = hw + self.eps;
        let idx = |x: f64| x.floor().max(0.0) as usize;
        let b0 = idx((rho_c - r).max(0.0) / region.d_rho - 1e-6);
        let b1 = idx((rho_c + r) / region.d_rho + 1e-6).min(region.bands - 1);
        let k0 = idx((l.z - hw - region.w_min) / region.d_w - 1e-6);
        let k1 = idx((l.z + hw - region.w_min) / region.d_w + 1e-6).min(region.slabs - 1);
        if b0 > b1 || k0 > k1 {
            return false;
        }
        // The ball's angles, padded for the arctangents here and in may_hold.
        let arc = ball.arc(2.0);
        (k0..=k1).any(|k| {
            (b0..=b1).any(|b| {
                region.at(b, k).iter().any(|s| {
                    s.len >= TAU
                        || arc.is_none_or(|(t, len)| {
                            turn_from(s.t0, t) <= s.len || turn_from(t, s.t0) <= len
                        })
                })
            })
        })
    }

    /// Whether the world point `x` lies in one of `region`'s sectors.
    pub fn contains(&self, region: &PolarRegion, x: DVec3) -> bool {
        let (rho, t, w) = self.polar(x);
        region.sectors().any(|s| {
            let (rho0, rho1, w0, w1) = region.extent(s);
            rho >= rho0
                && rho <= rho1
                && w > w0
                && w < w1
                && (s.len >= TAU || (t - s.t0).rem_euclid(TAU) <= s.len)
        })
    }
}

/// What [`PolarUnsweep::box_held`] proved of a box split down to sub-boxes.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Held {
    /// The fraction of the box's volume held by the sectors (1: all of it).
    pub fraction: f64,
    /// Boxes tested ([`PolarUnsweep::box_inside`] calls).
    pub tests: u64,
    /// Sub-boxes left undecided at the last level.
    pub undecided: u64,
    /// Whether a point of the box is proved to lie in no sector: it can never be held whole.
    pub hopeless: bool,
}

/// One thread's lists for the slabs of [`PolarUnsweep::region_on`], reused from one slab to the
/// next (emptied, not freed).
#[derive(Default)]
struct SlabScratch {
    /// The free intervals of the previous band and of this one.
    prev: Vec<Free>,
    free: Vec<Free>,
    /// The blocked intervals (band, lo, hi) as pushed, and by band.
    blocked: Vec<(u32, f64, f64)>,
    by_band: Vec<(f64, f64)>,
    /// Each band's first entry in `by_band`, and the next free one while sorting.
    starts: Vec<u32>,
    next: Vec<u32>,
    /// Per band, whether every angle is blocked.
    full: Vec<bool>,
    /// A triangle clipped to the slab.
    poly: Vec<DVec2>,
    /// Scratch for the outside arcs.
    arcs: Vec<(f64, f64)>,
}

/// One band × slab (or a quarter of one): radii [r0, r1], the open slab (w0, w1), and the
/// indices of the band and slab of the lattice it lies in.
#[derive(Clone, Copy, Debug)]
struct Cell {
    r0: f64,
    r1: f64,
    w0: f64,
    w1: f64,
    band: u32,
    slab: u32,
}

impl Cell {
    fn volume(&self) -> f64 {
        0.5 * (self.r1 * self.r1 - self.r0 * self.r0) * (self.w1 - self.w0)
    }
}

/// The angles of the points of the convex polygon `poly` whose radius lies in [r0, r1], as an
/// interval (lo, hi) with hi − lo ≤ π containing them all (see the module docs), or none; the
/// polygon must not come within the rounding tolerance of the origin (the caller blocks every
/// angle there). The plain form of [`Prepared::angular_range`], its tests' reference.
#[cfg(test)]
fn angular_range(poly: &[DVec2], r0: f64, r1: f64) -> Option<(f64, f64)> {
    // The candidates' extreme directions, compared by cross products (they span less than π),
    // then turned into angles once.
    let (mut lo, mut hi): (Option<DVec2>, Option<DVec2>) = (None, None);
    let mut add = |p: DVec2| {
        if lo.is_none_or(|l| l.perp_dot(p) < 0.0) {
            lo = Some(p);
        }
        if hi.is_none_or(|h| h.perp_dot(p) > 0.0) {
            hi = Some(p);
        }
    };
    let n = poly.len();
    for i in 0..n {
        let a = poly[i];
        let l = a.length();
        if l >= r0 && l <= r1 {
            add(a);
        }
        if n == 1 {
            break;
        }
        let b = poly[(i + 1) % n];
        let d = b - a;
        let dd = d.length_squared();
        if dd == 0.0 {
            continue;
        }
        for r in [r0, r1] {
            if r <= 0.0 {
                continue;
            }
            // |a + t d|² = r²: dd t² + 2 (a·d) t + |a|² − r² = 0.
            let bq = a.dot(d);
            let cq = a.length_squared() - r * r;
            let disc = bq * bq - dd * cq;
            if disc < 0.0 {
                continue;
            }
            let s = disc.sqrt();
            for t in [(-bq - s) / dd, (-bq + s) / dd] {
                if (0.0..=1.0).contains(&t) {
                    add(a + d * t);
                }
            }
        }
    }
    angles_of(lo, hi)
}

/// The extreme directions `lo` and `hi` (less than π apart) as angles (lo, lo + span): each
/// within [`ATAN_ERR`], so the caller pads by twice that (the plain form's; the prepared one
/// takes them relative to a reference direction).
#[cfg(test)]
fn angles_of(lo: Option<DVec2>, hi: Option<DVec2>) -> Option<(f64, f64)> {
    match (lo, hi) {
        (Some(l), Some(h)) => {
            let a = fast_atan2(l.y, l.x);
            // The span from lo counter-clockwise to hi, in [0, π].
            let span = fast_atan2(l.perp_dot(h), l.dot(h)).max(0.0);
            Some((a, a + span))
        }
        _ => None,
    }
}

/// A convex polygon (at most 8 vertices) prepared for [`Prepared::angular_range`] over many
/// annuli: each vertex with its squared radius, each edge with the terms of its circle
/// crossings and the squared radii it spans (a circle outside them cannot cross it: |a + t d|
/// is convex in t, least at the foot of the origin's perpendicular, greatest at an end).
struct Prepared {
    n: usize,
    verts: [(DVec2, f64); 8],
    edges: [Edge; 8],
    n_edges: usize,
    /// A reference direction (the vertices' mean) and its angle: the angles of the extreme
    /// directions are taken relative to it ([`near_atan2`], small for a polygon of small angular
    /// extent).
    c: DVec2,
    c_angle: f64,
}

/// An edge a + t d (t ∈ [0, 1]) of a [`Prepared`] polygon: dd = |d|² (and 1/dd), bq = a·d,
/// aa = |a|², and its squared radii [lo2, hi2] widened against rounding.
#[derive(Clone, Copy, Default)]
struct Edge {
    a: DVec2,
    d: DVec2,
    dd: f64,
    inv_dd: f64,
    bq: f64,
    aa: f64,
    lo2: f64,
    hi2: f64,
}

impl Prepared {
    fn new(poly: &[DVec2]) -> Self {
        let n = poly.len().min(8);
        let mut p = Prepared {
            n,
            verts: [(DVec2::ZERO, 0.0); 8],
            edges: [Edge::default(); 8],
            n_edges: 0,
            // The vertices' mean: a point of the polygon, so within its angles.
            c: poly[..n].iter().copied().sum::<DVec2>() / n.max(1) as f64,
            c_angle: 0.0,
        };
        p.c_angle = fast_atan2(p.c.y, p.c.x);
        for (v, q) in p.verts.iter_mut().zip(&poly[..n]) {
            *v = (*q, q.length_squared());
        }
        if n > 1 {
            for i in 0..n {
                let (a, b) = (poly[i], poly[(i + 1) % n]);
                let d = b - a;
                let dd = d.length_squared();
                if dd == 0.0 {
                    continue;
                }
                let bq = a.dot(d);
                let foot = (-bq / dd).clamp(0.0, 1.0);
                let hi2 = p.verts[i].1.max(b.length_squared());
                let slack = 1e-9 * hi2;
                p.edges[p.n_edges] = Edge {
                    a,
                    d,
                    dd,
                    inv_dd: 1.0 / dd,
                    bq,
                    aa: p.verts[i].1,
                    lo2: (a + d * foot).length_squared() - slack,
                    hi2: hi2 + slack,
                };
                p.n_edges += 1;
            }
        }
        p
    }

    /// [`angular_range`] of the polygon over [r0, r1]: the same candidates (vertices in the
    /// annulus, crossings of the edges with the two circles), skipping the circles an edge's
    /// radii do not reach.
    fn angular_range(&self, r0: f64, r1: f64) -> Option<(f64, f64)> {
        // The extreme directions so far (`any`: whether there is one), as in the plain form.
        let (mut lo, mut hi, mut any) = (DVec2::ZERO, DVec2::ZERO, false);
        let mut add = |p: DVec2| {
            if !any {
                (lo, hi, any) = (p, p, true);
                return;
            }
            if lo.perp_dot(p) < 0.0 {
                lo = p;
            }
            if hi.perp_dot(p) > 0.0 {
                hi = p;
            }
        };
        let (r0s, r1s) = (r0 * r0, r1 * r1);
        for &(v, l2) in &self.verts[..self.n] {
            if (r0 <= 0.0 || l2 >= r0s) && l2 <= r1s {
                add(v);
            }
        }
        for e in &self.edges[..self.n_edges] {
            for (r, r2) in [(r0, r0s), (r1, r1s)] {
                if r <= 0.0 || r2 < e.lo2 || r2 > e.hi2 {
                    continue;
                }
                let disc = e.bq * e.bq - e.dd * (e.aa - r2);
                if disc < 0.0 {
                    continue;
                }
                // t · dd in [0, dd] is t in [0, 1]: one product per crossing kept.
                let s = disc.sqrt();
                for td in [-e.bq - s, -e.bq + s] {
                    if (0.0..=e.dd).contains(&td) {
                        add(e.a + e.d * (td * e.inv_dd));
                    }
                }
            }
        }
        if !any {
            return None;
        }
        // lo's angle as the reference's plus lo's turn from it, and hi's as lo's plus its turn
        // from lo: both turns are small for a polygon of small angular extent, and each of the
        // three arctangents is within a quarter of ATAN_ERR, so each end is within the 2·ATAN_ERR
        // the caller pads by.
        let a = self.c_angle + near_atan2(self.c.perp_dot(lo), self.c.dot(lo));
        let span = near_atan2(lo.perp_dot(hi), lo.dot(hi)).max(0.0);
        Some((a, a + span))
    }
}

/// atan2(y, x) as [`fast_atan2`], faster for directions within π/8 of the positive x axis
/// (|y| ≤ tan(π/8) x): there atan t (t = y / x) is [`atan_core`] at once, with no octant
/// reduction; elsewhere [`fast_atan2`].
fn near_atan2(y: f64, x: f64) -> f64 {
    if y.abs() <= TAN_PI_8 * x {
        atan_core(y / x)
    } else {
        fast_atan2(y, x)
    }
}

/// atan u for |u| ≤ tan(π/8): the odd polynomial of degree 11 of [`fast_atan2`].
fn atan_core(u: f64) -> f64 {
    let u2 = u * u;
    u * (0.999_999_996_270_963_9
        + u2 * (-0.333_332_711_094_319_5
            + u2 * (0.199_970_232_304_363_75
                + u2 * (-0.142_241_618_184_323_18
                    + u2 * (0.104_806_015_818_411_55 + u2 * -0.058_378_019_149_502_08)))))
}

/// A bound on the error of [`fast_atan2`] (radians): 8 times the largest error of its
/// polynomial (1.2e-10 on a lattice of 2M points of its interval); its unit test checks the
/// whole function against `f64::atan2` within a quarter of this.
const ATAN_ERR: f64 = 1e-9;

/// tan(π/8): where [`fast_atan2`]'s second reduction starts.
const TAN_PI_8: f64 = 0.414_213_562_373_095_03;

/// atan2(y, x) within [`ATAN_ERR`] (in [−π, π]; 0 at the origin), about twice as fast as
/// `f64::atan2`: the octant reduction to t = min/max ∈ [0, 1], then atan t = π/4 +
/// atan((t − 1)/(t + 1)) above tan(π/8), and on [−tan(π/8), tan(π/8)] an odd polynomial of
/// degree 11 (a minimax fit, iteratively reweighted least squares, made for this crate).
fn fast_atan2(y: f64, x: f64) -> f64 {
    use std::f64::consts::{FRAC_PI_2, FRAC_PI_4};
    let (ax, ay) = (x.abs(), y.abs());
    let (num, den) = if ay <= ax { (ay, ax) } else { (ax, ay) };
    if den == 0.0 {
        return 0.0;
    }
    let t = num / den;
    let (u, base) = if t > TAN_PI_8 {
        ((t - 1.0) / (t + 1.0), FRAC_PI_4)
    } else {
        (t, 0.0)
    };
    let mut a = base + atan_core(u);
    if ay > ax {
        a = FRAC_PI_2 - a;
    }
    if x < 0.0 {
        a = PI - a;
    }
    if y < 0.0 { -a } else { a }
}

/// The angle `t` less 2π times the nearest whole number of turns: in [−π, π] (for the angles
/// the region computes, within a few turns of 0, without a division).
fn wrap_pi(t: f64) -> f64 {
    if (-PI..=PI).contains(&t) {
        t
    } else {
        (t + PI).rem_euclid(TAU) - PI
    }
}

/// The angle turned counter-clockwise from `t0` to `t`, in [0, 2π) (for angles within a few
/// turns of each other, by additions).
fn turn_from(t0: f64, t: f64) -> f64 {
    let d = t - t0;
    if (0.0..TAU).contains(&d) {
        d
    } else if (-TAU..0.0).contains(&d) {
        d + TAU
    } else {
        d.rem_euclid(TAU)
    }
}

/// Scratch lists of angle intervals for [`common_into`] and [`union_into`], reused from one
/// group to the next.
#[derive(Default)]
struct Scratch {
    common: Vec<(f64, f64)>,
    member: Vec<(f64, f64)>,
    next: Vec<(f64, f64)>,
}

/// The angles that every member's sectors hold, each member's turned by its angle (the
/// intersection of their unions), as sectors of band `band` and slab `slab` pushed onto `out`
/// (none where a member has none), with `scratch`'s lists.
fn common_into<'s>(
    members: impl Iterator<Item = (&'s [Sector], f64)>,
    band: u32,
    slab: u32,
    scratch: &mut Scratch,
    out: &mut Vec<Sector>,
) {
    // The common angles, as sorted disjoint intervals within [0, 2π).
    let Scratch {
        common,
        member,
        next,
    } = scratch;
    common.clear();
    common.push((0.0, TAU));
    for (sectors, turn) in members {
        member.clear();
        for s in sectors {
            push_wrapped(member, s.t0 + turn, s.len);
        }
        member.sort_unstable_by(|a, b| a.0.total_cmp(&b.0));
        intersect(common, member, next);
        std::mem::swap(common, next);
        if common.is_empty() {
            return;
        }
    }
    sectors_into(common, band, slab, out);
}

/// The angles that some member's sectors hold, each member's turned by its angle and every
/// sector widened by [`SPREAD_PAD`] each side (the union of theirs), as sectors of band `band`
/// and slab `slab` pushed onto `out`, with `scratch`'s lists.
fn union_into<'s>(
    members: impl Iterator<Item = (&'s [Sector], f64)>,
    band: u32,
    slab: u32,
    scratch: &mut Scratch,
    out: &mut Vec<Sector>,
) {
    let arcs = &mut scratch.member;
    arcs.clear();
    for (sectors, turn) in members {
        for s in sectors {
            push_wrapped(arcs, s.t0 + turn - SPREAD_PAD, s.len + 2.0 * SPREAD_PAD);
        }
    }
    merge_arcs(arcs);
    sectors_into(arcs, band, slab, out);
}

/// How far [`PolarRegion::spread`] widens each member's sector, each side (radians): well past
/// the rounding of turning an angle of a few turns into [0, 2π).
pub const SPREAD_PAD: f64 = 1e-12;

/// Sorted disjoint intervals within [0, 2π] as sectors of band `band` and slab `slab`, joining
/// an interval ending at 2π with one starting at 0 (all of [0, 2π]: the whole ring).
fn sectors_into(common: &[(f64, f64)], band: u32, slab: u32, out: &mut Vec<Sector>) {
    let n = common.len();
    let joined = n > 1 && common[0].0 <= 0.0 && common[n - 1].1 >= TAU;
    for (j, &(a, b)) in common.iter().enumerate() {
        let (a, b) = if joined && j == 0 {
            continue;
        } else if joined && j == n - 1 {
            (a, b + common[0].1)
        } else {
            (a, b)
        };
        if b > a {
            out.push(Sector {
                t0: wrap_pi(a),
                len: if n == 1 && a <= 0.0 && b >= TAU {
                    TAU
                } else {
                    b - a
                },
                band,
                slab,
            });
        }
    }
}

/// Push the angles [t0, t0 + len] (len ≥ 2π: all of them) as intervals within [0, 2π].
fn push_wrapped(out: &mut Vec<(f64, f64)>, t0: f64, len: f64) {
    if len >= TAU {
        out.push((0.0, TAU));
        return;
    }
    let a = t0.rem_euclid(TAU);
    if a + len <= TAU {
        out.push((a, a + len));
    } else {
        out.push((a, TAU));
        out.push((0.0, a + len - TAU));
    }
}

/// Sort the intervals `arcs` (within [0, 2π]) and merge those that overlap, in place: their union
/// as sorted disjoint intervals. Returns its measure (≤ 2π).
fn merge_arcs(arcs: &mut Vec<(f64, f64)>) -> f64 {
    arcs.sort_unstable_by(|a, b| a.0.total_cmp(&b.0));
    let mut n = 0;
    for i in 0..arcs.len() {
        let (s, e) = arcs[i];
        if n > 0 && s <= arcs[n - 1].1 {
            arcs[n - 1].1 = arcs[n - 1].1.max(e);
        } else {
            arcs[n] = (s, e);
            n += 1;
        }
    }
    arcs.truncate(n);
    arcs.iter().map(|&(s, e)| e - s).sum::<f64>().min(TAU)
}

/// The intersection of two sorted lists of disjoint closed intervals, into `out` (sorted).
fn intersect(a: &[(f64, f64)], b: &[(f64, f64)], out: &mut Vec<(f64, f64)>) {
    out.clear();
    let (mut i, mut j) = (0, 0);
    while i < a.len() && j < b.len() {
        let lo = a[i].0.max(b[j].0);
        let hi = a[i].1.min(b[j].1);
        if lo <= hi {
            out.push((lo, hi));
        }
        if a[i].1 < b[j].1 {
            i += 1;
        } else {
            j += 1;
        }
    }
}

/// Push the blocked interval [lo, hi] of band `band` (absolute angles) as intervals within
/// [−π, π].
fn push_cyclic(out: &mut Vec<(u32, f64, f64)>, band: u32, lo: f64, hi: f64) {
    if hi - lo >= TAU {
        out.push((band, -PI, PI));
        return;
    }
    let len = hi - lo;
    let lo = wrap_pi(lo);
    let hi = lo + len;
    if hi <= PI {
        out.push((band, lo, hi));
    } else {
        out.push((band, lo, PI));
        out.push((band, -PI, hi - TAU));
    }
}

/// The free intervals between the blocked ones (`sorted` by their start), cyclically, into
/// `out`: the last one runs from the last blocked end to the first blocked start plus 2π.
fn free_intervals(sorted: impl Iterator<Item = (f64, f64)>, out: &mut Vec<Free>) {
    let mut first: Option<f64> = None;
    let mut end = f64::NEG_INFINITY;
    for (lo, hi) in sorted {
        match first {
            None => first = Some(lo),
            Some(_) if lo > end => out.push(Free {
                a: end,
                b: lo,
                full: false,
                inside: None,
            }),
            Some(_) => {}
        }
        end = end.max(hi);
    }
    match first {
        None => out.push(Free {
            a: -PI,
            b: PI,
            full: true,
            inside: None,
        }),
        Some(f) if f + TAU > end => out.push(Free {
            a: end,
            b: f + TAU,
            full: false,
            inside: None,
        }),
        Some(_) => {}
    }
}

/// Whether two free intervals share an angle (cyclically).
fn overlaps(p: &Free, f: &Free) -> bool {
    if p.full || f.full {
        return true;
    }
    [-TAU, 0.0, TAU]
        .iter()
        .any(|&s| p.a + s <= f.b && f.a <= p.b + s)
}

/// The triangle `p` clipped to the closed slab w0 ≤ w ≤ w1, projected onto (u, v), into `out`
/// (a convex polygon, possibly empty).
fn clip_to_slab(p: &[DVec3; 3], w0: f64, w1: f64, out: &mut Vec<DVec2>) {
    let mut a: [DVec3; 8] = [DVec3::ZERO; 8];
    let mut b: [DVec3; 8] = [DVec3::ZERO; 8];
    a[..3].copy_from_slice(p);
    let mut na = 3;
    for (lim, keep_below) in [(w1, true), (w0, false)] {
        let inside = |q: &DVec3| if keep_below { q.z <= lim } else { q.z >= lim };
        let mut nb = 0;
        for i in 0..na {
            let (s, e) = (a[i], a[(i + 1) % na]);
            let (si, ei) = (inside(&s), inside(&e));
            if si {
                b[nb] = s;
                nb += 1;
            }
            if si != ei {
                let t = (lim - s.z) / (e.z - s.z);
                let mut q = s + (e - s) * t;
                q.z = lim;
                b[nb] = q;
                nb += 1;
            }
        }
        a[..nb].copy_from_slice(&b[..nb]);
        na = nb;
        if na == 0 {
            break;
        }
    }
    out.clear();
    out.extend(a[..na].iter().map(|q| q.truncate()));
}

/// The convex hull of 8 points (Andrew's monotone chain), counter-clockwise, and its number of
/// vertices (collinear points dropped; all 8 equal give one vertex).
fn convex_hull(mut pts: [DVec2; 8]) -> ([DVec2; 8], usize) {
    pts.sort_unstable_by(|a, b| a.x.total_cmp(&b.x).then(a.y.total_cmp(&b.y)));
    let mut out = [DVec2::ZERO; 16];
    let mut n = 0;
    let turn = |o: DVec2, a: DVec2, b: DVec2| (a - o).perp_dot(b - o);
    for &p in &pts {
        while n >= 2 && turn(out[n - 2], out[n - 1], p) <= 0.0 {
            n -= 1;
        }
        out[n] = p;
        n += 1;
    }
    let lower = n + 1;
    for &p in pts.iter().rev().skip(1) {
        while n >= lower && turn(out[n - 2], out[n - 1], p) <= 0.0 {
            n -= 1;
        }
        out[n] = p;
        n += 1;
    }
    let n = (n - 1).max(1); // the last point is the first
    let mut hull = [DVec2::ZERO; 8];
    hull[..n.min(8)].copy_from_slice(&out[..n.min(8)]);
    (hull, n.min(8))
}

/// Corner `k` (0..8) of the box of centre `c` and half-extents `h`: bit 1 of `k` takes +x,
/// bit 2 +y, bit 4 +z (the sub-box centres of a split are those of half of `h`).
pub(crate) fn box_corner(c: DVec3, h: DVec3, k: usize) -> DVec3 {
    let s = |bit: usize| if k & bit == 0 { -1.0 } else { 1.0 };
    c + DVec3::new(s(1) * h.x, s(2) * h.y, s(4) * h.z)
}

/// Distance from the origin to a convex polygon (0 inside it).
fn origin_to_polygon(poly: &[DVec2]) -> f64 {
    let n = poly.len();
    match n {
        0 => f64::INFINITY,
        1 => poly[0].length(),
        _ => {
            let area: f64 = (0..n).map(|i| poly[i].perp_dot(poly[(i + 1) % n])).sum();
            let inside = n > 2
                && area != 0.0
                && (0..n).all(|i| {
                    let e = (poly[(i + 1) % n] - poly[i]).perp_dot(-poly[i]);
                    if area > 0.0 { e >= 0.0 } else { e <= 0.0 }
                });
            if inside {
                return 0.0;
            }
            (0..n)
                .map(|i| {
                    let (a, b) = (poly[i], poly[(i + 1) % n]);
                    let d = b - a;
                    let l = d.length_squared();
                    let t = if l == 0.0 {
                        0.0
                    } else {
                        (-a.dot(d) / l).clamp(0.0, 1.0)
                    };
                    (a + d * t).length()
                })
                .fold(f64::INFINITY, f64::min)
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geom::pmc::PmcMethod;
    use crate::geom::trajectory::trajectory_meets_surface;

    fn mesh(name: &str) -> crate::geom::TriMesh {
        crate::geom::load_mesh(format!("{}/data/{name}", env!("CARGO_MANIFEST_DIR")))
            .expect("test mesh")
    }

    fn solid(name: &str) -> MeshSolid {
        MeshSolid::new(&mesh(name), PmcMethod::Auto).expect("closed")
    }

    struct Rng(u64);
    impl Rng {
        fn unit(&mut self) -> f64 {
            self.0 = self
                .0
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (self.0 >> 11) as f64 / (1u64 << 53) as f64
        }
    }

    /// The reference: the point starts inside and its trajectory never meets the surface (the
    /// exact test where the motion has one, else inside at 1500 evenly spaced poses).
    fn stays(solid: &MeshSolid, m: &Motion, x: DVec3) -> bool {
        if !crate::geom::trajectory::has_exact_test(m) {
            return (0..=1500)
                .all(|i| solid.contains(m.pose(f64::from(i) / 1500.0).transform_point3(x)));
        }
        solid.contains(m.pose(0.0).transform_point3(x)) && !trajectory_meets_surface(solid, m, x)
    }

    /// Screws, and sequences and keyframes turning about one line (a sequence's parts with
    /// pivots apart along it), about the solid's centre.
    fn screws(solid: &MeshSolid) -> Vec<Motion> {
        let b = solid.bounds();
        let c = 0.5 * (b.min + b.max);
        let size = b.size().max_element();
        let a = DVec3::new(0.35, -0.45, 0.82).normalize();
        // Keys x ↦ q x + c + along a: relative to the first, turns about the line through c
        // (the lerped translation moves along it only).
        let key = |phi: f64, along: f64| {
            let q = glam::DQuat::from_axis_angle(a, phi.to_radians());
            DAffine3::from_rotation_translation(q, c + a * along)
        };
        vec![
            Motion::screw_deg(a, c, 0.0, 20.0, 0.04 * size).expect("motion"),
            Motion::screw_deg(
                DVec3::Z,
                DVec3::new(b.max.x, c.y, 0.0),
                5.0,
                -30.0,
                -0.03 * size,
            )
            .expect("motion"),
            Motion::Sequence(vec![
                Motion::rotation_deg(a, c, 0.0, 12.0).expect("motion"),
                Motion::screw_deg(a, c + 0.3 * size * a, 4.0, -10.0, 0.02 * size).expect("motion"),
            ]),
            Motion::keyframes(vec![
                key(0.0, 0.0),
                key(10.0, 0.01 * size),
                key(18.0, 0.03 * size),
            ])
            .expect("motion"),
        ]
    }

    #[test]
    fn every_pose_of_a_polar_turn_is_a_turn_about_its_line_within_its_ranges() {
        // 2000 poses of each motion, against its PolarTurn: τ(s) rest⁻¹ is a turn about the line by an angle in [φ_lo, φ_lo + Θ] and a shift in the shift range, the
        // ends of both reached (within a sampling step).
        let e = solid("bracket.obj");
        let tol = 1e-9 * e.bounds().size().max_element();
        let mut all = motions(&e);
        all.extend(screws(&e));
        for m in &all {
            let t = PolarTurn::of(m, tol).expect("a turn about one line");
            let w = t.frame.w();
            let inv = t.rest.inverse();
            let (mut lo, mut hi, mut a_lo, mut a_hi) = (f64::MAX, f64::MIN, f64::MAX, f64::MIN);
            for i in 0..=2000 {
                let r = m.pose(f64::from(i) / 2000.0) * inv;
                // Points of the line move along it only; others turn about it.
                let d = r.transform_point3(t.pivot) - t.pivot;
                let alpha = d.dot(w);
                assert!((d - w * alpha).length() < 1e-9, "{m}: off the line");
                let u = t.frame.rot.row(0);
                let ru = t.frame.rot * r.transform_vector3(u);
                assert!(ru.z.abs() < 1e-9, "{m}: not about the line");
                let raw = ru.y.atan2(ru.x);
                let phi = raw + TAU * ((t.phi_lo + 0.5 * t.theta - raw) / TAU).round();
                assert!(
                    phi >= t.phi_lo - 1e-9 && phi <= t.phi_lo + t.theta + 1e-9,
                    "{m}: angle {phi} out of [{}, +{}]",
                    t.phi_lo,
                    t.theta
                );
                assert!(
                    alpha >= t.shift.0 - 1e-9 && alpha <= t.shift.1 + 1e-9,
                    "{m}: shift"
                );
                (lo, hi, a_lo, a_hi) = (lo.min(phi), hi.max(phi), a_lo.min(alpha), a_hi.max(alpha));
            }
            let step = 2.0 * t.theta / 2000.0 + 1e-9;
            assert!(
                lo - t.phi_lo < step && t.phi_lo + t.theta - hi < step,
                "{m}: range"
            );
            let astep = 2.0 * (t.shift.1 - t.shift.0) / 2000.0 + 1e-9;
            assert!(
                a_lo - t.shift.0 < astep && t.shift.1 - a_hi < astep,
                "{m}: shifts"
            );
        }
        // Not one line: two axes, a screw then a translation, keyframes that turn while they
        // move across their axis, a full turn.
        let b = e.bounds();
        let c = 0.5 * (b.min + b.max);
        let a = DVec3::new(0.35, -0.45, 0.82).normalize();
        for m in [
            Motion::Sequence(vec![
                Motion::rotation_deg(a, c, 0.0, 10.0).expect("motion"),
                Motion::rotation_deg(DVec3::Z, c, 0.0, 10.0).expect("motion"),
            ]),
            Motion::Sequence(vec![
                Motion::rotation_deg(a, c, 0.0, 10.0).expect("motion"),
                Motion::rotation_deg(a, c + DVec3::X, 0.0, 10.0).expect("motion"),
            ]),
            Motion::Sequence(vec![
                Motion::screw_deg(a, c, 0.0, 10.0, 1.0).expect("motion"),
                Motion::translation(vec![DVec3::ZERO, DVec3::X]).expect("motion"),
            ]),
            Motion::keyframes(vec![
                DAffine3::IDENTITY,
                DAffine3::from_rotation_translation(glam::DQuat::from_rotation_z(0.3), DVec3::X),
            ])
            .expect("motion"),
            Motion::rotation_deg(a, c, 0.0, 360.0).expect("motion"),
            Motion::Sequence(vec![
                Motion::rotation_deg(a, c, 0.0, 200.0).expect("motion"),
                Motion::rotation_deg(a, c, 0.0, 170.0).expect("motion"),
            ]),
        ] {
            assert_eq!(PolarTurn::of(&m, tol), None, "{m}");
        }
    }

    #[test]
    fn every_sampled_point_of_a_screws_sectors_stays_inside_and_unwidened_slabs_are_caught() {
        // Screws and turns about one line with shifts: sampled points of the sectors stay
        // inside at 1500 poses. The wrong method, slabs not widened by the shifts (as if the
        // part did not advance), certifies points that leave. The sequence and the keyframes
        // go by their parts (each group widened by its own shifts), which certify more than
        // one slab widened by all of them.
        for (name, split) in [("bracket.obj", 0.5), ("latch.obj", 0.5)] {
            let e = solid(name);
            let tol = 1e-9 * e.bounds().size().max_element();
            for (i, m) in screws(&e).iter().enumerate() {
                let mut p = PolarUnsweep::new(&e, m, tol).expect("a turn about one line");
                let r = p.region(split, split);
                // The screws (the first two) are cut into sub-turns: their slabs divide the
                // advance.
                if let Some((_, _, adv)) = p.screw {
                    let q = adv.abs() / r.d_w;
                    assert!(
                        (q - q.round()).abs() < 1e-6 && q > 1.5,
                        "{name} motion {i}: {q}"
                    );
                }
                assert_eq!(p.screw.is_some(), i < 2, "{name} motion {i}");
                assert_eq!(p.parts.len() > 1, i >= 2, "{name} motion {i}");
                if i >= 2 {
                    // Against one slab widened by all the shifts: about as much at this split
                    // (the shifts span a slab or two, no part is cut), more where they span
                    // several (parts cut); more outside either way.
                    // (The finer split on the bracket only: the test stays quick.)
                    let finer: &[f64] = if name == "bracket.obj" { &[0.15] } else { &[] };
                    for &d in std::iter::once(&split).chain(finer) {
                        let r = p.region(d, d);
                        let ns = ((p.w_max - p.w_min) / d).ceil() as usize;
                        let one = p.region_on(d, (p.w_max - p.w_min) / ns as f64, ns, p.w_max);
                        eprintln!(
                            "{name} motion {i} at {d}: {} pieces, {:.4} certified ({:.4} by one widened slab), {:.4} outside ({:.4})",
                            p.pieces(r.d_w).len(),
                            r.volume,
                            one.volume,
                            r.outside,
                            one.outside
                        );
                        let gain = if d < split { 1.001 } else { 0.999 };
                        assert!(r.volume > gain * one.volume, "{name} motion {i} at {d}");
                        assert!(r.outside > one.outside, "{name} motion {i} at {d}");
                    }
                }
                let (n, bad) = check(&p, &r, m, 31 + i as u64);
                eprintln!("{name} screw {i}: {n} points, {bad} wrong");
                assert!(r.volume > 0.0 && n > 1_000, "{name} motion {i}: {n} points");
                assert_eq!(bad, 0, "{name} motion {i}: {bad} of {n} points leave E");
                assert!(p.shift.1 - p.shift.0 > 0.0, "{name} motion {i} shifts");
                p.widen = false;
                let r = p.region(split, split);
                let (n, bad) = check(&p, &r, m, 37 + i as u64);
                eprintln!("{name} screw {i}, unwidened: {n} points, {bad} wrong");
                assert!(bad > n / 200, "{name} motion {i}: only {bad} of {n} caught");
            }
        }
    }

    /// Points of `region`'s sectors (the 8 corners of each sampled sector, 1e-9 of it inside,
    /// and 8 random points), against the exact reference: (points, wrong points).
    fn check(p: &PolarUnsweep, region: &PolarRegion, m: &Motion, seed: u64) -> (usize, usize) {
        let mut rng = Rng(seed);
        let (mut n, mut bad) = (0, 0);
        // Fewer sectors where the reference samples poses (it costs 1500 point tests).
        let most = if crate::geom::trajectory::has_exact_test(m) {
            3000
        } else {
            300
        };
        let step = (region.sector_count() / most).max(1);
        for s in region.sectors().step_by(step) {
            let e = 1e-9;
            let mut pts = Vec::new();
            for k in 0..8 {
                let f = |b: usize| if k & b == 0 { e } else { 1.0 - e };
                pts.push((f(1), f(2), f(4)));
            }
            for _ in 0..8 {
                pts.push((rng.unit(), rng.unit(), rng.unit().clamp(e, 1.0 - e)));
            }
            for (a, b, c) in pts {
                let (rho0, rho1, w0, w1) = region.extent(s);
                let rho = rho0 + a * (rho1 - rho0);
                let t = s.t0 + b * s.len;
                let w = w0 + c * (w1 - w0);
                let x = p.rest_point(rho, t, w);
                n += 1;
                if !stays(p.envelope, m, x) {
                    bad += 1;
                }
            }
        }
        (n, bad)
    }

    fn motions(solid: &MeshSolid) -> Vec<Motion> {
        let b = solid.bounds();
        let c = 0.5 * (b.min + b.max);
        vec![
            // Oblique, about the centre.
            Motion::rotation_deg(DVec3::new(0.35, -0.45, 0.82), c, 0.0, 25.0).expect("motion"),
            // Oblique the other way, not from rest, about a corner.
            Motion::rotation_deg(DVec3::new(-0.6, 0.3, 0.74), b.min, 10.0, -30.0).expect("motion"),
            // About z through a point beside the part.
            Motion::rotation_deg(DVec3::Z, DVec3::new(b.max.x, c.y, 0.0), 0.0, 40.0)
                .expect("motion"),
        ]
    }

    #[test]
    fn every_sampled_point_of_a_certified_sector_stays_inside_along_the_exact_arc() {
        for (name, split) in [("bracket.obj", 0.25), ("latch.obj", 0.25)] {
            let e = solid(name);
            let tol = 1e-9 * e.bounds().size().max_element();
            for (i, m) in motions(&e).iter().enumerate() {
                let p = PolarUnsweep::new(&e, m, tol).expect("a rotation");
                let r = p.region(split, split);
                let (n, bad) = check(&p, &r, m, 7 + i as u64);
                assert!(r.volume > 0.0 && n > 1_000, "{name} motion {i}: {n} points");
                eprintln!(
                    "{name} motion {i}: {n} points, {bad} wrong, {} sectors",
                    r.sector_count()
                );
                assert_eq!(bad, 0, "{name} motion {i}: {bad} of {n} points leave E");
                // Decided by sectors: the region's volume is at most E's.
                let v_e = mesh(name).signed_volume().abs();
                assert!(r.volume <= v_e * (1.0 + 1e-9), "{} > {v_e}", r.volume);
            }
        }
    }

    /// Points of the sectors proved outside (the 8 corners, 1e-9 of each inside, and 8 random
    /// points of each sampled sector) that the reference finds in U: (points, wrong). The
    /// reference is the exact test where the motion has one, else certified sphere tracing (the
    /// point stays strictly inside at every pose: a sure violation).
    fn check_outside(
        p: &PolarUnsweep,
        region: &PolarRegion,
        sectors: &[Sector],
        m: &Motion,
        seed: u64,
    ) -> (usize, usize) {
        let mut rng = Rng(seed);
        let (mut n, mut bad) = (0, 0);
        let step = (sectors.len() / 2000).max(1);
        let e = 1e-9;
        for s in sectors.iter().step_by(step) {
            let (rho0, rho1, w0, w1) = region.extent(s);
            for k in 0..16 {
                let (a, b, c) = if k < 8 {
                    let f = |bit: usize| if k & bit == 0 { e } else { 1.0 - e };
                    (f(1), f(2), f(4))
                } else {
                    (rng.unit(), rng.unit(), rng.unit().clamp(e, 1.0 - e))
                };
                let x = p.rest_point(
                    rho0 + a * (rho1 - rho0),
                    s.t0 + b * s.len,
                    w0 + c * (w1 - w0),
                );
                n += 1;
                let in_u = if crate::geom::trajectory::has_exact_test(m) {
                    stays(p.envelope, m, x)
                } else {
                    crate::geom::trajectory::ball_stays_inside(p.envelope, m, x, 0.0)
                };
                if in_u {
                    bad += 1;
                }
            }
        }
        (n, bad)
    }

    #[test]
    fn every_sampled_point_proved_outside_leaves_e_along_its_exact_arc() {
        for (name, split) in [("bracket.obj", 0.25), ("latch.obj", 0.5)] {
            let e = solid(name);
            let tol = 1e-9 * e.bounds().size().max_element();
            for (i, m) in motions(&e).iter().enumerate() {
                let mut p = PolarUnsweep::new(&e, m, tol).expect("a rotation");
                p.record_outside = true;
                let r = p.region(split, split);
                let (n, bad) = check_outside(&p, &r, &r.outside_sectors, m, 17 + i as u64);
                eprintln!("{name} motion {i}: {n} outside points, {bad} wrong");
                assert!(
                    n > 1_000 && r.outside > 0.0,
                    "{name} motion {i}: {n} points"
                );
                assert_eq!(bad, 0, "{name} motion {i}: {bad} of {n} points stay in E");
                // Inside and outside are disjoint parts of the lattice.
                assert!(r.volume + r.outside <= r.lattice_volume() * (1.0 + 1e-9));
                // The wrong method: each outside arc widened by a further half turn at both
                // ends is caught holding points of U.
                let wide: Vec<Sector> = r
                    .outside_sectors
                    .iter()
                    .filter(|s| s.len + p.theta < TAU)
                    .map(|s| Sector {
                        t0: s.t0 - 0.5 * p.theta,
                        len: s.len + p.theta,
                        ..*s
                    })
                    .collect();
                let (n, bad) = check_outside(&p, &r, &wide, m, 19 + i as u64);
                assert!(bad > n / 200, "{name} motion {i}: only {bad} of {n} caught");
            }
        }
    }

    #[test]
    fn every_sampled_point_a_screw_proves_outside_leaves_e_at_some_pose() {
        // The screws' outside arcs, the union over the sub-turns of the first one's turned
        // back and shifted, and the sequence's and keyframes', the union over their groups of
        // parts, against certified sphere tracing. The wrong method, each arc widened at both
        // ends by half the turn over one slab's advance (a screw) or a quarter of the turn, is
        // caught holding points of U.
        for name in ["bracket.obj", "latch.obj"] {
            let e = solid(name);
            let tol = 1e-9 * e.bounds().size().max_element();
            for (i, m) in screws(&e).iter().enumerate() {
                let mut p = PolarUnsweep::new(&e, m, tol).expect("a screw");
                p.record_outside = true;
                let r = p.region(0.5, 0.5);
                let (n, bad) = check_outside(&p, &r, &r.outside_sectors, m, 23 + i as u64);
                eprintln!("{name} screw {i}: {n} outside points, {bad} wrong");
                assert!(n > 1_000 && r.outside > 0.0, "{name} screw {i}: {n} points");
                assert_eq!(bad, 0, "{name} screw {i}: {bad} of {n} points stay in E");
                assert!(r.volume + r.outside <= r.lattice_volume() * (1.0 + 1e-9));
                let half = match p.screw {
                    Some((_, turn, _)) => 0.5 * turn.abs() * r.d_w / p.shift.1.max(-p.shift.0),
                    None => 0.25 * p.theta,
                };
                let wide: Vec<Sector> = r
                    .outside_sectors
                    .iter()
                    .filter(|s| s.len + 2.0 * half < TAU)
                    .map(|s| Sector {
                        t0: s.t0 - half,
                        len: s.len + 2.0 * half,
                        ..*s
                    })
                    .collect();
                let (n, bad) = check_outside(&p, &r, &wide, m, 29 + i as u64);
                eprintln!("{name} screw {i}, widened: {n} outside points, {bad} wrong");
                assert!(bad > n / 200, "{name} screw {i}: only {bad} of {n} caught");
            }
        }
    }

    #[test]
    fn a_screws_outside_comes_within_a_few_percent_of_the_box_less_its_unswept_set() {
        // The latch screwed about z: the box less U at the centres of a lattice, U taken at 241
        // poses (a superset of U, so its complement is proved-outside's upper reference), against
        // the region's outside bound. Only sub-turn 0's outside (the bound before the union) is
        // far below it.
        let e = solid("latch.obj");
        let tol = 1e-9 * e.bounds().size().max_element();
        let m = Motion::screw_deg(DVec3::Z, DVec3::new(6.0, 6.0, 0.0), 0.0, -21.0, 1.0)
            .expect("motion");
        let p = PolarUnsweep::new(&e, &m, tol).expect("a screw");
        let b = e.bounds();
        let h = 0.5;
        let n = ((b.size() / h).ceil()).as_uvec3();
        let poses: Vec<DAffine3> = (0..=240).map(|i| m.pose(f64::from(i) / 240.0)).collect();
        let count = (0..n.x * n.y * n.z)
            .into_par_iter()
            .filter(|&c| {
                let (i, j, k) = (c % n.x, (c / n.x) % n.y, c / (n.x * n.y));
                let x = b.min + (DVec3::new(i as f64, j as f64, k as f64) + 0.5) * h;
                poses.iter().all(|q| e.contains(q.transform_point3(x)))
            })
            .count();
        let box_volume = (n.x * n.y * n.z) as f64 * h * h * h;
        let v_out = box_volume - count as f64 * h * h * h;
        let r = p.region(0.125, 0.25);
        assert!(r.d_w < 0.3 && r.slabs > 4, "sub-turns: {} slabs", r.slabs);
        let out = r.outside_of(box_volume);
        eprintln!("proved outside {out}, lattice {v_out}, box {box_volume}");
        assert!(out <= v_out * 1.01, "{out} vs lattice {v_out}");
        assert!(out >= v_out * 0.97, "{out} vs lattice {v_out}");
    }

    #[test]
    fn the_prepared_angular_range_equals_the_plain_one_on_random_clipped_triangles() {
        // Random triangles clipped to random slabs, against random annuli: the prepared form
        // (edges skipping circles out of their reach) gives the plain form's interval. A quarter
        // of the triangles stand upright (their polygons are segments) and a quarter lie in a
        // plane through the axis (segments along a ray), as faces parallel to the axis do.
        let mut rng = Rng(99);
        let (mut some, mut differs_without_crossings, mut segments) = (0, 0, 0);
        let mut worst: f64 = 0.0;
        let mut poly = Vec::new();
        for i in 0..40_000 {
            let mut q = || DVec3::new(8.0 * rng.unit() - 4.0, 8.0 * rng.unit() - 4.0, rng.unit());
            let mut tri = [q(), q(), q()];
            match i % 4 {
                1 => {
                    let s = rng.unit();
                    tri[2] = (tri[0] * s + tri[1] * (1.0 - s)).with_z(tri[2].z);
                }
                2 => {
                    let dir = tri[0].truncate().normalize();
                    for v in &mut tri {
                        *v = (dir * (0.3 + 4.0 * rng.unit())).extend(v.z);
                    }
                }
                _ => {}
            }
            let w0 = rng.unit() * 0.8;
            clip_to_slab(&tri, w0, w0 + 0.2 * rng.unit(), &mut poly);
            if poly.is_empty() || origin_to_polygon(&poly) < 1e-6 {
                continue;
            }
            let prep = Prepared::new(&poly);
            let r0 = 6.0 * rng.unit();
            let r1 = r0 + rng.unit();
            let (a, b) = (angular_range(&poly, r0, r1), prep.angular_range(r0, r1));
            match (a, b) {
                (Some(a), Some(b)) => {
                    some += 1;
                    segments += usize::from(i % 4 != 0);
                    // The same ends up to the arctangents' rounding (the prepared form's
                    // angles are relative to its vertices' mean's, so within a turn).
                    let d0 = wrap_pi(a.0 - b.0).abs();
                    let d1 = ((a.1 - a.0) - (b.1 - b.0)).abs();
                    assert!(d0 < ATAN_ERR && d1 < ATAN_ERR, "{a:?} {b:?}");
                    // The worst difference of the ends over all (each form's arctangents are
                    // within a quarter of ATAN_ERR each).
                    worst = worst.max(d0).max((wrap_pi(a.1 - b.1)).abs());
                    // Vertices alone (no crossings) would miss part of the range often.
                    let mut lo_hi: Option<(f64, f64)> = None;
                    for v in poly.iter().filter(|v| (r0..=r1).contains(&v.length())) {
                        let t = v.y.atan2(v.x);
                        lo_hi = Some(lo_hi.map_or((t, t), |(l, h)| (l.min(t), h.max(t))));
                    }
                    if lo_hi.is_none_or(|(l, h)| h - l < a.1 - a.0 - 1e-6) {
                        differs_without_crossings += 1;
                    }
                }
                (None, None) => {}
                _ => panic!("{a:?} vs {b:?} for {poly:?} over [{r0}, {r1}]"),
            }
        }
        assert!(some > 4_000 && segments > 2_000, "{some}, {segments}");
        assert!(worst < ATAN_ERR, "{worst}");
        assert!(
            differs_without_crossings > some / 10,
            "{differs_without_crossings} of {some}"
        );
    }

    #[test]
    fn every_point_of_a_grouped_region_lies_in_a_sector_of_the_fine_one() {
        // The bracket's oblique turn: points of the grouped sectors (corners 1e-9 inside and
        // random points) lie in the fine region's sectors and stay inside along the exact arc.
        let e = solid("bracket.obj");
        let tol = 1e-9 * e.bounds().size().max_element();
        let m = &motions(&e)[0];
        let p = PolarUnsweep::new(&e, m, tol).expect("a rotation");
        let fine = p.region(0.2, 0.2);
        for g in [2, 3, 7] {
            let grouped = fine.grouped(g);
            assert!(grouped.volume > 0.5 * fine.volume && grouped.volume <= fine.volume);
            let mut rng = Rng(g as u64);
            let escapes = |sectors: &[Sector], rng: &mut Rng| {
                let mut n = 0;
                for s in sectors.iter().step_by((sectors.len() / 2000).max(1)) {
                    let (r0, r1, w0, w1) = grouped.extent(s);
                    for _ in 0..8 {
                        let x = p.world(
                            r0 + rng.unit() * (r1 - r0),
                            s.t0 + rng.unit() * s.len,
                            w0 + rng.unit().clamp(1e-9, 1.0 - 1e-9) * (w1 - w0),
                        );
                        n += usize::from(!p.contains(&fine, x));
                    }
                }
                n
            };
            let all: Vec<Sector> = grouped.sectors().copied().collect();
            assert_eq!(escapes(&all, &mut rng), 0, "group {g}");
            let (n, bad) = check(&p, &grouped, m, 23);
            assert!(n > 1_000 && bad == 0, "group {g}: {bad} of {n} leave E");
            // The wrong method: the union of the members' angles, not their intersection
            // (sectors widened by half their length) is caught.
            let wide: Vec<Sector> = all
                .iter()
                .filter(|s| s.len < PI)
                .map(|s| Sector {
                    t0: s.t0 - 0.25 * s.len,
                    len: 1.5 * s.len,
                    ..*s
                })
                .collect();
            assert!(escapes(&wide, &mut rng) > 100, "group {g}");
        }
    }

    #[test]
    fn a_box_the_spread_region_rules_out_has_no_point_a_medium_sector_may_hold() {
        // The bracket's oblique turn, boxes of 0.05 to 2 units around random points of the
        // lattice's box: where `may_meet` against the spread region rules a box out, no sampled
        // point of it (corners, centre, random) passes `may_hold` against the medium region.
        // Ruling out by the groups' common angles instead (the wrong grouping) is caught.
        let e = solid("bracket.obj");
        let tol = 1e-9 * e.bounds().size().max_element();
        let m = &motions(&e)[0];
        let p = PolarUnsweep::new(&e, m, tol).expect("a rotation");
        let medium = p.region(0.1, 0.1).grouped(3);
        let (spread, common) = (medium.spread(4), medium.grouped(4));
        let (lo, hi) = p.bounds();
        let mut rng = Rng(5);
        let (mut out, mut met, mut wrong) = (0, 0, 0);
        for _ in 0..4000 {
            let c = lo + (hi - lo) * DVec3::new(rng.unit(), rng.unit(), rng.unit());
            let h = DVec3::new(rng.unit(), rng.unit(), rng.unit()) * (0.025 + rng.unit());
            let mut pts: Vec<DVec3> = (0..8).map(|k| box_corner(c, h, k)).collect();
            pts.push(c);
            for _ in 0..40 {
                let u = DVec3::new(rng.unit(), rng.unit(), rng.unit()) * 2.0 - DVec3::ONE;
                pts.push(c + h * u);
            }
            let held = pts.iter().any(|&x| p.may_hold(&medium, x));
            met += usize::from(held);
            if !p.may_meet(&spread, c, h) {
                out += 1;
                assert!(!held, "box {c} ± {h}: ruled out, yet a point may be held");
            }
            wrong += usize::from(held && !p.may_meet(&common, c, h));
        }
        eprintln!("{out} ruled out, {met} with a point held, {wrong} wrongly ruled out");
        assert!(
            out > 400 && met > 400,
            "{out} ruled out, {met} with a point held"
        );
        assert!(
            wrong > 20,
            "the common angles rule out {wrong} boxes with a point held"
        );
    }

    #[test]
    fn a_box_held_by_its_corners_hull_has_every_sampled_point_in_a_sector_and_holds_what_its_ball_did()
     {
        // The bracket's oblique turn and a turn about z, boxes of 0.05 to 2 units around
        // random points: every box the ball test holds, the hull test holds; every box the
        // hull test holds has its corners (1e-9 of the box inside) and 24 random points in the
        // region's sectors; the hull test holds more boxes than the ball test. So the ball,
        // tried first by box_inside, is a fast path only.
        let e = solid("bracket.obj");
        let tol = 1e-9 * e.bounds().size().max_element();
        let b = e.bounds();
        for (mi, m) in motions(&e).iter().enumerate().step_by(2) {
            let p = PolarUnsweep::new(&e, m, tol).expect("a rotation");
            let region = p.region(0.1, 0.1).grouped(2);
            let mut rng = Rng(31 + mi as u64);
            let (mut held, mut ball, mut outside) = (0, 0, 0);
            for _ in 0..4000 {
                let c = b.min + (b.max - b.min) * DVec3::new(rng.unit(), rng.unit(), rng.unit());
                let h = DVec3::new(rng.unit(), rng.unit(), rng.unit()) * 1.0 + 0.025;
                let by_hull = p.hull_holds(&region, c, h);
                let by_ball = p.ball_holds(&region, c, h);
                assert!(by_hull || !by_ball, "motion {mi}: {c} {h}");
                held += usize::from(by_hull);
                ball += usize::from(by_ball);
                if by_hull {
                    let mut pts: Vec<DVec3> =
                        (0..8).map(|k| box_corner(c, h * (1.0 - 1e-9), k)).collect();
                    for _ in 0..24 {
                        let t = DVec3::new(rng.unit(), rng.unit(), rng.unit()) * 2.0 - 1.0;
                        pts.push(c + t * h);
                    }
                    outside += pts.iter().filter(|&&x| !p.may_hold(&region, x)).count();
                }
            }
            assert_eq!(outside, 0, "motion {mi}: points of held boxes in no sector");
            assert!(
                held > ball && ball > 50,
                "motion {mi}: {held} by the hull, {ball} by the ball"
            );
        }
    }

    /// The plain split, the reference of [`PolarUnsweep::box_held`]: the box held whole, or else
    /// each of its 8 halves by this, `levels` more times (stopping at the first that fails).
    fn split_holds(
        p: &PolarUnsweep,
        region: &PolarRegion,
        c: DVec3,
        h: DVec3,
        levels: u32,
    ) -> bool {
        if p.box_inside(region, c, h) {
            return true;
        }
        levels > 0
            && (0..8)
                .all(|k| split_holds(p, region, box_corner(c, 0.5 * h, k), 0.5 * h, levels - 1))
    }

    #[test]
    fn the_held_fraction_is_whole_exactly_where_the_plain_split_holds_and_hopeless_is_never_held() {
        // The bracket's oblique turn, boxes of 1 to 2 units around random points of its box: the
        // walk that counts what is held (and stops at a hopeless leaf) calls a box held whole
        // exactly where the short-circuit split does, at 0 to 2 levels; its fraction is that of
        // the held leaves; and a box it finds hopeless is not held by the fine region even 2
        // levels deeper.
        let e = solid("bracket.obj");
        let tol = 1e-9 * e.bounds().size().max_element();
        let m = &motions(&e)[0];
        let p = PolarUnsweep::new(&e, m, tol).expect("a rotation");
        let fine = p.region(0.1, 0.1);
        let medium = fine.grouped(3);
        let b = e.bounds();
        let mut rng = Rng(7);
        let (mut whole, mut part, mut hopeless) = (0, 0, 0);
        for _ in 0..600 {
            let c = b.min + (b.max - b.min) * DVec3::new(rng.unit(), rng.unit(), rng.unit());
            let h = DVec3::splat(0.5 + 0.5 * rng.unit());
            for levels in 0..=2 {
                let held = p.box_held(&medium, &fine, c, h, levels);
                let plain = split_holds(&p, &medium, c, h, levels);
                assert_eq!(held.fraction >= 1.0, plain, "{c} {h} {levels}: {held:?}");
                assert!(held.tests >= 1 && (0.0..=1.0).contains(&held.fraction));
                if held.hopeless {
                    hopeless += 1;
                    assert!(held.fraction < 1.0);
                    assert!(
                        !split_holds(&p, &fine, c, h, levels + 2),
                        "{c} {h} {levels}"
                    );
                } else if held.fraction >= 1.0 {
                    whole += 1;
                } else {
                    part += 1;
                    // Not hopeless: the leaves were all walked, held or undecided.
                    let leaves = 8f64.powi(levels as i32);
                    let undecided = held.undecided as f64 / leaves;
                    assert!((held.fraction + undecided - 1.0).abs() < 1e-12, "{held:?}");
                }
            }
        }
        assert!(
            whole > 50 && part > 50 && hopeless > 50,
            "{whole} {part} {hopeless}"
        );
    }

    #[test]
    fn the_fast_arctangent_is_within_its_bound_of_the_library_one_all_round() {
        // 1M directions evenly around the circle, at three scales, and the axes and diagonals.
        let mut worst: f64 = 0.0;
        let n = 1_000_000;
        for i in 0..n {
            let t = -PI + TAU * (i as f64 + 0.5) / n as f64;
            for r in [1e-7, 1.0, 3e5] {
                let (y, x) = (r * t.sin(), r * t.cos());
                let d = (fast_atan2(y, x) - y.atan2(x)).abs();
                worst = worst.max(d.min((d - TAU).abs()));
            }
        }
        for (y, x) in [
            (0.0, 1.0),
            (1.0, 0.0),
            (0.0, -1.0),
            (-1.0, 0.0),
            (1.0, 1.0),
            (-2.0, 2.0),
        ] {
            let d = (fast_atan2(y, x) - f64::atan2(y, x)).abs();
            worst = worst.max(d.min((d - TAU).abs()));
        }
        assert!(worst < 0.25 * ATAN_ERR, "{worst}");
        // A polynomial of lower degree would not be (the check can fail): atan t ≈ t − t³/3
        // at t = tan(π/8) is off by 2.5e-4.
        let u = TAN_PI_8;
        assert!((u - u * u * u / 3.0 - u.atan()).abs() > ATAN_ERR);
    }

    #[test]
    fn the_near_arctangent_is_within_its_bound_near_the_axis_and_all_round() {
        // Directions densely within its polynomial's reach (|y| ≤ tan(π/8) x) and all round
        // the circle, at three scales, against the library's arctangent.
        let mut worst: f64 = 0.0;
        let n = 400_000;
        for i in 0..n {
            let s = (i as f64 + 0.5) / n as f64;
            for t in [(2.0 * s - 1.0) * PI / 8.0 * 1.01, -PI + TAU * s] {
                for r in [1e-7, 1.0, 3e5] {
                    let (y, x) = (r * t.sin(), r * t.cos());
                    let d = (near_atan2(y, x) - y.atan2(x)).abs();
                    worst = worst.max(d.min((d - TAU).abs()));
                }
            }
        }
        assert!(worst < 0.25 * ATAN_ERR, "{worst}");
        // Taylor's series of the same degree would not be (the check can fail): its remainder
        // at t = tan(π/8) is about t¹³/13 = 8e-7.
        let t = TAN_PI_8;
        let taylor: f64 = (0..6)
            .map(|k| (-1.0f64).powi(k) * t.powi(2 * k + 1) / f64::from(2 * k + 1))
            .sum();
        assert!((taylor - t.atan()).abs() > ATAN_ERR);
    }

    #[test]
    fn a_region_that_forgets_part_of_the_turn_is_caught_leaving_e() {
        // The wrong method: free sectors certified for half the turn only.
        let e = solid("bracket.obj");
        let tol = 1e-9 * e.bounds().size().max_element();
        for (i, m) in motions(&e).iter().enumerate() {
            let mut p = PolarUnsweep::new(&e, m, tol).expect("a rotation");
            p.theta *= 0.5;
            let r = p.region(0.5, 0.5);
            let (n, bad) = check(&p, &r, m, 11 + i as u64);
            assert!(bad > n / 100, "motion {i}: only {bad} of {n} points caught");
        }
    }

    #[test]
    fn the_region_converges_to_the_unswept_volume_from_below_and_its_outside_from_above() {
        // The latch turned about z: U's volume by the exact test at the centres of a fine
        // lattice (a reference independent of the sectors), against the region at two widths.
        let e = solid("latch.obj");
        let tol = 1e-9 * e.bounds().size().max_element();
        let m =
            Motion::rotation_deg(DVec3::Z, DVec3::new(6.0, 6.0, 0.0), 0.0, -21.0).expect("motion");
        let p = PolarUnsweep::new(&e, &m, tol).expect("a rotation");
        let b = e.bounds();
        let h = 0.25;
        let n = ((b.size() / h).ceil()).as_uvec3();
        let mut count = 0usize;
        for k in 0..n.z {
            for j in 0..n.y {
                for i in 0..n.x {
                    let x = b.min + (DVec3::new(i as f64, j as f64, k as f64) + 0.5) * h;
                    if stays(&e, &m, x) {
                        count += 1;
                    }
                }
            }
        }
        let v_ref = count as f64 * h * h * h;
        let box_volume = (n.x * n.y * n.z) as f64 * h * h * h;
        let (coarse, fine) = (p.region(1.0, 5.0), p.region(0.125, 5.0));
        let (coarse, fine_out, fine) = (coarse.volume, fine.outside_of(box_volume), fine.volume);
        assert!(coarse < fine, "{coarse} !< {fine}");
        assert!(fine <= v_ref * 1.01, "{fine} vs lattice {v_ref}");
        assert!(fine >= v_ref * 0.98, "{fine} vs lattice {v_ref}");
        // The volume proved outside, within the lattice's box: at most the box less U, and
        // close to it (inside and outside converge from both sides).
        let v_out = box_volume - v_ref;
        assert!(fine_out <= v_out * 1.01, "{fine_out} vs lattice {v_out}");
        assert!(fine_out >= v_out * 0.97, "{fine_out} vs lattice {v_out}");
    }
}
