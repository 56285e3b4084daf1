//! Self-consistency of one frame's files and labels, each check recomputed from the
//! other files (never from the labels alone), and the EPnP round trip.

use super::{Flag, Reason};
use crate::conventions::{mat3_from_rows, mat4_from_rows, object_from_nocs, Intrinsics, OrientedBox};
use crate::geometry::{epnp, iou};
use crate::io::dataset_files::DatasetFiles;
use crate::io::{codec, layout};
use crate::products::labels::{FrameLabels, ObjectLabel};
use glam::{DVec2, DVec3};
use serde::Serialize;
use std::collections::HashMap;
use std::path::{Path, PathBuf};

/// Tolerances. Labels are f64 JSON, so pose arithmetic agrees to far below these; NOCS is
/// stored as half floats (about 0.1 mm on a shoe) and rasterized at pixel centres.
pub(crate) const KEYPOINT_3D_TOL: f64 = 1e-6;
pub(crate) const KEYPOINT_2D_TOL: f64 = 1e-3;
pub(crate) const HULL_TOL_PX: f64 = 0.01;
pub(crate) const NOCS_REPROJECTION_PX: f64 = 1.0;
pub(crate) const DEPTH_TOL_M: f64 = 1e-3;
/// Fraction of an object's mask pixels that must pass the NOCS and depth checks.
pub(crate) const NOCS_PASS_FRACTION: f64 = 0.99;
pub(crate) const EPNP_MIN_IOU: f64 = 0.99;

/// The files of one frame, found from the labels file they belong to.
#[derive(Clone, Debug)]
pub(crate) struct FramePaths {
    pub labels: PathBuf,
    pub dir: PathBuf,
    /// The sequence folder relative to the dataset, `/`-separated (as its records name files).
    pub rel_dir: String,
    /// The frame's file names (the RGB's is the one its labels name).
    pub names: layout::FrameFiles,
}

impl FramePaths {
    /// The frame whose labels are `labels`, in the dataset at `root`.
    pub(crate) fn from_labels(root: &Path, labels: PathBuf) -> Option<Self> {
        let names = layout::FrameFiles::of_labels(labels.file_name()?.to_str()?)?;
        let dir = labels.parent()?.to_path_buf();
        let rel_dir = dir.strip_prefix(root).ok()?.components().map(|c| c.as_os_str().to_string_lossy()).collect::<Vec<_>>().join("/");
        Some(Self { dir, rel_dir, labels, names })
    }
}

/// Per-object results of the geometric checks.
#[derive(Clone, Debug, Serialize)]
pub(crate) struct ObjectCheck {
    pub id: u16,
    pub pixels: u32,
    pub visibility: f64,
    pub truncated: bool,
    /// Fraction of mask pixels whose NOCS re-projects within 1 px.
    pub nocs_pass: f64,
    /// Fraction of mask pixels whose depth matches the NOCS point within 1 mm.
    pub depth_pass: f64,
    /// Mask pixels outside the projected box hull.
    pub outside_hull: u32,
    /// 3D IoU of the EPnP box from the labelled 2D keypoints (oracle scale) with the label.
    pub epnp_iou: Option<f64>,
}

pub(crate) struct FrameCheck {
    pub labels: Option<FrameLabels>,
    pub objects: Vec<ObjectCheck>,
    pub flags: Vec<Flag>,
}

pub(crate) fn camera_box(o: &ObjectLabel) -> OrientedBox {
    OrientedBox { rotation: mat3_from_rows(&o.rotation), translation: DVec3::from_array(o.translation), scale: DVec3::from_array(o.scale) }
}

fn max_diff<const N: usize>(a: &[[f64; N]], b: &[[f64; N]]) -> f64 {
    a.iter().zip(b).flat_map(|(x, y)| x.iter().zip(y).map(|(p, q)| (p - q).abs())).fold(0.0, |m, d| {
        if d.is_nan() {
            f64::INFINITY
        } else {
            m.max(d)
        }
    })
}

