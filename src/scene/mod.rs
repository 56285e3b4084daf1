//! A scene is one recorded AR session: frames (image, timestamp, intrinsics, pose),
//! detected planes and a light estimate per frame. Native format: `scenes/<name>/scene.json`
//! (documented in README.md) with the frame images beside it.

pub(crate) mod objectron;

use crate::conventions::{is_rigid, mat4_from_rows, orthonormalized, Intrinsics};
use crate::geometry::polygon::{point_in_polygon, signed_area};
use anyhow::{bail, Context, Result};
use glam::{DMat4, DVec2, DVec3};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

pub(crate) const SCENE_FILE: &str = "scene.json";

/// Where scene writers (`make-assets`, `import-objectron`) store frame `index`'s image,
/// relative to the scene folder.
pub(crate) fn frame_image_name(index: usize, extension: &str) -> String {
    format!("frames/{index:06}.{extension}")
}
/// The scene format written now: 2 added the real objects standing on the planes (planes'
/// `holes`, the scene's `obstacles`).
pub(crate) const SCENE_FORMAT: &str = "arsynth-scene/2";
/// The formats read: every earlier one too (format 1 scenes have neither).
const SCENE_FORMATS_READ: [&str; 2] = ["arsynth-scene/1", SCENE_FORMAT];

/// `scene.json` as stored.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct SceneFile {
    pub format: String,
    pub name: String,
    /// Free text: where the session came from, licences of its images.
    #[serde(default)]
    pub source: String,
    pub frames: Vec<FrameRecord>,
    pub planes: Vec<PlaneRecord>,
    /// Optional equirectangular HDR environment (EXR) recorded with the session, relative to
    /// the scene folder: reflections, and the lights of frames without SH.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub environment: Option<String>,
    /// How the device was held while capturing, where the capture records it: `portrait` or
    /// `landscape` (Objectron's `camera/orientation`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub orientation: Option<Orientation>,
    /// Real objects standing in the scene (as `import-capture` finds them): what may hide
    /// objects placed behind them.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub obstacles: Vec<ObstacleRecord>,
}

/// A real object as a prism: its footprint polygon in world (x, z), from `base_y` up to
/// `top_y` (world heights, metres).
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct ObstacleRecord {
    pub footprint: Vec<[f64; 2]>,
    pub base_y: f64,
    pub top_y: f64,
}

/// A real object of the scene, checked (see [`ObstacleRecord`]).
#[derive(Clone, Debug)]
pub(crate) struct Obstacle {
    pub footprint: Vec<DVec2>,
    pub base_y: f64,
    pub top_y: f64,
}

impl Obstacle {
    fn resolve(r: &ObstacleRecord) -> Result<Obstacle> {
        let footprint: Vec<DVec2> = r.footprint.iter().map(|v| DVec2::new(v[0], v[1])).collect();
        if footprint.len() < 3 || !footprint.iter().all(|v| v.is_finite()) || signed_area(&footprint).abs() < 1e-9 {
            bail!("footprint needs at least 3 finite points and an area");
        }
        if !(r.base_y.is_finite() && r.top_y.is_finite() && r.top_y > r.base_y) {
            bail!("base_y {} and top_y {} must be finite with top_y above base_y", r.base_y, r.top_y);
        }
        Ok(Obstacle { footprint, base_y: r.base_y, top_y: r.top_y })
    }

    /// The prism as a closed triangle mesh in world coordinates: its sides and its caps.
    pub(crate) fn mesh(&self) -> (Vec<DVec3>, Vec<[u32; 3]>) {
        let n = self.footprint.len() as u32;
        let ring = |y: f64| self.footprint.iter().map(move |v| DVec3::new(v.x, y, v.y));
        let corners: Vec<DVec3> = ring(self.base_y).chain(ring(self.top_y)).collect();
        let mut triangles: Vec<[u32; 3]> = (0..n).flat_map(|i| [[i, (i + 1) % n, n + i], [(i + 1) % n, n + (i + 1) % n, n + i]]).collect();
        let flat: Vec<f64> = self.footprint.iter().flat_map(|v| [v.x, v.y]).collect();
        let caps = earcutr::earcut(&flat, &[], 2).unwrap_or_default();
        for t in caps.chunks_exact(3) {
            let (a, b, c) = (t[0] as u32, t[1] as u32, t[2] as u32);
            triangles.push([a, b, c]);
            triangles.push([n + a, n + b, n + c]);
        }
        (corners, triangles)
    }
}

/// How the device was held (ARKit's sensor is landscape; a portrait capture turns its images).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub(crate) enum Orientation {
    Portrait,
    Landscape,
}

