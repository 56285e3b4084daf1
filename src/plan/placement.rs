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
    /// The id of the other shoe of its pair, when it is one of a pair.
    pub pair: Option<u16>,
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

    /// A resting pose on a side (its down within 45° of ±x), drawn by probability; else any
    /// pose more than 30° from the sole; none when the mesh has neither.
    pub(crate) fn on_a_side(resting: &[RestingPose], scale: f64, rng: &mut ChaCha12Rng) -> Option<Lying> {
        let on_side = |p: &RestingPose| p.down.x.abs() > 45f64.to_radians().cos();
        let off_sole = |p: &RestingPose| p.down.dot(DVec3::NEG_Y) < 30f64.to_radians().cos();
        let weights_of = |keep: &dyn Fn(&RestingPose) -> bool| -> Vec<f64> {
            resting.iter().map(|p| if keep(p) { p.probability } else { 0.0 }).collect()
        };
        let mut weights = weights_of(&on_side);
        if weights.iter().sum::<f64>() <= 0.0 {
            weights = weights_of(&off_sole);
        }
        if weights.iter().sum::<f64>() <= 0.0 {
            return None;
        }
        let index = pick_weighted(&weights, rng);
        let pose = &resting[index];
        Some(Lying::Resting { index, tilt: pose.rotation(), lift: pose.depth * scale })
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
    let [near, far] = cfg.distance();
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

/// Places up to `count` objects; fewer when the plane is full (a warning says so), at least
/// one. Objects come one at a time or as a pair (`placement.pairs`); in a clustered sequence
/// (`placement.clusters`) each one after the first stands against one placed before it.
pub(crate) fn place(req: &PlacementRequest, rng: &mut ChaCha12Rng, warnings: &mut Vec<String>) -> Result<Vec<PlacedObject>> {
    let planes = horizontal(req.scene);
    if planes.is_empty() {
        bail!("scene {:?} has no horizontal plane to place objects on", req.scene.name);
    }
    let mut placed: Vec<PlacedObject> = Vec::new();
    let mut footprints: Vec<(usize, Footprint)> = Vec::new();
    let cfg = req.config;
    // Drawn only where clusters are asked for, so that other configs keep their placements.
    let clustered = !cfg.clusters.is_off() && rng.random::<f64>() < cfg.clusters.share;
    let mut k = 0;
    while k < req.count {
        let group = draw_group(req, req.count - k, rng);
        let near = clustered.then_some(placed.as_slice());
        match (0..cfg.max_attempts).find_map(|_| attempt(req, &planes, &footprints, &group, near, rng)) {
            Some(spots) => {
                let first = (placed.len() + 1) as u16;
                for (m, spot) in group.iter().zip(spots) {
                    footprints.push((spot.plane, spot.footprint));
                    let id = (placed.len() + 1) as u16;
                    let pair = (group.len() == 2).then(|| if id == first { first + 1 } else { first });
                    let (mesh, variant, scale, lying) = (m.mesh, m.variant, m.scale, m.lying);
                    placed.push(PlacedObject {
                        id,
                        mesh,
                        variant,
                        plane: spot.plane,
                        scale,
                        lying,
                        plane_xz: spot.xz,
                        world_box: spot.world_box,
                        pair,
                    });
                }
            }
            None => warnings.push(format!(
                "scene {:?}: {} of {} could not be placed in {} attempts (plane full or out of view); the sequence has fewer objects",
                req.scene.name,
                if group.len() == 2 { format!("the pair of objects {} and {}", k + 1, k + 2) } else { format!("object {}", k + 1) },
                req.count,
                cfg.max_attempts
            )),
        }
        k += group.len();
    }
    if placed.is_empty() {
        bail!(
            "scene {:?}: no object could be placed on its planes in view of the cameras (placement.min_visible_fraction {}, camera_distance_m {:?}, elevation_deg {:?}, azimuth_deg {:?}, screen_height {:?}); {}",
            req.scene.name,
            cfg.min_visible_fraction,
            cfg.distance(),
            cfg.elevation_deg,
            cfg.azimuth_deg,
            cfg.screen_height,
            reach(req, &planes)
        );
    }
    Ok(placed)
}

/// One object of a group placed in one go, where it stands in the group's frame: `at` (x
/// toward the group's left, its canonical +x; y along its heading) and `turn` (its yaw past
/// the group's heading).
#[derive(Clone, Copy)]
struct Member {
    mesh: usize,
    variant: Option<usize>,
    scale: f64,
    size: DVec3,
    lying: Lying,
    at: DVec2,
    turn: f64,
}

/// The next object to place, or a pair (the mesh and its mirror image, the same size and
/// variant, side by side) when pairs are asked for and `left` allows two.
fn draw_group(req: &PlacementRequest, left: usize, rng: &mut ChaCha12Rng) -> Vec<Member> {
    let cfg = req.config;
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
    let one = Member { mesh, variant, scale, size, lying, at: DVec2::ZERO, turn: 0.0 };
    let p = &cfg.pairs;
    let Some(twin) = asset.twin.filter(|_| !p.is_off() && left >= 2 && rng.random::<f64>() < p.share) else { return vec![one] };
    let mut members = [one, Member { mesh: twin, lying: Lying::draw(cfg.poses, &req.meshes[twin].resting, scale, rng), ..one }];
    if rng.random::<f64>() < p.lying {
        let kicked = rng.random_range(0..2);
        let m = &mut members[kicked];
        m.lying = Lying::on_a_side(&req.meshes[m.mesh].resting, scale, rng).unwrap_or(m.lying);
    }
    // The original stands on its own foot's side (either, when its foot is not known).
    let original_left = match asset.foot {
        Some(foot) => foot == crate::config::Foot::Left,
        None => rng.random::<bool>(),
    };
    let [gap, toe_out] = [crate::rng::in_range(rng, p.gap_m), crate::rng::in_range(rng, p.toe_out_deg).to_radians()];
    let stagger = rng.random_range(-p.stagger_m..=p.stagger_m);
    let [left_shoe, right_shoe] = if original_left { [0, 1] } else { [1, 0] };
    (members[left_shoe].turn, members[right_shoe].turn) = (toe_out, -toe_out);
    // Apart by the least distance at which their footprints (margins and all) clear, toes
    // turned out and one ahead, then the gap.
    let mut spread = |d: f64| {
        members[left_shoe].at = DVec2::new(d / 2.0, stagger / 2.0);
        members[right_shoe].at = DVec2::new(-d / 2.0, -stagger / 2.0);
        let [a, b] = members.map(|m| footprint(m.at, m.turn, m.lying.half_extents(m.size), cfg.margin_m));
        !a.overlaps(&b)
    };
    let touching = (0..400).map(|i| i as f64 * 0.002).find(|&d| spread(d)).unwrap_or(0.8);
    spread(touching + gap);
    members.into()
}

/// The distance ranges a sequence over `frames` of `scene` tries, nearest first: the config's
/// own, or where it leaves it out, from `NEAR_MIN_M` to `NEAR_BAND_M` past the median over the
/// frames of the nearest point of a horizontal plane (within its boundary) the frame shows
/// through the central `target_region` of its image, then that band doubled while it stays
/// under `FARTHEST_M`, then `FARTHEST_M`: as close as objects fit (a camera walking a corridor
/// keeps nothing that near in view for long).
pub(crate) fn distance_ranges(config: &PlacementConfig, scene: &Scene, frames: &[usize]) -> Vec<PlacementConfig> {
    use crate::config::{FARTHEST_M, NEAR_BAND_M, NEAR_MIN_M};
    let with = |range: [f64; 2]| PlacementConfig { camera_distance_m: Some(range), ..config.clone() };
    if let Some(range) = config.camera_distance_m {
        return vec![with(range)];
    }
    let mut nearest = nearest_shown(config, scene, frames);
    nearest.sort_by(f64::total_cmp);
    let Some(&median) = nearest.get(nearest.len() / 2) else { return vec![with([NEAR_MIN_M, FARTHEST_M])] };
    let mut ranges = Vec::new();
    let mut band = NEAR_BAND_M;
    while median + band < FARTHEST_M {
        ranges.push(with([NEAR_MIN_M, (median + band).max(NEAR_MIN_M + NEAR_BAND_M)]));
        band *= 2.0;
    }
    ranges.push(with([NEAR_MIN_M, FARTHEST_M.max(median + NEAR_BAND_M)]));
    ranges
}

/// Per frame of `frames`, the distance to the nearest point of a horizontal plane (within its
/// boundary) seen through a grid of pixels over the image's central `target_region`.
fn nearest_shown(config: &PlacementConfig, scene: &Scene, frames: &[usize]) -> Vec<f64> {
    const GRID: usize = 9;
    let planes = horizontal(scene);
    let (w, h, r) = (scene.width as f64, scene.height as f64, config.target_region);
    let at = |k: usize| 0.5 + r * ((k as f64 + 0.5) / GRID as f64 - 0.5);
    frames
        .iter()
        .filter_map(|&f| {
            let frame = &scene.frames[f];
            let origin = frame.world_from_camera.transform_point3(DVec3::ZERO);
            let pixels = (0..GRID * GRID).map(|i| DVec2::new(w * at(i % GRID), h * at(i / GRID)));
            let distances = pixels.filter_map(|uv| {
                let dir = frame.world_from_camera.transform_vector3(frame.intrinsics.ray(uv));
                first_hit(&planes, origin, dir).map(|hit| hit.3)
            });
            distances.min_by(f64::total_cmp)
        })
        .collect()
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

/// An index drawn with probability proportional to its weight (never one of weight 0: a
/// mirror image is drawn only with its original).
fn pick_weighted(weights: &[f64], rng: &mut ChaCha12Rng) -> usize {
    let total: f64 = weights.iter().sum();
    let mut pick = rng.random::<f64>() * total;
    for (i, w) in weights.iter().enumerate() {
        if pick < *w {
            return i;
        }
        pick -= w;
    }
    weights.iter().rposition(|&w| w > 0.0).unwrap_or(weights.len() - 1)
}

/// Where an object was placed: its plane, footprint centre, box (its yaw in it) and footprint.
struct Spot {
    plane: usize,
    xz: DVec2,
    world_box: OrientedBox,
    footprint: Footprint,
}

/// Where a group goes in one try: its plane, its centre there and its heading.
type Aim<'p> = (usize, &'p Plane, DVec2, f64);

/// One try at placing `group`: aimed through a random pixel of a random frame, or (`near`:
/// the cluster so far, in a clustered sequence) against one of the objects placed before;
/// kept when every member's footprint lies inside the plane, clear of the others and of
/// every camera, and the member is in view often enough.
fn attempt(
    req: &PlacementRequest,
    planes: &[(usize, &Plane)],
    taken: &[(usize, Footprint)],
    group: &[Member],
    near: Option<&[PlacedObject]>,
    rng: &mut ChaCha12Rng,
) -> Option<Vec<Spot>> {
    let (pi, plane, centre, heading) = match near {
        Some(cluster) if !cluster.is_empty() => against(req, planes, taken, group, cluster, rng)?,
        _ => aim(req, planes, rng)?,
    };
    let mut spots: Vec<Spot> = Vec::with_capacity(group.len());
    for m in group {
        let (xz, yaw) = member_spot(centre, heading, m);
        let fp = footprint(xz, yaw, m.lying.half_extents(m.size), margin(req.config, near.is_some()));
        let apart = |other: &Footprint| !other.overlaps(&fp);
        if !plane.holds(&fp.corners())
            || !taken.iter().all(|(p, other)| *p != pi || apart(other))
            || !spots.iter().all(|s| apart(&s.footprint))
        {
            return None;
        }
        let world_box = lying_box(plane, xz, yaw, m.size, &m.lying);
        // The camera must stay clear of the object in every frame.
        let clear = req.frames.iter().all(|&fi| {
            let eye = req.scene.frames[fi].world_from_camera.transform_point3(DVec3::ZERO);
            (eye - world_box.translation).length() > m.size.length() * 0.5 + 0.15
        });
        if !clear || visible_fraction(req.scene, req.frames, &world_box, req.config) < req.config.min_visible_fraction {
            return None;
        }
        spots.push(Spot { plane: pi, xz, world_box, footprint: fp });
    }
    Some(spots)
}

/// The gap footprints keep: `placement.margin_m`, but none against a cluster (which keeps
/// `clusters.gap_m` from the object it stands against instead).
fn margin(cfg: &PlacementConfig, in_cluster: bool) -> f64 {
    if in_cluster {
        0.0
    } else {
        cfg.margin_m
    }
}

/// A member's footprint centre and yaw where its group stands at `centre` with `heading`.
fn member_spot(centre: DVec2, heading: f64, m: &Member) -> (DVec2, f64) {
    let (s, c) = heading.sin_cos();
    (centre + DVec2::new(c, -s) * m.at.x + DVec2::new(s, c) * m.at.y, heading + m.turn)
}

/// A random frame's ray through a random pixel of the image's central region, to the first
/// plane it meets within that plane's boundary, with a random heading; none when that point
/// is outside the distances the config allows from the frame it was aimed from.
fn aim<'p>(req: &PlacementRequest, planes: &[(usize, &'p Plane)], rng: &mut ChaCha12Rng) -> Option<Aim<'p>> {
    let cfg = req.config;
    let (w, h) = (req.scene.width as f64, req.scene.height as f64);
    let f = req.frames[rng.random_range(0..req.frames.len())];
    let frame = &req.scene.frames[f];
    let r = cfg.target_region;
    let uv = DVec2::new(w * (0.5 + r * (rng.random::<f64>() - 0.5)), h * (0.5 + r * (rng.random::<f64>() - 0.5)));
    let heading = rng.random_range(0.0..std::f64::consts::TAU);
    let origin = frame.world_from_camera.transform_point3(DVec3::ZERO);
    let dir = frame.world_from_camera.transform_vector3(frame.intrinsics.ray(uv));
    let (pi, plane, xz, distance) = first_hit(planes, origin, dir)?;
    // Aimed from this frame: it must be a frame that shows it.
    let [near, far] = cfg.distance();
    (near..=far).contains(&distance).then_some((pi, plane, xz, heading))
}