/// Convex hull (counter-clockwise in image coordinates seen with v down, monotone chain).
fn convex_hull(mut pts: Vec<DVec2>) -> Vec<DVec2> {
    pts.sort_by(|a, b| a.x.total_cmp(&b.x).then(a.y.total_cmp(&b.y)));
    let cross = |o: DVec2, a: DVec2, b: DVec2| (a - o).perp_dot(b - o);
    let mut hull: Vec<DVec2> = Vec::with_capacity(2 * pts.len());
    for pass in 0..2 {
        let start = hull.len();
        let iter: Box<dyn Iterator<Item = &DVec2>> = if pass == 0 { Box::new(pts.iter()) } else { Box::new(pts.iter().rev()) };
        for &p in iter {
            while hull.len() >= start + 2 && cross(hull[hull.len() - 2], hull[hull.len() - 1], p) <= 0.0 {
                hull.pop();
            }
            hull.push(p);
        }
        hull.pop();
    }
    hull
}

/// Signed distance of `p` inside the convex polygon `hull` (positive inside).
fn inside_distance(hull: &[DVec2], p: DVec2) -> f64 {
    let mut d = f64::INFINITY;
    for i in 0..hull.len() {
        let (a, b) = (hull[i], hull[(i + 1) % hull.len()]);
        let e = b - a;
        let len = e.length();
        if len > 0.0 {
            d = d.min(e.perp_dot(p - a) / len);
        }
    }
    d
}

/// The flags of one frame, each naming it.
struct Flags {
    frame: String,
    list: Vec<Flag>,
}

impl Flags {
    fn add(&mut self, object: Option<u16>, reason: Reason, detail: String) {
        self.list.push(Flag { frame: self.frame.clone(), object, reason, detail });
    }
}

/// A frame's per-pixel files, each `None` when it is missing or bad (and flagged).
struct Pixels {
    ids: Option<Vec<u16>>,
    nocs: Option<Vec<[f32; 3]>>,
    depth: Option<Vec<f32>>,
}

/// One id's pixels in the mask, counted here from the mask.
struct MaskStats {
    pixels: u32,
    bounds: [u32; 4],
    members: Vec<u32>,
}

/// What every object of a frame is checked against.
struct FrameFacts<'a> {
    k: Intrinsics,
    world_from_camera: glam::DMat4,
    size: (u32, u32),
    pixels: &'a Pixels,
    stats: &'a HashMap<u16, MaskStats>,
}

/// Each of the frame's files that the dataset's records list is as they say it was written:
/// a file gone is flagged where it is read (the labels, RGB, mask, NOCS, depth) or here (the
/// rest), a changed one here.
fn check_records(files: &FramePaths, records: &DatasetFiles, flags: &mut Flags) {
    let stem = files.names.labels.trim_end_matches(layout::LABELS_SUFFIX).to_string() + ".";
    let read_elsewhere =
        |rel: &str| rel.ends_with(layout::LABELS_SUFFIX) || rel.contains(".rgb.") || rel.ends_with(".mask.png") || rel.ends_with(".exr");
    for rel in records.in_folder(&files.rel_dir, &stem) {
        if let Err(e) = records.read(rel) {
            let missing = !records.path(rel).exists();
            if !missing {
                flags.add(None, Reason::FileChanged, format!("{e:#}"));
            } else if !read_elsewhere(rel) {
                flags.add(None, Reason::MissingFile, format!("{} is missing", records.path(rel).display()));
            }
        }
    }
}