impl Orientation {
    /// Objectron's word for it.
    pub(crate) fn name(self) -> &'static str {
        match self {
            Orientation::Portrait => "portrait",
            Orientation::Landscape => "landscape",
        }
    }
}

#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct FrameRecord {
    /// Path of the frame image, relative to the scene folder.
    pub image: String,
    /// Seconds since the session started.
    pub timestamp: f64,
    /// Row-major K in pixels of the stored image.
    pub intrinsics: [[f64; 3]; 3],
    /// Row-major 4×4 `world_from_camera` (camera looks along −z, y up).
    pub world_from_camera: [[f64; 4]; 4],
    #[serde(default)]
    pub light: Option<LightEstimate>,
}

/// An AR light estimate (ARKit/ARCore), as Objectron's `ARLightEstimate` carries it.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct LightEstimate {
    /// Lumens; about 1000 is neutral.
    pub ambient_intensity: f64,
    /// Kelvin; 6500 is neutral.
    pub ambient_color_temperature: f64,
    /// 9 × RGB spherical-harmonics coefficients in the world frame (carried; a later stage renders them).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub spherical_harmonics: Option<Vec<f64>>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub primary_light: Option<DirectionalLight>,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct DirectionalLight {
    /// World-frame direction the light travels in (from the light toward the scene).
    pub direction: [f64; 3],
    /// Same unit as the ambient intensity.
    pub intensity: f64,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub(crate) enum Alignment {
    Horizontal,
    Vertical,
}

#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct PlaneRecord {
    pub id: String,
    pub alignment: Alignment,
    /// Row-major 4×4 `world_from_plane`; the plane's local +y is its normal (ARKit anchors).
    pub world_from_plane: [[f64; 4]; 4],
    /// Centre of the extent rectangle in plane coordinates (x, y, z with y = 0).
    #[serde(default)]
    pub center: [f64; 3],
    /// Size of the plane along its local x and z, metres.
    pub extent: [f64; 2],
    /// Boundary polygon in plane-local (x, z); empty means the extent rectangle.
    #[serde(default)]
    pub boundary: Vec<[f64; 2]>,
    /// Polygons (plane-local x, z) inside the boundary that are not free surface: where real
    /// objects stand on the plane (`import-capture` finds them). Nothing is placed over them,
    /// and the shadow catcher leaves them out.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub holes: Vec<Vec<[f64; 2]>>,
}

/// A validated, resolved scene.
#[derive(Clone, Debug)]
pub(crate) struct Scene {
    pub name: String,
    pub dir: PathBuf,
    pub source: String,
    pub width: u32,
    pub height: u32,
    pub frames: Vec<Frame>,
    pub planes: Vec<Plane>,
    pub environment: Option<PathBuf>,
    pub orientation: Option<Orientation>,
    pub obstacles: Vec<Obstacle>,
}

#[derive(Clone, Debug)]
pub(crate) struct Frame {
    pub image: PathBuf,
    pub timestamp: f64,
    pub intrinsics: Intrinsics,
    pub world_from_camera: DMat4,
    pub light: LightEstimate,
    /// The scene file gives `light` (else it is the neutral estimate).
    pub light_recorded: bool,
}

#[derive(Clone, Debug)]
pub(crate) struct Plane {
    pub id: String,
    pub alignment: Alignment,
    pub world_from_plane: DMat4,
    /// Boundary polygon in plane-local (x, z), counter-clockwise seen from +y …
    pub polygon: Vec<DVec2>,
    /// … less these (real objects standing on it), clockwise.
    pub holes: Vec<Vec<DVec2>>,
}