/// The first surface a ray meets: the nearest plane it crosses within that plane's boundary,
/// not its infinite extension (a table top's plane passes over the floor everywhere else);
/// the plane, where on it (x, z), and how far from `origin`.
fn first_hit<'p>(planes: &[(usize, &'p Plane)], origin: DVec3, dir: DVec3) -> Option<(usize, &'p Plane, DVec2, f64)> {
    let hits = planes.iter().filter_map(|&(pi, p)| p.intersect_ray(origin, dir).filter(|xz| p.bounds(*xz)).map(|xz| (pi, p, xz)));
    hits.map(|(pi, p, xz)| (pi, p, xz, (p.world_point(xz) - origin).length())).min_by(|a, b| a.3.total_cmp(&b.3))
}

/// The scene's horizontal planes with their indices: where objects are placed.
fn horizontal(scene: &Scene) -> Vec<(usize, &Plane)> {
    scene.planes.iter().enumerate().filter(|(_, p)| p.alignment == crate::scene::Alignment::Horizontal).collect()
}

/// A spot against a random object of the cluster: behind it on the line of sight from the
/// sequence's mean camera direction, set off sideways by `clusters.offset` of its width (with
/// the chance `clusters.occluded`), else beside it across that line; moved out along the way
/// until the group's footprints clear every other, then `clusters.gap_m` further.
fn against<'p>(
    req: &PlacementRequest,
    planes: &[(usize, &'p Plane)],
    taken: &[(usize, Footprint)],
    group: &[Member],
    cluster: &[PlacedObject],
    rng: &mut ChaCha12Rng,
) -> Option<Aim<'p>> {
    let c = &req.config.clusters;
    let front = &cluster[rng.random_range(0..cluster.len())];
    let &(pi, plane) = planes.iter().find(|(i, _)| *i == front.plane)?;
    // The line of sight along the plane from the camera's mean direction over the sequence
    // (from a random frame where the cameras stand all around, as on an orbit).
    let away = |f: usize| {
        let eye = plane.local_xz(req.scene.frames[f].world_from_camera.transform_point3(DVec3::ZERO));
        (front.plane_xz - eye).try_normalize().unwrap_or(DVec2::ZERO)
    };
    let mean = req.frames.iter().map(|&f| away(f)).sum::<DVec2>() / req.frames.len() as f64;
    let f = req.frames[rng.random_range(0..req.frames.len())];
    let sight = if mean.length() > 0.5 { mean.normalize() } else { away(f).try_normalize()? };
    let across = sight.perp() * if rng.random::<bool>() { 1.0 } else { -1.0 };
    let hidden = rng.random::<f64>() < c.occluded;
    let offset = crate::rng::in_range(rng, c.offset);
    let (heading, gap) = (rng.random_range(0.0..std::f64::consts::TAU), crate::rng::in_range(rng, c.gap_m));
    let front_fp = taken.iter().find(|(p, fp)| *p == pi && fp.centre == front.plane_xz)?.1;
    // Half the front object's width across the line of sight.
    let half_across = front_fp.half.x * front_fp.axes[0].dot(across).abs() + front_fp.half.y * front_fp.axes[1].dot(across).abs();
    let (start, out) = if hidden { (front.plane_xz + across * offset * 2.0 * half_across, sight) } else { (front.plane_xz, across) };
    let clears = |centre: DVec2| {
        group.iter().all(|m| {
            let (xz, yaw) = member_spot(centre, heading, m);
            let fp = footprint(xz, yaw, m.lying.half_extents(m.size), 0.0);
            taken.iter().all(|(p, other)| *p != pi || !other.overlaps(&fp))
        })
    };
    let step = (0..200).map(|i| i as f64 * 0.005).find(|&t| clears(start + out * t))?;
    Some((pi, plane, start + out * (step + gap), heading))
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
    fn a_pair_is_the_mesh_and_its_mirror_left_on_the_left_toes_out_and_just_apart() {
        use crate::config::{Foot, MeshOverrides};
        use rand::SeedableRng;
        let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR"));
        let scene = Scene::load(&root.join("scenes/procedural-floor")).unwrap();
        let overrides = MeshOverrides { foot: Some(Foot::Right), ..Default::default() };
        let mut scan = crate::assets::catalog::summarize(&root.join("meshes/procedural-shoe/shoe.obj"), &overrides, true, None).unwrap();
        let mut twin = scan.mirrored("shoe-mirrored".into());
        (scan.twin, twin.twin, twin.weight) = (Some(1), Some(0), 0.0);
        let meshes = [scan, twin];
        let mut config = PlacementConfig::default();
        (config.pairs.share, config.pairs.lying) = (1.0, 0.5);
        let req = PlacementRequest { scene: &scene, frames: &[0], meshes: &meshes, weights: &[1.0, 0.0], count: 2, config: &config };
        let mut rng = ChaCha12Rng::seed_from_u64(9);
        let mut kicked = 0;
        for _ in 0..200 {
            let group = draw_group(&req, 2, &mut rng);
            let [a, b] = [group[0], group[1]];
            let (left, right) = if a.at.x > 0.0 { (a, b) } else { (b, a) };
            assert_eq!((meshes[left.mesh].foot, meshes[right.mesh].foot), (Some(Foot::Left), Some(Foot::Right)));
            assert_eq!((meshes[left.mesh].mirrored, left.scale, left.variant), (true, right.scale, right.variant));
            // Toes turned out (yaw turns +z toward +x, the shoe's left) by the same angle.
            assert!(left.turn >= 0.0 && left.turn <= 15f64.to_radians() + 1e-12 && right.turn == -left.turn, "{}", left.turn);
            assert!((left.at.y + right.at.y).abs() < 1e-12 && left.at.y.abs() <= config.pairs.stagger_m / 2.0 + 1e-12);
            // Their footprints (margins and all) clear each other; each 42 mm nearer (more than
            // the widest gap, 80 mm, and a 2 mm step of the search) they would not.
            let fp = |m: &Member, closer: f64| {
                footprint(m.at - DVec2::new(closer * m.at.x.signum(), 0.0), m.turn, m.lying.half_extents(m.size), config.margin_m)
            };
            assert!(!fp(&left, 0.0).overlaps(&fp(&right, 0.0)));
            assert!(fp(&left, 0.042).overlaps(&fp(&right, 0.042)), "{:.3} m apart", left.at.x - right.at.x);
            kicked += usize::from(a.lying != Lying::Upright || b.lying != Lying::Upright);
        }
        assert!((70..130).contains(&kicked), "{kicked} of 200 pairs with a shoe on its side at a 50 % share");
        assert_eq!(draw_group(&req, 1, &mut rng).len(), 1, "one object left: no pair");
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
