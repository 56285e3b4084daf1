//! Object poses for one sequence: upright on a horizontal plane (the box's bottom face, which
//! is the mesh's lowest point, on the plane) or resting on a stable face of its convex hull
//! (on its side, upside down, leaning: the hull face on the plane), random yaw about the plane
//! normal, footprint inside the plane's polygon, footprints apart, and in view in enough of
//! the frames. Objects are static in the world for the whole sequence.

use crate::assets::catalog::MeshSummary;
use crate::assets::category_length_prior;
use crate::assets::resting::RestingPose;
use crate::config::{PlacementConfig, PoseShares, SizeSource};
use crate::conventions::OrientedBox;
use crate::scene::{Plane, Scene};
use anyhow::{bail, Result};
use glam::{DMat3, DMat4, DVec2, DVec3};
use rand::Rng;
use rand_chacha::ChaCha12Rng;

#[derive(Clone, Debug)]
pub(crate) struct PlacedObject {
    /// Mask value; stable for the whole sequence.
    pub id: u16,
    pub mesh: usize,
    pub variant: Option<usize>,
    pub plane: usize,
    /// Uniform scale applied to the canonical mesh (1 unless sizes come from the prior).
    pub scale: f64,
    /// How it lies before its yaw about the plane normal (the box holds both).
    pub lying: Lying,
    /// Footprint centre in plane (x, z).
    pub plane_xz: DVec2,
    /// The object's box in the world frame (scale included).
    pub world_box: OrientedBox,
}

impl PlacedObject {
    /// world_from_object for rendering: the canonical mesh frame with the instance scale.
    pub(crate) fn world_from_object_scaled(&self) -> DMat4 {
        DMat4::from_translation(self.world_box.translation) * DMat4::from_mat3(self.world_box.rotation * self.scale)
    }
}

/// How an object lies on its plane before its yaw: which way its canonical frame is turned and
/// how high that puts its box centre.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) enum Lying {
    /// On its sole: canonical −y down, box centre half its height up.
    Upright,
    /// On the mesh's resting pose `index` (`MeshSummary::resting`).
    Resting { index: usize, tilt: DMat3, lift: f64 },
}

impl Lying {
    /// Draws upright or resting by the configured shares, and the resting pose by its
    /// probability (`resting`: the mesh's poses). No draw is made when only one kind is configured.
    pub(crate) fn draw(shares: PoseShares, resting: &[RestingPose], scale: f64, rng: &mut ChaCha12Rng) -> Lying {
        if shares.resting <= 0.0 || resting.is_empty() {
            return Lying::Upright;
        }
        if shares.upright > 0.0 && rng.random::<f64>() * (shares.upright + shares.resting) < shares.upright {
            return Lying::Upright;
        }
        let weights: Vec<f64> = resting.iter().map(|p| p.probability).collect();
        let index = pick_weighted(&weights, rng);
        let pose = &resting[index];
        Lying::Resting { index, tilt: pose.rotation(), lift: pose.depth * scale }
    }

    /// Half extents, along the plane's frame before yaw, of the turned box of `size`.
    fn half_extents(&self, size: DVec3) -> DVec3 {
        match self {
            Lying::Upright => size / 2.0,
            Lying::Resting { tilt, .. } => {
                let rows = tilt.transpose();
                DVec3::new(rows.x_axis.abs().dot(size), rows.y_axis.abs().dot(size), rows.z_axis.abs().dot(size)) / 2.0
            }
        }
    }
}

/// A 2D oriented rectangle in plane coordinates.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Footprint {
    pub centre: DVec2,
    /// Unit axes (object x and z in plane coordinates).
    pub axes: [DVec2; 2],
    pub half: DVec2,
}

impl Footprint {
    pub(crate) fn corners(&self) -> [DVec2; 4] {
        let (a, b) = (self.axes[0] * self.half.x, self.axes[1] * self.half.y);
        [self.centre - a - b, self.centre + a - b, self.centre + a + b, self.centre - a + b]
    }

    /// Separating-axis test.
    pub(crate) fn overlaps(&self, other: &Footprint) -> bool {
        for axis in self.axes.iter().chain(other.axes.iter()) {
            let project = |f: &Footprint| {
                let c = f.centre.dot(*axis);
                let r = f.half.x * f.axes[0].dot(*axis).abs() + f.half.y * f.axes[1].dot(*axis).abs();
                (c - r, c + r)
            };
            let (a0, a1) = project(self);
            let (b0, b1) = project(other);
            if a1 < b0 || b1 < a0 {
                return false;
            }
        }
        true
    }
}