impl Plane {
    pub(crate) fn normal(&self) -> DVec3 {
        self.world_from_plane.transform_vector3(DVec3::Y).normalize()
    }
    /// The free surface as a triangle mesh: the boundary's and the holes' corners in world
    /// coordinates, and triangles indexing them, by ear clipping (ARKit boundaries are simple
    /// but often not convex).
    pub(crate) fn mesh(&self) -> (Vec<DVec3>, Vec<[u32; 3]>) {
        let corners: Vec<DVec2> = self.polygon.iter().chain(self.holes.iter().flatten()).copied().collect();
        let flat: Vec<f64> = corners.iter().flat_map(|p| [p.x, p.y]).collect();
        let mut starts = Vec::new();
        let mut at = self.polygon.len();
        for h in &self.holes {
            starts.push(at);
            at += h.len();
        }
        let idx = earcutr::earcut(&flat, &starts, 2).unwrap_or_default();
        let triangles = idx.chunks_exact(3).map(|t| [t[0] as u32, t[1] as u32, t[2] as u32]).collect();
        (corners.iter().map(|p| self.world_point(*p)).collect(), triangles)
    }
    pub(crate) fn world_point(&self, xz: DVec2) -> DVec3 {
        self.world_from_plane.transform_point3(DVec3::new(xz.x, 0.0, xz.y))
    }
    /// The plane-local (x, z) of the world point `p` dropped onto the plane.
    pub(crate) fn local_xz(&self, p: DVec3) -> DVec2 {
        let q = self.world_from_plane.inverse().transform_point3(p);
        DVec2::new(q.x, q.z)
    }
    /// Whether plane point `xz` is free surface: inside the boundary, in no hole.
    #[cfg(test)]
    pub(crate) fn contains(&self, xz: DVec2) -> bool {
        self.bounds(xz) && !self.holes.iter().any(|h| point_in_polygon(xz, h))
    }
    /// Whether plane point `xz` is inside the boundary (holes and all): where a ray meets
    /// this surface or what stands on it, not the plane's infinite extension.
    pub(crate) fn bounds(&self, xz: DVec2) -> bool {
        point_in_polygon(xz, &self.polygon)
    }

    /// Whether the whole of `footprint` (plane-local x, z) lies on free surface.
    pub(crate) fn holds(&self, footprint: &[DVec2]) -> bool {
        crate::geometry::polygon::region_holds(&self.polygon, &self.holes, footprint)
    }
    /// Intersection of a world ray with the plane, as plane-local (x, z), in front of the origin.
    pub(crate) fn intersect_ray(&self, origin: DVec3, dir: DVec3) -> Option<DVec2> {
        let plane_from_world = self.world_from_plane.inverse();
        let o = plane_from_world.transform_point3(origin);
        let d = plane_from_world.transform_vector3(dir);
        if d.y.abs() < 1e-9 {
            return None;
        }
        let t = -o.y / d.y;
        (t > 0.0).then(|| DVec2::new(o.x + t * d.x, o.z + t * d.z))
    }
}

impl LightEstimate {
    pub(crate) fn neutral() -> Self {
        Self { ambient_intensity: 1000.0, ambient_color_temperature: 6500.0, spherical_harmonics: None, primary_light: None }
    }
}

impl Scene {
    /// Loads `dir/scene.json` and validates everything that can be known up front:
    /// every frame image exists and has the same non-zero size, poses are finite rigid
    /// transforms, intrinsics are positive, planes have a non-zero extent.
    pub(crate) fn load(dir: &Path) -> Result<Scene> {
        let path = dir.join(SCENE_FILE);
        let text = std::fs::read_to_string(&path).with_context(|| format!("reading scene {}", path.display()))?;
        let file: SceneFile = serde_json::from_str(&text).with_context(|| format!("parsing scene {}", path.display()))?;
        Self::from_file(file, dir).with_context(|| format!("invalid scene {}", path.display()))
    }

