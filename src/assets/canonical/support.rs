//! Which way is up, from how the mesh can rest: the down direction is the one in which the
//! mesh has the largest near-planar contact region at its extreme (a sole), confirmed by the
//! centre of mass projecting inside that region's convex hull (the support polygon). Flat
//! faces elsewhere (a boot's shaft sides) do not count: they do not touch the floor.

use super::super::RawMesh;
use crate::conventions::Axis;
use crate::geometry::polygon::{convex_polygon, inside_convex, polygon_area};
use anyhow::{bail, Result};
use glam::{DVec2, DVec3};

/// Faces within this share of the mesh's largest extent from the extreme plane touch it
/// (about 3 mm for a shoe).
const CONTACT_TOLERANCE: f64 = 0.01;
/// Contact faces face the plane within about 25°.
const CONTACT_COS: f64 = 0.9;
/// A support polygon smaller than this share of the mesh's silhouette there is a point or an
/// edge to tip over (a sphere's pole, a shoe's curved side), not a side to rest on.
const MIN_SUPPORT_SHARE: f64 = 0.15;
/// A runner-up with at least this share of the winner's contact area makes the guess ambiguous.
const AMBIGUOUS_SHARE: f64 = 0.6;

/// One triangle of the surface in source coordinates.
pub(crate) struct Triangle {
    pub corners: [DVec3; 3],
    /// Unit normal by the winding (outward for closed meshes).
    pub normal: DVec3,
    pub area: f64,
    /// Its primitive is drawn double-sided: the winding says nothing about outside.
    pub two_sided: bool,
}

impl Triangle {
    pub(super) fn centroid(&self) -> DVec3 {
        (self.corners[0] + self.corners[1] + self.corners[2]) / 3.0
    }
}

/// The mesh's surface as the frame guesses read it.
pub(crate) struct Surface {
    pub triangles: Vec<Triangle>,
    pub lo: DVec3,
    pub hi: DVec3,
    /// Of the enclosed solid when the surface is closed and wound consistently, else of the
    /// surface itself (a shell of even thickness).
    pub centre_of_mass: DVec3,
}

impl Surface {
    pub(super) fn of(raw: &RawMesh) -> Surface {
        let mut triangles = Vec::new();
        let (mut lo, mut hi) = (DVec3::splat(f64::INFINITY), DVec3::splat(f64::NEG_INFINITY));
        for p in &raw.primitives {
            let at = |i: u32| DVec3::from_array(p.vertices[i as usize].position.map(f64::from));
            for t in p.indices.chunks_exact(3) {
                let corners = [at(t[0]), at(t[1]), at(t[2])];
                for c in corners {
                    lo = lo.min(c);
                    hi = hi.max(c);
                }
                let n = (corners[1] - corners[0]).cross(corners[2] - corners[0]);
                let area = n.length() * 0.5;
                if area > 0.0 {
                    triangles.push(Triangle { corners, normal: n / (2.0 * area), area, two_sided: p.double_sided });
                }
            }
        }
        let centre_of_mass = centre_of_mass(&triangles, (lo + hi) * 0.5, (hi - lo).element_product());
        Surface { triangles, lo, hi, centre_of_mass }
    }

    pub(super) fn extent(&self) -> DVec3 {
        self.hi - self.lo
    }
}

/// The solid's centroid from signed tetrahedra (about `reference`) when the surface encloses a
/// volume of at least 1 % of its box, else the area-weighted centroid of the surface.
fn centre_of_mass(triangles: &[Triangle], reference: DVec3, box_volume: f64) -> DVec3 {
    let (mut volume, mut moment) = (0.0, DVec3::ZERO);
    let (mut area, mut area_moment) = (0.0, DVec3::ZERO);
    for t in triangles {
        let [a, b, c] = t.corners.map(|p| p - reference);
        let v = a.dot(b.cross(c)) / 6.0;
        volume += v;
        moment += (a + b + c) / 4.0 * v;
        area += t.area;
        area_moment += t.centroid() * t.area;
    }
    let closed = triangles.iter().all(|t| !t.two_sided);
    if closed && volume.abs() > 0.01 * box_volume {
        reference + moment / volume
    } else {
        area_moment / area.max(f64::MIN_POSITIVE)
    }
}