/// In plane coordinates (x, z), yaw turns the object's +z toward +x; `half`: the lying box's
/// half extents before the yaw.
fn footprint(xz: DVec2, yaw: f64, half: DVec3, margin: f64) -> Footprint {
    let (s, c) = yaw.sin_cos();
    Footprint { centre: xz, axes: [DVec2::new(c, -s), DVec2::new(s, c)], half: DVec2::new(half.x + margin, half.z + margin) }
}

/// The box of an object of `size` lying on `plane` at `xz` with `yaw`.
pub(crate) fn lying_box(plane: &Plane, xz: DVec2, yaw: f64, size: DVec3, lying: &Lying) -> OrientedBox {
    let plane_rot = DMat3::from_mat4(plane.world_from_plane);
    let turned = plane_rot * DMat3::from_rotation_y(yaw);
    let (rotation, lift) = match lying {
        Lying::Upright => (turned, size.y / 2.0),
        Lying::Resting { tilt, lift, .. } => (turned * *tilt, *lift),
    };
    let translation = plane.world_point(xz) + plane.normal() * lift;
    OrientedBox { rotation, translation, scale: size }
}

/// Share of `frames` that show the box: its centre projects inside the image, in front of
/// the camera, and the frame is within the config's distance, elevation, azimuth and
/// on-screen height ranges.
pub(crate) fn visible_fraction(scene: &Scene, frames: &[usize], b: &OrientedBox, cfg: &PlacementConfig) -> f64 {
    let seen = frames.iter().filter(|&&f| shows(scene, &scene.frames[f], b, cfg)).count();
    seen as f64 / frames.len().max(1) as f64
}

/// Whether `frame` shows the box as the config asks (see [`visible_fraction`]); the
/// on-screen height is measured only when a range is set.
fn shows(scene: &Scene, frame: &crate::scene::Frame, b: &OrientedBox, cfg: &PlacementConfig) -> bool {
    let camera_from_world = frame.world_from_camera.inverse();
    let p = camera_from_world.transform_point3(b.translation);
    let [near, far] = cfg.camera_distance_m;
    let centre_in = match frame.intrinsics.project(p) {
        Some(uv) => -p.z > 0.1 && uv.x >= 0.0 && uv.y >= 0.0 && uv.x < scene.width as f64 && uv.y < scene.height as f64,
        None => false,
    };
    if !(centre_in && (near..=far).contains(&p.length())) {
        return false;
    }
    let (azimuth, elevation) = b.viewpoint_of(frame.world_from_camera.transform_point3(DVec3::ZERO));
    let [lo, hi] = cfg.elevation_deg;
    if !((lo..=hi).contains(&elevation) && cfg.azimuth_within(azimuth)) {
        return false;
    }
    if cfg.screen_height == crate::config::ANY_SCREEN_HEIGHT {
        return true;
    }
    // The projected box's height (its corners in front of the camera).
    let ys: Vec<f64> =
        b.keypoints()[1..].iter().filter_map(|k| frame.intrinsics.project(camera_from_world.transform_point3(*k)).map(|uv| uv.y)).collect();
    let height = ys.iter().copied().fold(f64::NEG_INFINITY, f64::max) - ys.iter().copied().fold(f64::INFINITY, f64::min);
    let [lo, hi] = cfg.screen_height;
    ys.len() == 8 && (lo..=hi).contains(&(height / scene.height as f64))
}

pub(crate) struct PlacementRequest<'a> {
    pub scene: &'a Scene,
    pub frames: &'a [usize],
    pub meshes: &'a [MeshSummary],
    pub weights: &'a [f64],
    pub count: usize,
    pub config: &'a PlacementConfig,
}