    pub(crate) fn from_file(file: SceneFile, dir: &Path) -> Result<Scene> {
        if !SCENE_FORMATS_READ.contains(&file.format.as_str()) {
            bail!("format is {:?}; this arsynth reads {:?}", file.format, SCENE_FORMATS_READ);
        }
        if file.frames.is_empty() {
            bail!("the scene has no frames");
        }
        let mut size: Option<(u32, u32, PathBuf)> = None;
        let mut frames = Vec::with_capacity(file.frames.len());
        for (i, f) in file.frames.iter().enumerate() {
            let image = dir.join(&f.image);
            let (w, h) = frame_image_size(&image).with_context(|| format!("frame {i}"))?;
            match &size {
                None => size = Some((w, h, image.clone())),
                Some((w0, h0, first)) if (*w0, *h0) != (w, h) => bail!(
                    "frame {i}: image {} is {w}×{h} but {} is {w0}×{h0}; all frames of a scene share one size",
                    image.display(),
                    first.display()
                ),
                _ => {}
            }
            let intrinsics = Intrinsics::from_matrix(&f.intrinsics);
            let k_ok = intrinsics.is_valid() && f.intrinsics[1][0] == 0.0 && f.intrinsics[2] == [0.0, 0.0, 1.0];
            if !k_ok {
                bail!("frame {i}: intrinsics {:?} are not a finite K = [fx 0 cx; 0 fy cy; 0 0 1] with fx, fy > 0", f.intrinsics);
            }
            if f.intrinsics[0][1] != 0.0 {
                bail!("frame {i}: intrinsics have skew {}; arsynth's pinhole model has none", f.intrinsics[0][1]);
            }
            let pose = mat4_from_rows(&f.world_from_camera);
            if !is_rigid(&pose) {
                bail!("frame {i}: world_from_camera {:?} is not a finite rigid transform (NaN, scale or shear?)", f.world_from_camera);
            }
            if !f.timestamp.is_finite() {
                bail!("frame {i}: timestamp is not finite");
            }
            let light = f.light.clone().unwrap_or_else(LightEstimate::neutral);
            validate_light(&light).with_context(|| format!("frame {i}: light estimate"))?;
            // Rigid to 1e-3 as checked; exactly rigid from here on.
            let pose = orthonormalized(&pose);
            frames.push(Frame {
                image,
                timestamp: f.timestamp,
                intrinsics,
                world_from_camera: pose,
                light,
                light_recorded: f.light.is_some(),
            });
        }
        let mut planes = Vec::new();
        for (i, p) in file.planes.iter().enumerate() {
            planes.push(resolve_plane(p).with_context(|| format!("plane {i} ({:?})", p.id))?);
        }
        let (width, height, _) = size.expect("at least one frame");
        let environment = file.environment.as_ref().map(|e| dir.join(e));
        if let Some(e) = &environment {
            if !e.is_file() {
                bail!("environment {} does not exist", e.display());
            }
        }
        let orientation = file.orientation;
        let obstacles = file
            .obstacles
            .iter()
            .enumerate()
            .map(|(i, o)| Obstacle::resolve(o).with_context(|| format!("obstacle {i}")))
            .collect::<Result<_>>()?;
        Ok(Scene {
            name: file.name,
            dir: dir.to_path_buf(),
            source: file.source,
            width,
            height,
            frames,
            planes,
            environment,
            orientation,
            obstacles,
        })
    }

    pub(crate) fn horizontal_planes(&self) -> impl Iterator<Item = &Plane> {
        self.planes.iter().filter(|p| p.alignment == Alignment::Horizontal)
    }
}

/// A frame image's size, checked: readable, not empty, not cut short (decoders would fill the
/// missing part with grey and shoes would be composited onto it).
fn frame_image_size(image: &Path) -> Result<(u32, u32)> {
    let (w, h) = image::image_dimensions(image).with_context(|| format!("cannot read image {}", image.display()))?;
    if w == 0 || h == 0 {
        bail!("image {} has zero size", image.display());
    }
    if let Some(why) = crate::io::codec::truncation(image)? {
        bail!("{why}; re-extract the frame (e.g. with ffmpeg) or drop it from scene.json");
    }
    Ok((w, h))
}

fn validate_light(l: &LightEstimate) -> Result<()> {
    if !(l.ambient_intensity.is_finite() && l.ambient_intensity >= 0.0) {
        bail!("ambient_intensity {} must be finite and ≥ 0", l.ambient_intensity);
    }
    if !(l.ambient_color_temperature.is_finite() && l.ambient_color_temperature > 0.0) {
        bail!("ambient_color_temperature {} must be finite and > 0", l.ambient_color_temperature);
    }
    if let Some(sh) = &l.spherical_harmonics {
        if sh.len() != 27 || !sh.iter().all(|v| v.is_finite()) {
            bail!("spherical_harmonics must be 27 finite numbers (9 × RGB), got {}", sh.len());
        }
    }
    if let Some(d) = &l.primary_light {
        let v = DVec3::from_array(d.direction);
        if !v.is_finite() || v.length() < 1e-9 || !d.intensity.is_finite() {
            bail!("primary_light direction {:?} / intensity {} must be finite and non-zero", d.direction, d.intensity);
        }
    }
    Ok(())
}