/// Reads and checks one frame, its files against the dataset's `records` where it has them.
pub(crate) fn check_frame(files: &FramePaths, records: Option<&DatasetFiles>) -> FrameCheck {
    let mut flags = Flags { frame: files.labels.display().to_string(), list: Vec::new() };
    if let Some(records) = records {
        check_records(files, records, &mut flags);
    }
    if !files.labels.exists() {
        flags.add(None, Reason::MissingFile, format!("{} is missing (the dataset lists the frame)", files.labels.display()));
        return FrameCheck { labels: None, objects: vec![], flags: flags.list };
    }
    let labels: FrameLabels = match std::fs::read(&files.labels)
        .map_err(anyhow::Error::from)
        .and_then(|b| serde_json::from_slice(&b).map_err(anyhow::Error::from))
    {
        Ok(l) => l,
        Err(e) => {
            flags.add(None, Reason::BadFile, format!("{}: {e:#}", files.labels.display()));
            return FrameCheck { labels: None, objects: vec![], flags: flags.list };
        }
    };
    let pixels = load_pixels(files, &labels, &mut flags);
    let k = Intrinsics::from_matrix(&labels.camera.intrinsics);
    let world_from_camera = mat4_from_rows(&labels.camera.world_from_camera);
    if !k.is_valid() || !crate::conventions::is_rigid(&world_from_camera) {
        flags.add(None, Reason::NonFinite, "intrinsics or world_from_camera invalid (non-finite, skewed or not rigid)".into());
    }
    let seen = check_ids(&labels, &mut flags);
    let stats = pixels.ids.as_ref().map(|ids| mask_stats(ids, labels.image.width, &pixels, &seen, &mut flags)).unwrap_or_default();
    let facts = FrameFacts { k, world_from_camera, size: (labels.image.width, labels.image.height), pixels: &pixels, stats: &stats };
    let objects = labels.objects.iter().filter_map(|o| check_object(o, &facts, &mut flags)).collect();
    FrameCheck { labels: Some(labels), objects, flags: flags.list }
}

/// The RGB's size, and the mask, NOCS and depth: present, decodable, of the labelled size.
fn load_pixels(files: &FramePaths, labels: &FrameLabels, flags: &mut Flags) -> Pixels {
    let (w, h) = (labels.image.width, labels.image.height);
    let rgb = files.dir.join(&labels.image.file);
    match image::image_dimensions(&rgb) {
        Ok(dim) if dim == (w, h) => {}
        Ok(dim) => flags.add(None, Reason::SizeMismatch, format!("{} is {}×{}, labels say {w}×{h}", rgb.display(), dim.0, dim.1)),
        Err(e) => flags.add(None, if rgb.exists() { Reason::BadFile } else { Reason::MissingFile }, format!("{}: {e}", rgb.display())),
    }
    let ids =
        load(flags, files.dir.join(&files.names.mask), (w, h), |p| codec::read_mask(p).map(|(mw, mh, d)| (mw as usize, mh as usize, d)));
    let nocs = load(flags, files.dir.join(&files.names.nocs), (w, h), codec::read_nocs);
    let depth = load(flags, files.dir.join(&files.names.depth), (w, h), codec::read_depth);
    Pixels { ids, nocs, depth }
}

/// One per-pixel file: present, decodable, of the labelled size; flagged otherwise.
fn load<T>(
    flags: &mut Flags,
    path: PathBuf,
    size: (u32, u32),
    read: impl FnOnce(&Path) -> anyhow::Result<(usize, usize, Vec<T>)>,
) -> Option<Vec<T>> {
    if !path.exists() {
        flags.add(None, Reason::MissingFile, format!("{} is missing", path.display()));
        return None;
    }
    match read(&path) {
        Ok((fw, fh, data)) if (fw as u32, fh as u32) == size => Some(data),
        Ok((fw, fh, _)) => {
            flags.add(None, Reason::SizeMismatch, format!("{} is {fw}×{fh}, labels say {}×{}", path.display(), size.0, size.1));
            None
        }
        Err(e) => {
            flags.add(None, Reason::BadFile, format!("{e:#}"));
            None
        }
    }
}