/// Places up to `count` objects; fewer when the plane is full (a warning says so), at least one.
pub(crate) fn place(req: &PlacementRequest, rng: &mut ChaCha12Rng, warnings: &mut Vec<String>) -> Result<Vec<PlacedObject>> {
    let planes: Vec<(usize, &Plane)> =
        req.scene.planes.iter().enumerate().filter(|(_, p)| p.alignment == crate::scene::Alignment::Horizontal).collect();
    if planes.is_empty() {
        bail!("scene {:?} has no horizontal plane to place objects on", req.scene.name);
    }
    let mut placed: Vec<PlacedObject> = Vec::new();
    let mut footprints: Vec<(usize, Footprint)> = Vec::new();
    let cfg = req.config;
    for k in 0..req.count {
        // Mesh by weight, variant uniformly, size from the mesh or the prior.
        let mesh = pick_weighted(req.weights, rng);
        let asset = &req.meshes[mesh];
        let variant = (!asset.variants.is_empty()).then(|| rng.random_range(0..asset.variants.len()));
        let scale = match (cfg.size, category_length_prior(&asset.category)) {
            (SizeSource::Prior, Some((lo, hi))) => rng.random_range(lo..=hi) / asset.box_size.z,
            _ => 1.0,
        };
        let size = asset.box_size * scale;
        let lying = Lying::draw(cfg.poses, &asset.resting, scale, rng);
        match (0..cfg.max_attempts).find_map(|_| attempt(req, &planes, &footprints, size, &lying, rng)) {
            Some(Spot { plane, xz, world_box, footprint }) => {
                footprints.push((plane, footprint));
                let id = (placed.len() + 1) as u16;
                placed.push(PlacedObject { id, mesh, variant, plane, scale, lying, plane_xz: xz, world_box });
            }
            None => warnings.push(format!(
                "scene {:?}: object {} of {} could not be placed in {} attempts (plane full or out of view); the sequence has fewer objects",
                req.scene.name,
                k + 1,
                req.count,
                cfg.max_attempts
            )),
        }
    }
    if placed.is_empty() {
        bail!(
            "scene {:?}: no object could be placed on its planes in view of the cameras (placement.min_visible_fraction {}, camera_distance_m {:?}, elevation_deg {:?}, azimuth_deg {:?}, screen_height {:?}); {}",
            req.scene.name,
            cfg.min_visible_fraction,
            cfg.camera_distance_m,
            cfg.elevation_deg,
            cfg.azimuth_deg,
            cfg.screen_height,
            reach(req, &planes)
        );
    }
    Ok(placed)
}

/// How near the sequence's cameras come to its planes: each plane's range of camera heights
/// above it (an object on a plane is never nearer than the camera's height above it).
fn reach(req: &PlacementRequest, planes: &[(usize, &Plane)]) -> String {
    let heights: Vec<String> = planes
        .iter()
        .map(|(_, p)| {
            let (origin, normal) = (p.world_point(DVec2::ZERO), p.normal());
            let h: Vec<f64> = req
                .frames
                .iter()
                .map(|&f| (req.scene.frames[f].world_from_camera.transform_point3(DVec3::ZERO) - origin).dot(normal))
                .collect();
            let (lo, hi) = (h.iter().copied().fold(f64::INFINITY, f64::min), h.iter().copied().fold(f64::NEG_INFINITY, f64::max));
            format!("{lo:.2}–{hi:.2} m above plane {:?}", p.id)
        })
        .collect();
    format!("this sequence's cameras are {}, so no object on it is nearer than that height", heights.join(", "))
}

/// An index drawn with probability proportional to its weight.
fn pick_weighted(weights: &[f64], rng: &mut ChaCha12Rng) -> usize {
    let total: f64 = weights.iter().sum();
    let mut pick = rng.random::<f64>() * total;
    for (i, w) in weights.iter().enumerate() {
        if pick < *w {
            return i;
        }
        pick -= w;
    }
    weights.len() - 1
}

/// Where an object was placed: its plane, footprint centre, box (its yaw in it) and footprint.
struct Spot {
    plane: usize,
    xz: DVec2,
    world_box: OrientedBox,
    footprint: Footprint,
}

