//! Procedural shoes of each kind the canonical-frame inference must get right (a sneaker, a
//! tall and an ankle boot, a high heel, a flat, a sandal), built in the canonical frame (+y
//! up, +z to the toe, metres) from closed lofts along the foot. The tests store them in every
//! axis-aligned orientation and check that the frame comes back; `arsynth inspect` users can
//! write one with `shoe_kinds::obj_text` to see what the inference does.

use glam::DVec3;

/// The kinds, each with the trait that makes it hard.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum ShoeKind {
    /// Collar taller than the toe box: the easy case.
    Sneaker,
    /// A shaft of flat sides taller than the foot is long, over the heel (the sides outweigh
    /// the sole in flat area).
    TallBoot,
    /// A short shaft over the heel.
    AnkleBoot,
    /// Raised heel seat on a thin stiletto: the support is the toe pad and the heel tip.
    HighHeel,
    /// Ends of like height: only the width profile tells toe from heel.
    Flat,
    /// A flat sole with two straps of like height.
    Sandal,
}

impl ShoeKind {
    pub(crate) const ALL: [ShoeKind; 6] =
        [ShoeKind::Sneaker, ShoeKind::TallBoot, ShoeKind::AnkleBoot, ShoeKind::HighHeel, ShoeKind::Flat, ShoeKind::Sandal];
}

/// Foot length, metres; the heel is at z = −LENGTH/2.
const LENGTH: f64 = 0.27;

/// Half-width of the footprint at `t` (0 heel, 1 toe): a rounded heel, the widest point at
/// the ball of the foot, a rounded toe.
fn half_width(t: f64) -> f64 {
    let t = t.clamp(0.0, 1.0);
    let body = 0.031 + 0.017 * (t / 0.7).min(1.0).powf(1.5);
    let heel = if t < 0.12 { (1.0 - ((0.12 - t) / 0.12).powi(2)).sqrt() } else { 1.0 };
    let toe = if t > 0.75 { (1.0 - ((t - 0.75) / 0.25).powi(2)).max(0.0).sqrt() } else { 1.0 };
    (body * heel.min(toe)).max(0.003)
}

/// A closed solid along the foot from `t0` to `t1`: at each station its cross-section is the
/// rectangle `width(t)` wide (half), from `bottom(t)` to `top(t)`.
struct Loft<'a> {
    t0: f64,
    t1: f64,
    width: &'a dyn Fn(f64) -> f64,
    bottom: &'a dyn Fn(f64) -> f64,
    top: &'a dyn Fn(f64) -> f64,
}

/// Triangles wound counter-clockwise seen from outside.
#[derive(Default)]
struct Solid {
    positions: Vec<DVec3>,
    triangles: Vec<[u32; 3]>,
}

impl Solid {
    fn add(&mut self, loft: Loft) {
        const STATIONS: usize = 24;
        let base = self.positions.len() as u32;
        for s in 0..=STATIONS {
            let t = loft.t0 + (loft.t1 - loft.t0) * s as f64 / STATIONS as f64;
            let (w, b, top) = ((loft.width)(t), (loft.bottom)(t), (loft.top)(t));
            let z = -LENGTH / 2.0 + t * LENGTH;
            // Left bottom, right bottom, right top, left top.
            for (x, y) in [(-w, b), (w, b), (w, top), (-w, top)] {
                self.positions.push(DVec3::new(x, y, z));
            }
        }
        let at = |s: usize, k: usize| base + (s * 4 + k) as u32;
        let mut quad = |a: u32, b: u32, c: u32, d: u32| self.triangles.extend_from_slice(&[[a, b, c], [a, c, d]]);
        for s in 0..STATIONS {
            for k in 0..4 {
                let k1 = (k + 1) % 4;
                quad(at(s, k), at(s, k1), at(s + 1, k1), at(s + 1, k));
            }
        }
        quad(at(0, 3), at(0, 2), at(0, 1), at(0, 0));
        quad(at(STATIONS, 0), at(STATIONS, 1), at(STATIONS, 2), at(STATIONS, 3));
        self.orient_outward(base as usize);
    }