/// How the mesh would rest on the plane below it with `down` pointing into the plane.
#[derive(Clone, Debug)]
pub(crate) struct Support {
    pub down: Axis,
    /// Area of faces touching the plane.
    pub contact_area: f64,
    /// Area of their convex hull in the plane (the support polygon).
    pub polygon_area: f64,
    /// Area of the mesh's bounding rectangle in that plane.
    pub silhouette_area: f64,
    pub centre_inside: bool,
}

impl Support {
    fn rests(&self) -> bool {
        self.centre_inside && self.contact_area > 0.0 && self.polygon_area >= MIN_SUPPORT_SHARE * self.silhouette_area
    }
}

/// The support the mesh has with `down` pointing into the plane.
pub(crate) fn support(surface: &Surface, down: Axis) -> Support {
    let d = down.vector();
    let extreme = if d.dot(DVec3::ONE) > 0.0 { surface.hi[down.index()] } else { -surface.lo[down.index()] };
    let tolerance = CONTACT_TOLERANCE * surface.extent().max_element();
    let (i, j) = match down.index() {
        0 => (1, 2),
        1 => (2, 0),
        _ => (0, 1),
    };
    let flat = |p: DVec3| DVec2::new(p[i], p[j]);
    let mut contact_area = 0.0;
    let mut points = Vec::new();
    for t in &surface.triangles {
        let facing = if t.two_sided { t.normal.dot(d).abs() } else { t.normal.dot(d) };
        if facing >= CONTACT_COS && t.corners.iter().all(|c| c.dot(d) >= extreme - tolerance) {
            contact_area += t.area;
            points.extend(t.corners.iter().map(|&c| flat(c)));
        }
    }
    let polygon = convex_polygon(&points);
    let extent = surface.extent();
    Support {
        down,
        contact_area,
        polygon_area: polygon_area(&polygon),
        silhouette_area: extent[i] * extent[j],
        centre_inside: inside_convex(&polygon, flat(surface.centre_of_mass)),
    }
}

/// The guessed up axis, why, and a warning when another side is nearly as good.
pub(crate) struct UpGuess {
    pub up: Axis,
    pub reason: String,
    pub warning: Option<String>,
}

/// Up from the support; `Err` when the mesh has no side to rest on (a sphere).
pub(crate) fn guess_up(surface: &Surface) -> Result<UpGuess> {
    let mut resting: Vec<Support> = Axis::ALL.iter().map(|&d| support(surface, d)).filter(Support::rests).collect();
    resting.sort_by(|a, b| b.contact_area.total_cmp(&a.contact_area));
    let Some(best) = resting.first() else {
        bail!(
            "no side it can rest on: no near-planar region at an extreme of the mesh has its centre of mass above it; \
             set `up` (the source axis out of the sole) in its sidecar or its [[meshes]] entry"
        );
    };
    let up = opposite(best.down);
    let reason = format!(
        "guess (support: {:.1} cm² of faces touch the plane with {} down, centre of mass inside their hull)",
        best.contact_area * 1e4,
        best.down.name()
    );
    let warning = resting.get(1).filter(|r| r.contact_area >= AMBIGUOUS_SHARE * best.contact_area).map(|r| {
        format!(
            "up is ambiguous: with {} down {:.1} cm² touch the plane, with {} down {:.1} cm²; chose up = {}; set `up` in its sidecar to settle it",
            best.down.name(),
            best.contact_area * 1e4,
            r.down.name(),
            r.contact_area * 1e4,
            up.name()
        )
    });
    Ok(UpGuess { up, reason, warning })
}

pub(crate) fn opposite(a: Axis) -> Axis {
    Axis::from_index(a.index(), a.vector().dot(DVec3::ONE) < 0.0)
}