fn resolve_plane(p: &PlaneRecord) -> Result<Plane> {
    let world_from_plane = mat4_from_rows(&p.world_from_plane);
    if !is_rigid(&world_from_plane) {
        bail!("world_from_plane is not a finite rigid transform");
    }
    let world_from_plane = orthonormalized(&world_from_plane);
    let [ex, ez] = p.extent;
    if !(ex.is_finite() && ez.is_finite() && ex > 1e-6 && ez > 1e-6) {
        bail!("extent {:?} must be two positive sizes (a plane with zero extent is degenerate)", p.extent);
    }
    let c = DVec2::new(p.center[0], p.center[2]);
    let mut polygon: Vec<DVec2> = if p.boundary.is_empty() {
        vec![
            c + DVec2::new(-ex / 2.0, -ez / 2.0),
            c + DVec2::new(ex / 2.0, -ez / 2.0),
            c + DVec2::new(ex / 2.0, ez / 2.0),
            c + DVec2::new(-ex / 2.0, ez / 2.0),
        ]
    } else {
        p.boundary.iter().map(|v| DVec2::new(v[0], v[1])).collect()
    };
    if polygon.len() < 3 || !polygon.iter().all(|v| v.is_finite()) {
        bail!("boundary needs at least 3 finite points");
    }
    let area = signed_area(&polygon);
    if area.abs() < 1e-6 {
        bail!("boundary polygon has zero area");
    }
    if area < 0.0 {
        polygon.reverse();
    }
    let mut holes = Vec::with_capacity(p.holes.len());
    for (k, h) in p.holes.iter().enumerate() {
        let mut hole: Vec<DVec2> = h.iter().map(|v| DVec2::new(v[0], v[1])).collect();
        if hole.len() < 3 || !hole.iter().all(|v| v.is_finite()) || signed_area(&hole).abs() < 1e-9 {
            bail!("hole {k} needs at least 3 finite points and an area");
        }
        // Holes wind the other way round (as ear clipping takes them).
        if signed_area(&hole) > 0.0 {
            hole.reverse();
        }
        holes.push(hole);
    }
    Ok(Plane { id: p.id.clone(), alignment: p.alignment, world_from_plane, polygon, holes })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::polygon::polygon_area;

    fn plane(polygon: Vec<DVec2>, holes: Vec<Vec<DVec2>>) -> Plane {
        Plane { id: "p".into(), alignment: Alignment::Horizontal, world_from_plane: DMat4::IDENTITY, polygon, holes }
    }

    fn record(boundary: Vec<[f64; 2]>, holes: Vec<Vec<[f64; 2]>>) -> PlaneRecord {
        PlaneRecord {
            id: "p".into(),
            alignment: Alignment::Horizontal,
            world_from_plane: crate::conventions::mat4_to_rows(&DMat4::IDENTITY),
            center: [0.0; 3],
            extent: [1.0, 1.0],
            boundary,
            holes,
        }
    }

    #[test]
    fn a_concave_boundary_with_a_hole_triangulates_to_its_free_area() {
        // An L shape (area 3) less a 0.5 × 0.5 hole: 2.75 of free surface.
        let rec = record(
            vec![[0.0, 0.0], [2.0, 0.0], [2.0, 1.0], [1.0, 1.0], [1.0, 2.0], [0.0, 2.0]],
            vec![vec![[0.25, 0.25], [0.75, 0.25], [0.75, 0.75], [0.25, 0.75]]],
        );
        let p = resolve_plane(&rec).unwrap();
        let (corners, tris) = p.mesh();
        let flat: Vec<DVec2> = corners.iter().map(|c| DVec2::new(c.x, c.z)).collect();
        let area: f64 = tris.iter().map(|t| polygon_area(&[flat[t[0] as usize], flat[t[1] as usize], flat[t[2] as usize]])).sum();
        assert!((area - 2.75).abs() < 1e-9, "{area}");
        assert!(p.contains(DVec2::new(1.5, 0.5)) && !p.contains(DVec2::new(0.5, 0.5)) && !p.contains(DVec2::new(1.5, 1.5)));
        let inside = |x: f64, z: f64, s: f64| [DVec2::new(x, z), DVec2::new(x + s, z), DVec2::new(x + s, z + s), DVec2::new(x, z + s)];
        assert!(p.holds(&inside(1.2, 0.2, 0.3)) && !p.holds(&inside(0.1, 0.1, 0.8)));
        // A format 1 scene (no holes) reads as before.
        let old = plane(flat[..6].to_vec(), vec![]);
        assert_eq!(old.mesh().1.len(), 4);
    }

    #[test]
    fn degenerate_plane_and_holes_are_rejected() {
        let mut rec = record(vec![], vec![]);
        rec.extent = [0.0, 1.0];
        let err = resolve_plane(&rec).unwrap_err().to_string();
        assert!(err.contains("zero extent"), "{err}");
        let rec = record(vec![], vec![vec![[0.0, 0.0], [0.1, 0.0]]]);
        assert!(resolve_plane(&rec).unwrap_err().to_string().contains("hole 0"));
    }

    #[test]
    fn ray_hits_plane() {
        let p = plane(vec![], vec![]);
        let hit = p.intersect_ray(DVec3::new(0.0, 1.0, 0.0), DVec3::new(1.0, -1.0, 0.0).normalize()).unwrap();
        assert!((hit - DVec2::new(1.0, 0.0)).length() < 1e-12);
        assert!(p.intersect_ray(DVec3::new(0.0, 1.0, 0.0), DVec3::Y).is_none());
    }
}