/// One try at placing an object of `size`: aimed through a random pixel of a random frame,
/// kept when its footprint lies inside the plane, clear of the others and of every camera,
/// and in view often enough.
fn attempt(
    req: &PlacementRequest,
    planes: &[(usize, &Plane)],
    taken: &[(usize, Footprint)],
    size: DVec3,
    lying: &Lying,
    rng: &mut ChaCha12Rng,
) -> Option<Spot> {
    let cfg = req.config;
    let (w, h) = (req.scene.width as f64, req.scene.height as f64);
    // Aim: a random frame of the sequence, a random pixel of the central region.
    let f = req.frames[rng.random_range(0..req.frames.len())];
    let frame = &req.scene.frames[f];
    let r = cfg.target_region;
    let uv = DVec2::new(w * (0.5 + r * (rng.random::<f64>() - 0.5)), h * (0.5 + r * (rng.random::<f64>() - 0.5)));
    let yaw = rng.random_range(0.0..std::f64::consts::TAU);
    let origin = frame.world_from_camera.transform_point3(DVec3::ZERO);
    let dir = frame.world_from_camera.transform_vector3(frame.intrinsics.ray(uv));
    // The first surface the ray meets: a plane's boundary, not its infinite extension (a
    // table top's plane passes over the floor everywhere else).
    let hits = planes.iter().filter_map(|(pi, p)| p.intersect_ray(origin, dir).map(|xz| (*pi, *p, xz)));
    let (pi, plane, xz) = hits.filter(|(_, p, xz)| p.bounds(*xz)).min_by(|a, b| {
        let da = (a.1.world_point(a.2) - origin).length();
        let db = (b.1.world_point(b.2) - origin).length();
        da.total_cmp(&db)
    })?;
    // Aimed from this frame: it must be a frame that shows it.
    let [near, far] = cfg.camera_distance_m;
    if !(near..=far).contains(&(plane.world_point(xz) - origin).length()) {
        return None;
    }
    let fp = footprint(xz, yaw, lying.half_extents(size), cfg.margin_m);
    if !plane.holds(&fp.corners()) || taken.iter().any(|(p, other)| *p == pi && other.overlaps(&fp)) {
        return None;
    }
    let world_box = lying_box(plane, xz, yaw, size, lying);
    // The camera must stay clear of the object in every frame.
    let clear = req.frames.iter().all(|&fi| {
        let eye = req.scene.frames[fi].world_from_camera.transform_point3(DVec3::ZERO);
        (eye - world_box.translation).length() > size.length() * 0.5 + 0.15
    });
    if !clear || visible_fraction(req.scene, req.frames, &world_box, cfg) < cfg.min_visible_fraction {
        return None;
    }
    Some(Spot { plane: pi, xz, world_box, footprint: fp })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn footprint_overlap() {
        let half = DVec3::new(0.05, 0.05, 0.15);
        let a = footprint(DVec2::ZERO, 0.0, half, 0.0);
        let b = footprint(DVec2::new(0.12, 0.0), 0.0, half, 0.0);
        let c = footprint(DVec2::new(0.09, 0.0), 0.0, half, 0.0);
        assert!(!a.overlaps(&b));
        assert!(a.overlaps(&c));
        // Rotated 90°: its long side now lies along x and reaches the other.
        let d = footprint(DVec2::new(0.19, 0.0), std::f64::consts::FRAC_PI_2, half, 0.0);
        assert!(a.overlaps(&d));
    }

    #[test]
    fn standing_box_rests_on_plane() {
        let plane = Plane {
            id: "p".into(),
            alignment: crate::scene::Alignment::Horizontal,
            world_from_plane: DMat4::from_translation(DVec3::new(0.0, -1.2, 0.0)),
            polygon: vec![],
            holes: vec![],
        };
        let b = lying_box(&plane, DVec2::new(0.3, -0.4), 0.7, DVec3::new(0.1, 0.12, 0.28), &Lying::Upright);
        let lowest = b.keypoints()[1..].iter().map(|p| p.y).fold(f64::INFINITY, f64::min);
        assert!((lowest + 1.2).abs() < 1e-12);
        // Its up axis is the plane normal; yaw turns +z toward +x.
        assert!((b.rotation * DVec3::Y - DVec3::Y).length() < 1e-12);
        let front = b.rotation * DVec3::Z;
        assert!((front - DVec3::new(0.7f64.sin(), 0.0, 0.7f64.cos())).length() < 1e-12);
        let fp = footprint(DVec2::new(0.3, -0.4), 0.7, DVec3::new(0.05, 0.06, 0.14), 0.0);
        assert!((fp.axes[1] - DVec2::new(front.x, front.z)).length() < 1e-12);
    }

    /// Every shoe kind, loaded from an OBJ the way a user's mesh is.
    fn shoe_kinds() -> Vec<crate::assets::MeshAsset> {
        use crate::assets::shoe_kinds::{obj_text, ShoeKind};
        let dir = tempfile::tempdir().unwrap();
        ShoeKind::ALL
            .iter()
            .map(|&kind| {
                let path = dir.path().join(format!("{kind:?}.obj"));
                std::fs::write(&path, obj_text(kind, |p| p)).unwrap();
                crate::assets::load_mesh(&path, &crate::config::MeshOverrides::default()).unwrap()
            })
            .collect()
    }

    #[test]
    fn resting_placements_touch_the_plane_and_stand_over_their_support() {
        use crate::geometry::polygon::{convex_polygon, inside_convex};
        use rand::SeedableRng;
        let meshes = shoe_kinds();
        let mut rng = ChaCha12Rng::seed_from_u64(7);
        let shares = PoseShares { upright: 0.5, resting: 0.5 };
        let mut resting = 0;
        for n in 0..1000 {
            let mesh = &meshes[n % meshes.len()];
            // A plane turned and moved at random, like an AR anchor.
            let turn = glam::DQuat::from_euler(
                glam::EulerRot::YXZ,
                rng.random::<f64>() * 6.0,
                rng.random::<f64>() - 0.5,
                rng.random::<f64>() - 0.5,
            );
            let plane = Plane {
                id: "p".into(),
                alignment: crate::scene::Alignment::Horizontal,
                world_from_plane: DMat4::from_rotation_translation(turn, DVec3::new(0.3, -1.1, 0.4)),
                polygon: vec![],
                holes: vec![],
            };
            let scale = rng.random_range(0.8..1.2);
            let lying = Lying::draw(shares, &mesh.resting, scale, &mut rng);
            resting += usize::from(lying != Lying::Upright);
            let xz = DVec2::new(rng.random_range(-1.0..1.0), rng.random_range(-1.0..1.0));
            let b = lying_box(&plane, xz, rng.random_range(0.0..std::f64::consts::TAU), mesh.box_size * scale, &lying);
            let world_from_object = DMat4::from_translation(b.translation) * DMat4::from_mat3(b.rotation * scale);
            let (origin, normal) = (plane.world_point(DVec2::ZERO), plane.normal());
            let height = |p: DVec3| (p - origin).dot(normal);
            let world: Vec<DVec3> = mesh.positions().map(|p| world_from_object.transform_point3(p.as_dvec3())).collect();
            let lowest = world.iter().map(|p| height(*p)).fold(f64::INFINITY, f64::min);
            assert!(lowest.abs() < 1e-6, "placement {n} ({lying:?}): lowest vertex {lowest} m from the plane");
            // The support polygon: the vertices within 1 mm of the plane, in plane coordinates.
            let u = DMat3::from_quat(turn) * DVec3::X;
            let v = normal.cross(u);
            let flat = |p: DVec3| DVec2::new((p - origin).dot(u), (p - origin).dot(v));
            let contact: Vec<DVec2> = world.iter().filter(|p| height(**p) < 1e-3).map(|p| flat(*p)).collect();
            let com = world_from_object.transform_point3(mesh.centre_of_mass);
            assert!(
                inside_convex(&convex_polygon(&contact), flat(com)),
                "placement {n} ({lying:?}) of {}: centre of mass {:?} outside the support polygon {:?}",
                mesh.path.display(),
                flat(com),
                convex_polygon(&contact)
            );
        }
        assert!((400..600).contains(&resting), "{resting} of 1000 resting with a 50 % share");
    }

    #[test]
    fn upright_only_draws_nothing_so_old_datasets_keep_their_bytes() {
        use rand::SeedableRng;
        let meshes = shoe_kinds();
        let mut a = ChaCha12Rng::seed_from_u64(3);
        let b = a.clone();
        assert_eq!(Lying::draw(PoseShares::default(), &meshes[0].resting, 1.0, &mut a), Lying::Upright);
        assert_eq!(a, b);
        // Every kind has more than one way to rest, its sole among them.
        for m in &meshes {
            assert!(m.resting.len() > 1 && m.resting.iter().any(|p| p.down.y < -0.99), "{}: {:?}", m.path.display(), m.resting);
        }
    }
}