/// Ids unique and non-zero; how often each appears.
fn check_ids(labels: &FrameLabels, flags: &mut Flags) -> HashMap<u16, usize> {
    let mut seen: HashMap<u16, usize> = HashMap::new();
    for o in &labels.objects {
        *seen.entry(o.id).or_default() += 1;
    }
    for (id, n) in &seen {
        if *id == 0 || *n > 1 {
            flags.add(Some(*id), Reason::DuplicateId, format!("id {id} appears {n} times (ids must be unique and non-zero)"));
        }
    }
    seen
}

/// Per id: its mask pixels; mask ids no label names and depth without mask are flagged.
fn mask_stats(ids: &[u16], w: u32, pixels: &Pixels, seen: &HashMap<u16, usize>, flags: &mut Flags) -> HashMap<u16, MaskStats> {
    let mut stats: HashMap<u16, MaskStats> = HashMap::new();
    for (i, &id) in ids.iter().enumerate() {
        if id == 0 {
            continue;
        }
        let (x, y) = ((i as u32) % w, (i as u32) / w);
        let s = stats.entry(id).or_insert(MaskStats { pixels: 0, bounds: [x, y, x, y], members: vec![] });
        s.pixels += 1;
        s.bounds = [s.bounds[0].min(x), s.bounds[1].min(y), s.bounds[2].max(x), s.bounds[3].max(y)];
        s.members.push(i as u32);
    }
    for id in stats.keys() {
        if !seen.contains_key(id) {
            flags.add(
                Some(*id),
                Reason::UnknownMaskId,
                format!("the mask has {} pixels of id {id}, which no label names", stats[id].pixels),
            );
        }
    }
    if let Some(depth) = &pixels.depth {
        let stray = ids.iter().zip(depth).filter(|(id, d)| (**id == 0) != (**d == 0.0)).count();
        if stray > 0 {
            flags.add(None, Reason::DepthVsMask, format!("{stray} pixels have depth without mask or mask without depth"));
        }
    }
    stats
}

/// Checks one object; `None` when its pose or keypoints are unusable (flagged).
fn check_object(o: &ObjectLabel, facts: &FrameFacts, flags: &mut Flags) -> Option<ObjectCheck> {
    let mut oflag = |reason: Reason, detail: String| flags.add(Some(o.id), reason, detail);
    let finite = o.rotation.iter().flatten().chain(&o.translation).chain(&o.scale).all(|v| v.is_finite())
        && o.keypoints_3d.iter().flatten().chain(o.keypoints_2d.iter().flatten()).all(|v| v.is_finite());
    if !finite || o.keypoints_3d.len() != 9 || o.keypoints_2d.len() != 9 || o.keypoints_normalized.len() != 9 {
        oflag(Reason::NonFinite, "pose or keypoints non-finite, or not 9 keypoints".into());
        return None;
    }
    let b = camera_box(o);
    let (kp3, kp2) = check_pose(o, &b, facts, &mut oflag);
    let mut check = ObjectCheck {
        id: o.id,
        pixels: o.pixels,
        visibility: o.visibility,
        truncated: o.truncated,
        nocs_pass: 1.0,
        depth_pass: 1.0,
        outside_hull: 0,
        epnp_iou: None,
    };
    if facts.pixels.ids.is_some() {
        check_mask(o, &b, facts, (&kp3, &kp2), &mut check, &mut oflag);
    }
    // EPnP round trip from the labelled 2D keypoints.
    let kp: [DVec2; 9] = std::array::from_fn(|i| DVec2::from_array(o.keypoints_2d[i]));
    let round_trip = epnp::solve_box(&kp, &facts.k)
        .and_then(|est| epnp::scale_from_oracle(&est, b.translation).map(|s| epnp::scaled(&est, s)))
        .map(|est| iou::iou(&est, &b));
    check.epnp_iou = round_trip;
    if !o.truncated && round_trip.is_none_or(|v| v < EPNP_MIN_IOU) {
        let iou = round_trip.map_or("none (unsolvable)".into(), |v| format!("{v:.4}"));
        oflag(Reason::EpnpRoundTrip, format!("EPnP from the labelled keypoints gives 3D IoU {iou} with the labelled box"));
    }
    Some(check)
}