    /// Each loft's cross-sections are convex, so a triangle faces out when its normal points
    /// away from the loft's axis at its station.
    fn orient_outward(&mut self, first_vertex: usize) {
        let first = self.triangles.iter().position(|t| t.iter().all(|&i| i as usize >= first_vertex)).unwrap_or(0);
        for tri in &mut self.triangles[first..] {
            let [a, b, c] = tri.map(|i| self.positions[i as usize]);
            let n = (b - a).cross(c - a);
            let centroid = (a + b + c) / 3.0;
            let station = (tri[0] as usize - first_vertex) / 4 * 4 + first_vertex;
            let quad: Vec<DVec3> = (0..4).map(|k| self.positions[station + k]).collect();
            let axis = quad.iter().copied().sum::<DVec3>() / 4.0;
            // End caps: away from the loft's middle along z.
            let outward = if (a.z - b.z).abs() < 1e-12 && (b.z - c.z).abs() < 1e-12 {
                let mid = self.positions[first_vertex..].iter().map(|p| p.z).sum::<f64>() / (self.positions.len() - first_vertex) as f64;
                DVec3::new(0.0, 0.0, centroid.z - mid)
            } else {
                let d = centroid - axis;
                DVec3::new(d.x, d.y, 0.0)
            };
            if n.dot(outward) < 0.0 {
                tri.swap(1, 2);
            }
        }
    }
}

/// The kind's surface in the canonical frame: positions and counter-clockwise triangles.
pub(crate) fn shape(kind: ShoeKind) -> (Vec<DVec3>, Vec<[u32; 3]>) {
    let mut solid = Solid::default();
    let full = |t: f64| half_width(t);
    let inset = |t: f64| half_width(t) * 0.92;
    let zero = |_: f64| 0.0;
    let sole = |h: f64| move |_: f64| h;
    match kind {
        ShoeKind::Sneaker => {
            solid.add(Loft { t0: 0.0, t1: 1.0, width: &full, bottom: &zero, top: &sole(0.03) });
            let top = |t: f64| 0.115 - 0.06 * t - if t > 0.85 { (t - 0.85) * 0.15 } else { 0.0 };
            solid.add(Loft { t0: 0.02, t1: 0.98, width: &inset, bottom: &sole(0.03), top: &top });
        }
        ShoeKind::TallBoot | ShoeKind::AnkleBoot => {
            let (shaft_top, shaft_end) = if kind == ShoeKind::TallBoot { (0.40, 0.42) } else { (0.16, 0.45) };
            solid.add(Loft { t0: 0.0, t1: 1.0, width: &full, bottom: &zero, top: &sole(0.03) });
            solid.add(Loft { t0: 0.02, t1: 0.98, width: &inset, bottom: &sole(0.03), top: &sole(0.085) });
            let shaft = |_: f64| 0.036;
            solid.add(Loft { t0: 0.04, t1: shaft_end, width: &shaft, bottom: &sole(0.03), top: &sole(shaft_top) });
        }
        ShoeKind::HighHeel => {
            // The sole rises from the ball of the foot (t = 0.55) to a seat 9 cm up.
            let lift = |t: f64| if t >= 0.55 { 0.0 } else { 0.09 * ((0.55 - t) / 0.55).powf(0.6) };
            let sole_top = move |t: f64| lift(t) + 0.012;
            let upper_top = move |t: f64| lift(t) + if t < 0.5 { 0.06 } else { 0.045 };
            solid.add(Loft { t0: 0.0, t1: 1.0, width: &full, bottom: &lift, top: &sole_top });
            solid.add(Loft { t0: 0.02, t1: 0.98, width: &inset, bottom: &sole_top, top: &upper_top });
            let stiletto = |_: f64| 0.005;
            solid.add(Loft { t0: 0.03, t1: 0.07, width: &stiletto, bottom: &zero, top: &move |t| lift(t) + 0.001 });
        }
        ShoeKind::Flat => {
            solid.add(Loft { t0: 0.0, t1: 1.0, width: &full, bottom: &zero, top: &sole(0.01) });
            let top = |t: f64| 0.046 - 0.005 * t;
            solid.add(Loft { t0: 0.02, t1: 0.98, width: &inset, bottom: &sole(0.01), top: &top });
        }
        ShoeKind::Sandal => {
            solid.add(Loft { t0: 0.0, t1: 1.0, width: &full, bottom: &zero, top: &sole(0.02) });
            solid.add(Loft { t0: 0.55, t1: 0.65, width: &inset, bottom: &sole(0.02), top: &sole(0.055) });
            solid.add(Loft { t0: 0.06, t1: 0.16, width: &inset, bottom: &sole(0.02), top: &sole(0.058) });
        }
    }
    (solid.positions, solid.triangles)
}

/// The kind as an OBJ file, its positions mapped by `rotate` (e.g. into a z-up source frame).
pub(crate) fn obj_text(kind: ShoeKind, rotate: impl Fn(DVec3) -> DVec3) -> String {
    let (positions, triangles) = shape(kind);
    let mut text = format!("# arsynth procedural {kind:?}\n");
    for p in positions {
        let q = rotate(p);
        text.push_str(&format!("v {} {} {}\n", q.x, q.y, q.z));
    }
    for t in triangles {
        text.push_str(&format!("f {} {} {}\n", t[0] + 1, t[1] + 1, t[2] + 1));
    }
    text
}