/// The labelled keypoints, world pose, projected bounds and visibility against the labelled
/// camera-frame pose; the keypoints recomputed from it (3D, and projected).
fn check_pose(
    o: &ObjectLabel,
    b: &OrientedBox,
    facts: &FrameFacts,
    oflag: &mut impl FnMut(Reason, String),
) -> ([[f64; 3]; 9], Vec<[f64; 2]>) {
    let (k, (w, h)) = (facts.k, facts.size);
    let rot_err = (b.rotation.transpose() * b.rotation - glam::DMat3::IDENTITY).to_cols_array().iter().fold(0.0f64, |m, v| m.max(v.abs()));
    if rot_err > 1e-6 || b.rotation.determinant() < 0.0 || b.scale.min_element() <= 0.0 {
        oflag(Reason::KeypointsVsPose, format!("rotation not a rotation (‖RᵀR − I‖ = {rot_err:.2e}) or scale not positive"));
    }
    // Keypoints recomputed from the pose, then projected with K. DESIGN.md's projection and
    // normalized points are typed out again here on purpose: an independent re-derivation of
    // `conventions`, so a wrong convention there cannot pass its own check.
    let kp3 = b.keypoints().map(|p| p.to_array());
    let d3 = max_diff(&kp3, &o.keypoints_3d);
    let kp2: Vec<[f64; 2]> = kp3.iter().map(|p| [k.cx + k.fx * p[0] / -p[2], k.cy - k.fy * p[1] / -p[2]]).collect();
    let d2 = max_diff(&kp2, &o.keypoints_2d);
    let kpn: Vec<[f64; 3]> = kp2.iter().zip(&kp3).map(|(uv, p)| [uv[0] / w as f64, uv[1] / h as f64, -p[2]]).collect();
    let dn = max_diff(&kpn, &o.keypoints_normalized);
    if d3 > KEYPOINT_3D_TOL || d2 > KEYPOINT_2D_TOL || dn > KEYPOINT_3D_TOL {
        oflag(
            Reason::KeypointsVsPose,
            format!(
                "keypoints disagree with rotation/translation/scale and K: 3D by {d3:.3e} m, 2D by {d2:.3e} px, normalized by {dn:.3e}"
            ),
        );
    }
    let world = b.transformed(&facts.world_from_camera);
    let dw = max_diff(&[world.translation.to_array()], &[o.world_translation])
        .max(max_diff(&crate::conventions::mat3_to_rows(&world.rotation), &o.world_rotation));
    if dw > KEYPOINT_3D_TOL {
        oflag(Reason::WorldVsCamera, format!("world pose ≠ world_from_camera · camera pose (by {dw:.3e})"));
    }
    let (mut u0, mut v0, mut u1, mut v1) = (f64::INFINITY, f64::INFINITY, f64::NEG_INFINITY, f64::NEG_INFINITY);
    for p in &kp2[1..] {
        (u0, v0, u1, v1) = (u0.min(p[0]), v0.min(p[1]), u1.max(p[0]), v1.max(p[1]));
    }
    let dp = max_diff(&[[u0, v0, u1, v1]], &[o.bbox_projected]);
    if dp > KEYPOINT_2D_TOL {
        oflag(Reason::KeypointsVsPose, format!("bbox_projected is off the projected vertices by {dp:.3e} px"));
    }
    if !(0.0..=1.0).contains(&o.visibility) || (o.pixels == 0) != (o.visibility == 0.0) {
        oflag(Reason::Visibility, format!("visibility {} with {} pixels", o.visibility, o.pixels));
    }
    (kp3, kp2)
}

/// The mask against the labels: pixel count and bounds, pixels inside the projected box,
/// NOCS re-projected through the pose onto each pixel, depth against the NOCS point.
fn check_mask(
    o: &ObjectLabel,
    b: &OrientedBox,
    facts: &FrameFacts,
    (kp3, kp2): (&[[f64; 3]; 9], &[[f64; 2]]),
    check: &mut ObjectCheck,
    oflag: &mut impl FnMut(Reason, String),
) {
    let s = facts.stats.get(&o.id);
    let pixels = s.map(|s| s.pixels).unwrap_or(0);
    let bbox = s.map(|s| [s.bounds[0] as f64, s.bounds[1] as f64, s.bounds[2] as f64 + 1.0, s.bounds[3] as f64 + 1.0]).unwrap_or([0.0; 4]);
    if pixels != o.pixels || (pixels > 0 && bbox != o.bbox_mask) {
        oflag(Reason::MaskVsLabels, format!("mask has {pixels} pixels in {bbox:?}, labels say {} in {:?}", o.pixels, o.bbox_mask));
    }
    let Some(s) = s else { return };
    let w = facts.size.0;
    let centre = |i: u32| DVec2::new((i % w) as f64 + 0.5, (i / w) as f64 + 0.5);
    if kp3[1..].iter().all(|p| p[2] < 0.0) {
        let hull = convex_hull(kp2[1..].iter().map(|p| DVec2::from_array(*p)).collect());
        let outside = s.members.iter().filter(|&&i| inside_distance(&hull, centre(i)) < -HULL_TOL_PX).count() as u32;
        check.outside_hull = outside;
        if outside > 0 {
            oflag(Reason::MaskOutsideBox, format!("{outside} of {} mask pixels lie outside the projected box", s.pixels));
        }
    }
    let (Some(nocs), Some(depth)) = (&facts.pixels.nocs, &facts.pixels.depth) else { return };
    let (mut reproj_ok, mut depth_ok) = (0u32, 0u32);
    for &i in &s.members {
        let n = nocs[i as usize];
        let p = b.rotation * object_from_nocs(DVec3::new(n[0] as f64, n[1] as f64, n[2] as f64), b.scale) + b.translation;
        if facts.k.project(p).is_some_and(|uv| (uv - centre(i)).length() <= NOCS_REPROJECTION_PX) {
            reproj_ok += 1;
        }
        if ((-p.z) - depth[i as usize] as f64).abs() <= DEPTH_TOL_M {
            depth_ok += 1;
        }
    }
    check.nocs_pass = reproj_ok as f64 / s.pixels as f64;
    check.depth_pass = depth_ok as f64 / s.pixels as f64;
    if check.nocs_pass < NOCS_PASS_FRACTION {
        let share = 100.0 * check.nocs_pass;
        oflag(
            Reason::NocsReprojection,
            format!("only {share:.1} % of mask pixels re-project from NOCS through the pose within {NOCS_REPROJECTION_PX} px"),
        );
    }
    if check.depth_pass < NOCS_PASS_FRACTION {
        let (share, mm) = (100.0 * check.depth_pass, DEPTH_TOL_M * 1e3);
        oflag(Reason::DepthVsNocs, format!("only {share:.1} % of mask pixels have depth within {mm} mm of their NOCS point"));
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn hull_and_inside_distance() {
        let pts = vec![DVec2::new(0.0, 0.0), DVec2::new(2.0, 0.0), DVec2::new(2.0, 2.0), DVec2::new(0.0, 2.0), DVec2::new(1.0, 1.0)];
        let hull = convex_hull(pts);
        assert_eq!(hull.len(), 4);
        assert!((inside_distance(&hull, DVec2::new(1.0, 1.0)) - 1.0).abs() < 1e-12);
        assert!((inside_distance(&hull, DVec2::new(3.0, 1.0)) + 1.0).abs() < 1e-12);
    }
}
