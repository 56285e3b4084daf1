//! The renderer's CPU geometry: where on screen and in the light's view the objects can
//! be, so every pass touches only the pixels and texels it must. Pure functions of the
//! objects' bounds and the camera, tested without a GPU.

use crate::conventions::Intrinsics;
use bytemuck::{Pod, Zeroable};
use glam::{DMat4, DVec3, Mat4, Vec3};

/// Near and far planes of the camera's clip space, metres.
pub(crate) const NEAR: f64 = 0.02;
pub(crate) const FAR: f64 = 100.0;
/// How far behind the objects (along the light) the shadow map still sees receivers, metres.
const SHADOW_REACH_M: f32 = 30.0;
/// Depth bias of shadow lookups, metres along the light (with the normal offset, against acne).
const SHADOW_BIAS_M: f32 = 0.004;
/// Most contact-shadow footprints the plane pass takes (shaders/plane.wgsl).
pub(crate) const MAX_FOOTPRINTS: usize = 32;
// Every object of a frame has a footprint (`View::shade_rects` pairs them up).
const _: () = assert!(MAX_FOOTPRINTS >= crate::conventions::MAX_OBJECTS_PER_FRAME);

/// A pixel rectangle: `w` × `h` pixels from column `x`, row `y` (a scissor, a compute job's
/// extent). Empty when either side is 0.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub(crate) struct Rect {
    pub x: u32,
    pub y: u32,
    pub w: u32,
    pub h: u32,
}

impl Rect {
    pub(crate) const fn new(x: u32, y: u32, w: u32, h: u32) -> Rect {
        Rect { x, y, w, h }
    }

    /// The whole of a `width` × `height` image.
    pub(crate) const fn full(width: u32, height: u32) -> Rect {
        Rect { x: 0, y: 0, w: width, h: height }
    }

    pub(crate) fn is_empty(&self) -> bool {
        self.w == 0 || self.h == 0
    }

    pub(crate) fn area(&self) -> u64 {
        u64::from(self.w) * u64::from(self.h)
    }

    /// One past the last column and row.
    pub(crate) fn right(&self) -> u32 {
        self.x + self.w
    }

    pub(crate) fn bottom(&self) -> u32 {
        self.y + self.h
    }

    #[cfg(test)]
    pub(crate) fn contains(&self, x: u32, y: u32) -> bool {
        x >= self.x && x < self.right() && y >= self.y && y < self.bottom()
    }

    pub(crate) fn overlaps(&self, o: &Rect) -> bool {
        self.x < o.right() && o.x < self.right() && self.y < o.bottom() && o.y < self.bottom()
    }

    /// The smallest rectangle holding both.
    pub(crate) fn bounding(&self, o: &Rect) -> Rect {
        let (x0, y0) = (self.x.min(o.x), self.y.min(o.y));
        Rect::new(x0, y0, self.right().max(o.right()) - x0, self.bottom().max(o.bottom()) - y0)
    }

    /// This less `o`: up to four rectangles (the bands above and below `o`, then left and right).
    fn subtract(self, o: Rect) -> Vec<Rect> {
        if !self.overlaps(&o) {
            return vec![self];
        }
        let (y0, y1) = (self.y.max(o.y), self.bottom().min(o.bottom()));
        let pieces = [
            Rect::new(self.x, self.y, self.w, y0 - self.y),
            Rect::new(self.x, y1, self.w, self.bottom() - y1),
            Rect::new(self.x, y0, o.x.saturating_sub(self.x), y1 - y0),
            Rect::new(o.right().max(self.x), y0, self.right().saturating_sub(o.right()), y1 - y0),
        ];
        pieces.into_iter().filter(|p| !p.is_empty()).collect()
    }
}

/// What the CPU keeps of a mesh's shape at upload (canonical frame).
pub(crate) struct MeshBounds {
    /// Vertex positions, for tight screen rectangles.
    pub positions: Vec<Vec3>,
    /// Centre of the bounding box, which is also the bounding sphere's.
    pub centre: Vec3,
    /// Half size of that box (contact-shadow footprints).
    pub half_extent: Vec3,
    /// Bounding-sphere radius (fitting the shadow map, the shadow catcher's rectangle).
    pub radius: f32,
}

impl MeshBounds {
    pub(crate) fn of(positions: Vec<Vec3>) -> MeshBounds {
        let (lo, hi) = positions.iter().fold((Vec3::splat(f32::MAX), Vec3::splat(f32::MIN)), |(lo, hi), p| (lo.min(*p), hi.max(*p)));
        let centre = (lo + hi) * 0.5;
        let radius = positions.iter().map(|p| p.distance(centre)).fold(0.0f32, f32::max);
        MeshBounds { positions, centre, half_extent: (hi - lo) * 0.5, radius }
    }
}

/// One drawn object: its mesh's bounds and `world_from_object` (uniform scale included).
#[derive(Clone, Copy)]
pub(crate) struct Placed<'a> {
    pub mesh: &'a MeshBounds,
    pub world_from_object: DMat4,
}

impl Placed<'_> {
    /// The bounding sphere in the world.
    pub(crate) fn world_sphere(&self) -> (DVec3, f64) {
        (self.world_from_object.transform_point3(self.mesh.centre.as_dvec3()), self.mesh.radius as f64 * self.scale())
    }

    /// The largest of the pose's axis scales (uniform in practice).
    fn scale(&self) -> f64 {
        let m = self.world_from_object;
        m.x_axis.truncate().length().max(m.y_axis.truncate().length()).max(m.z_axis.truncate().length())
    }

    /// Which of the mesh's levels of detail to draw: the coarsest of `errors` (finest first,
    /// 0 for the full mesh; canonical units, as `assets::detail` measured them at sample
    /// points) that, moved that far, moves no surface point by more than `max_px` pixels on
    /// screen; the full mesh when the object reaches the near plane.
    ///
    /// A point at camera depth z and normalized image position ρ moved by d moves at most
    /// f·d/z·√(1 + |ρ|²) pixels (f the larger focal length); the bounding sphere bounds z
    /// from below and |ρ| from above. Only the pose and the focal lengths enter, not the
    /// image size or principal point, so an object drawn alone (the BOP export's tiles)
    /// gets the level its frame drew.
    pub(crate) fn detail_level(&self, errors: &[f32], camera_from_world: &DMat4, k: &Intrinsics, max_px: f64) -> usize {
        let (centre, radius) = self.world_sphere();
        let c = camera_from_world.transform_point3(centre);
        let z = -c.z - radius;
        if max_px <= 0.0 || z < NEAR {
            return 0;
        }
        let rho = (c.truncate().length() + radius) / z;
        let px_per_unit = k.fx.max(k.fy) * self.scale() / z * (1.0 + rho * rho).sqrt();
        errors.iter().rposition(|&e| e as f64 * px_per_unit <= max_px).unwrap_or(0)
    }

    /// Bounds [u0, v0, u1, v1] of the projected mesh, not clipped to the image; `None` when
    /// part of it lies behind the near plane (it is clipped there, so it is truncated).
    pub(crate) fn projected_bounds(&self, camera_from_world: &DMat4, k: &Intrinsics) -> Option<[f64; 4]> {
        let m = (*camera_from_world * self.world_from_object).as_mat4();
        let mut b = [f64::INFINITY, f64::INFINITY, f64::NEG_INFINITY, f64::NEG_INFINITY];
        for &v in &self.mesh.positions {
            let p = m.transform_point3(v).as_dvec3();
            if -p.z < NEAR {
                return None;
            }
            let uv = k.project(p).expect("in front");
            b = [b[0].min(uv.x), b[1].min(uv.y), b[2].max(uv.x), b[3].max(uv.y)];
        }
        Some(b)
    }
}

/// The directional light's shadow map fitted around the objects.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct ShadowFit {
    /// Orthographic light view-projection (wgpu depth 0..1).
    pub light_view_proj: Mat4,
    /// One shadow texel in metres.
    pub texel_m: f32,
    /// Depth bias in the light's NDC units.
    pub bias: f32,
}

/// The shadow map around the objects' bounding spheres for light travelling along
/// `light_dir` (unit); `None` with nothing to cast.
pub(crate) fn fit_shadow_map(objects: &[Placed], light_dir: Vec3, map_size: u32) -> Option<ShadowFit> {
    let spheres: Vec<(Vec3, f32)> = objects
        .iter()
        .map(|o| {
            let (c, r) = o.world_sphere();
            (c.as_vec3(), r as f32)
        })
        .collect();
    if spheres.is_empty() {
        return None;
    }
    let centre = spheres.iter().map(|s| s.0).sum::<Vec3>() / spheres.len() as f32;
    let radius = spheres.iter().map(|(c, r)| c.distance(centre) + r).fold(0.0f32, f32::max).max(1e-3);
    let up = if light_dir.y.abs() > 0.9 { Vec3::Z } else { Vec3::Y };
    let eye = centre - light_dir * (radius + 1.0);
    let view = Mat4::look_at_rh(eye, centre, up);
    // Far reaches well past the objects: under a low sun their shadows fall far along the
    // light, and plane points beyond the far plane would read as lit.
    let (near, far) = (0.01, 2.0 * radius + 1.0 + SHADOW_REACH_M);
    let proj = Mat4::orthographic_rh(-radius, radius, -radius, radius, near, far);
    Some(ShadowFit { light_view_proj: proj * view, texel_m: 2.0 * radius / map_size as f32, bias: SHADOW_BIAS_M / (far - near) })
}

/// The camera a frame is seen through, for screen rectangles.
#[derive(Clone, Copy)]
pub(crate) struct View {
    pub intrinsics: Intrinsics,
    pub camera_from_world: DMat4,
    pub width: u32,
    pub height: u32,
}

impl View {
    /// The pixel bounds of world points, or `None` when one is behind the near plane.
    pub(crate) fn projected_points(&self, points: &[DVec3]) -> Option<[f64; 4]> {
        let mut b = [f64::INFINITY, f64::INFINITY, f64::NEG_INFINITY, f64::NEG_INFINITY];
        for p in points {
            let c = self.camera_from_world.transform_point3(*p);
            if -c.z < NEAR {
                return None;
            }
            let uv = self.intrinsics.project(c)?;
            b = [b[0].min(uv.x), b[1].min(uv.y), b[2].max(uv.x), b[3].max(uv.y)];
        }
        Some(b)
    }

    /// The pixel rectangle around projected bounds (a pixel of margin), clipped to the image;
    /// the whole image when the mesh reaches behind the camera.
    pub(crate) fn screen_rect(&self, bounds: Option<[f64; 4]>) -> Rect {
        let Some([u0, v0, u1, v1]) = bounds else {
            return Rect::full(self.width, self.height);
        };
        let (u0, v0) = (u0 - 1.0, v0 - 1.0);
        let x0 = u0.floor().clamp(0.0, self.width as f64) as u32;
        let y0 = v0.floor().clamp(0.0, self.height as f64) as u32;
        let x1 = (u1.ceil() + 1.0).clamp(0.0, self.width as f64) as u32;
        let y1 = (v1.ceil() + 1.0).clamp(0.0, self.height as f64) as u32;
        Rect::new(x0, y0, x1.saturating_sub(x0), y1.saturating_sub(y0))
    }

    /// Disjoint pixel rectangles that hold every pixel where the objects can
    /// darken their planes: around each object's footprint (contact reach) and its shadow
    /// cast along the light onto its plane. The catcher runs its fragment shader only there,
    /// so it costs what the shadows cover, not the span between objects. `support`: the
    /// plane each object stands on (point, unit normal); `feet`: their footprints
    /// ([`footprints`]); `shadow`: the light, when the frame has shadows.
    /// The whole image when a point of a region is behind the camera or there are several
    /// planes (a shadow may fall on another one).
    pub(crate) fn shade_rects(
        &self,
        objects: &[Placed],
        support: &[(DVec3, DVec3)],
        feet: &[Footprint],
        planes: usize,
        shadow: Option<ShadowReach>,
    ) -> Vec<Rect> {
        let full = vec![Rect::full(self.width, self.height)];
        if planes != 1 {
            return full;
        }
        let mut rects = Vec::new();
        for ((object, &(p0, n)), foot) in objects.iter().zip(support).zip(feet) {
            let mut regions = vec![contact_region(foot)];
            regions.extend(shadow.and_then(|s| shadow_region(object, p0, n, s)));
            for points in regions {
                let mut b = [f64::INFINITY, f64::INFINITY, f64::NEG_INFINITY, f64::NEG_INFINITY];
                for p in points {
                    let pc = self.camera_from_world.transform_point3(p);
                    let uv = if -pc.z < NEAR { None } else { self.intrinsics.project(pc) };
                    let Some(uv) = uv else { return full };
                    b = [b[0].min(uv.x), b[1].min(uv.y), b[2].max(uv.x), b[3].max(uv.y)];
                }
                rects.push(self.screen_rect(Some(b)));
            }
        }
        disjoint(merge_where_no_dearer(rects))
    }
}

/// Rectangles whose bounding box costs no more pixels than they do apart are merged (fewer
/// draws, no more fragments); the empty ones are dropped.
fn merge_where_no_dearer(mut rects: Vec<Rect>) -> Vec<Rect> {
    rects.retain(|r| !r.is_empty());
    'again: loop {
        for i in 0..rects.len() {
            for j in i + 1..rects.len() {
                let u = rects[i].bounding(&rects[j]);
                if u.area() <= rects[i].area() + rects[j].area() {
                    rects[i] = u;
                    rects.swap_remove(j);
                    continue 'again;
                }
            }
        }
        return rects;
    }
}

/// Where the objects' MSAA samples can be covered, for the coverage resolve: their screen
/// rectangles widened to whole 4-pixel words (the resolve writes 4 pixels a word), made
/// disjoint (no word written twice).
pub(crate) fn coverage_rects(rects: &[Rect]) -> Vec<Rect> {
    let words = rects
        .iter()
        .filter(|r| !r.is_empty())
        .map(|r| {
            let (x0, x1) = (r.x / 4 * 4, r.right().div_ceil(4) * 4);
            Rect::new(x0, r.y, x1 - x0, r.h)
        })
        .collect();
    disjoint(merge_where_no_dearer(words))
}

/// The same pixels as `rects`, each in exactly one rectangle: every rectangle less the
/// ones before it (a pixel shaded twice would cost twice). Rectangles can split into many
/// pieces; past `MAX_SHADE_RECTS` (one draw each) their bounding rectangle is drawn instead.
fn disjoint(rects: Vec<Rect>) -> Vec<Rect> {
    let mut out: Vec<Rect> = Vec::new();
    for r in &rects {
        let mut pieces = vec![*r];
        for taken in &out {
            pieces = pieces.into_iter().flat_map(|p| p.subtract(*taken)).collect();
        }
        out.extend(pieces);
        if out.len() > MAX_SHADE_RECTS {
            return rects.into_iter().reduce(|a, b| a.bounding(&b)).into_iter().collect();
        }
    }
    out
}

/// Draws of the catcher plane a frame may take (see `disjoint`).
pub(crate) const MAX_SHADE_RECTS: usize = 256;

/// Contact occlusion this many falloff radii outside a footprint is exp(−3.2²) < 1/27000 of
/// the contact strength, so even 32 objects together stay under half a step of the 8-bit
/// shade target: past it a pixel keeps the target's clear value, exactly as if shaded.
const CONTACT_REACH_FALLOFFS: f64 = 3.2;

/// The directional light as far as the shadow catcher's rectangles need it: the direction it
/// travels in, and how far (metres, across the light) the shader's shadow lookup reaches
/// from a point: its filter taps, their bilinear texels and its normal offset.
#[derive(Clone, Copy, Debug)]
pub(crate) struct ShadowReach {
    pub dir: Vec3,
    pub blur_m: f64,
}

impl ShadowReach {
    /// The reach of `lighting.wgsl`'s `shadow_visibility` for a map of `texel_m` texels
    /// and a filter `softness` (tap spacing, texels): half the spacing each way, a bilinear
    /// texel, and the 1.5-texel normal offset.
    pub(crate) fn new(dir: Vec3, texel_m: f32, softness: f32) -> ShadowReach {
        ShadowReach { dir, blur_m: (softness as f64 * 0.5 + 1.0 + 1.5) * texel_m as f64 }
    }
}

/// Points on the plane whose hull holds all the contact occlusion of `foot`: its rectangle
/// grown by the contact reach along both axes.
fn contact_region(foot: &Footprint) -> Vec<DVec3> {
    let reach = CONTACT_REACH_FALLOFFS * foot.centre_radius[3] as f64;
    let centre = Vec3::from_slice(&foot.centre_radius[..3]).as_dvec3();
    let a = Vec3::from_slice(&foot.axis_a[..3]).as_dvec3() * (foot.axis_a[3] as f64 + reach);
    let b = Vec3::from_slice(&foot.axis_b[..3]).as_dvec3() * (foot.axis_b[3] as f64 + reach);
    [(-1.0, -1.0), (1.0, -1.0), (1.0, 1.0), (-1.0, 1.0)].iter().map(|(sa, sb)| centre + a * *sa + b * *sb).collect()
}

/// Points on the plane (point `p0`, normal `n`) whose hull holds the object's shadow: its
/// box's corners cast along the light, each grown by the lookup's reach, which a plane at
/// a slant to the light stretches by 1 / cos. `None` when the light does not reach the
/// plane from above.
fn shadow_region(object: &Placed, p0: DVec3, n: DVec3, shadow: ShadowReach) -> Option<Vec<DVec3>> {
    let l = shadow.dir.as_dvec3();
    let ln = l.dot(n);
    if ln >= -1e-3 {
        return None;
    }
    let grow = shadow.blur_m / -ln;
    let (u, v) = (n.any_orthonormal_vector(), n.cross(n.any_orthonormal_vector()));
    let (centre, half) = (object.mesh.centre.as_dvec3(), object.mesh.half_extent.as_dvec3());
    let mut points = Vec::with_capacity(32);
    for corner in 0..8 {
        let signs = DVec3::new([-1.0, 1.0][corner & 1], [-1.0, 1.0][(corner >> 1) & 1], [-1.0, 1.0][corner >> 2]);
        let q = object.world_from_object.transform_point3(centre + half * signs);
        let cast = q + l * ((p0 - q).dot(n) / ln);
        points.extend([(-1.0, -1.0), (1.0, -1.0), (1.0, 1.0), (-1.0, 1.0)].iter().map(|(su, sv)| cast + (u * *su + v * *sv) * grow));
    }
    Some(points)
}

/// An object's footprint on its plane for contact shadows (the shaders' layout): its box
/// projected into the plane, with the contact falloff radius.
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq, Pod, Zeroable)]
pub(crate) struct Footprint {
    /// World centre on the plane; w: falloff radius, metres.
    pub centre_radius: [f32; 4],
    /// Unit axis in the plane (along the object's x when it stands); w: half length.
    pub axis_a: [f32; 4],
    /// Unit axis in the plane, square to `axis_a`; w: half length.
    pub axis_b: [f32; 4],
}

/// Footprints of the objects (at most [`MAX_FOOTPRINTS`]) on the planes they stand on.
pub(crate) fn footprints(objects: &[Placed], support: &[(DVec3, DVec3)], contact_radius: f32) -> Vec<Footprint> {
    objects.iter().zip(support).take(MAX_FOOTPRINTS).map(|(o, s)| footprint(o, *s, contact_radius)).collect()
}

fn footprint(o: &Placed, (point, normal): (DVec3, DVec3), contact_radius: f32) -> Footprint {
    let m = o.world_from_object;
    let centre = m.transform_point3(o.mesh.centre.as_dvec3());
    let on_plane = centre - normal * (centre - point).dot(normal);
    let (a, ha, b, hb) = footprint_axes(&m, o.mesh.half_extent.as_dvec3(), normal);
    let radius = contact_radius as f64 * 2.0 * ha.min(hb);
    Footprint {
        centre_radius: on_plane.as_vec3().extend(radius.max(1e-3) as f32).to_array(),
        axis_a: a.as_vec3().extend(ha as f32).to_array(),
        axis_b: b.as_vec3().extend(hb as f32).to_array(),
    }
}

/// The footprint's two unit axes in the plane and its half lengths along them. Standing
/// (the object's y the most vertical of its axes): its x and z laid flat. Lying on a side:
/// the rectangle in the plane, square to its most horizontal axis, that holds the whole
/// projected box.
fn footprint_axes(m: &DMat4, half: DVec3, normal: DVec3) -> (DVec3, f64, DVec3, f64) {
    let flat = |v: DVec3| v - normal * v.dot(normal);
    let half_axes = [DVec3::X, DVec3::Y, DVec3::Z].map(|e| m.transform_vector3(e * half.dot(e)));
    let upness = |k: usize| half_axes[k].normalize_or_zero().dot(normal).abs();
    let vertical = (0..3).max_by(|&a, &b| upness(a).total_cmp(&upness(b))).unwrap();
    if vertical == 1 {
        let (ax, az) = (flat(half_axes[0]), flat(half_axes[2]));
        return (ax.normalize_or_zero(), ax.length(), az.normalize_or_zero(), az.length());
    }
    let lying = (0..3).filter(|&k| k != vertical).max_by(|&a, &b| upness(b).total_cmp(&upness(a))).unwrap();
    let a = flat(half_axes[lying]).normalize_or_zero();
    let b = normal.cross(a);
    let reach = |dir: DVec3| half_axes.iter().map(|h| h.dot(dir).abs()).sum::<f64>();
    (a, reach(a), b, reach(b))
}

/// Which objects another object's screen rectangle reaches: only those can be occluded, so
/// only they need their unoccluded pixels counted by a pass of their own.
pub(crate) fn may_be_occluded(rects: &[Rect], holdouts: &[Rect]) -> Vec<bool> {
    (0..rects.len())
        .map(|i| {
            !rects[i].is_empty()
                && ((0..rects.len()).any(|j| j != i && rects[i].overlaps(&rects[j])) || holdouts.iter().any(|h| rects[i].overlaps(h)))
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::DVec2;

    fn cube() -> MeshBounds {
        let mut corners = Vec::new();
        for i in 0..8 {
            corners.push(Vec3::new(
                if i & 1 == 0 { -0.1 } else { 0.1 },
                if i & 2 == 0 { 0.0 } else { 0.2 },
                if i & 4 == 0 { -0.05 } else { 0.05 },
            ));
        }
        MeshBounds::of(corners)
    }

    fn view() -> View {
        // Camera 1 m above the origin, 1 m back, looking at the origin.
        let world_from_camera = DMat4::look_at_rh(DVec3::new(0.0, 1.0, 1.0), DVec3::ZERO, DVec3::Y).inverse();
        View {
            intrinsics: Intrinsics { fx: 500.0, fy: 500.0, cx: 320.0, cy: 240.0 },
            camera_from_world: world_from_camera.inverse(),
            width: 640,
            height: 480,
        }
    }

    #[test]
    fn bounds_of_a_box() {
        let b = cube();
        assert_eq!(b.centre, Vec3::new(0.0, 0.1, 0.0));
        assert_eq!(b.half_extent, Vec3::new(0.1, 0.1, 0.05));
        assert!((b.radius - (0.01f32 + 0.01 + 0.0025).sqrt()).abs() < 1e-6);
        let placed =
            Placed { mesh: &b, world_from_object: DMat4::from_scale_rotation_translation(DVec3::splat(2.0), Default::default(), DVec3::X) };
        let (c, r) = placed.world_sphere();
        assert!((c - DVec3::new(1.0, 0.2, 0.0)).length() < 1e-6 && (r - 2.0 * b.radius as f64).abs() < 1e-6);
    }

    #[test]
    fn projected_bounds_hold_every_projected_vertex_and_the_rect_adds_a_pixel() {
        let b = cube();
        let v = view();
        let placed = Placed { mesh: &b, world_from_object: DMat4::IDENTITY };
        let bounds = placed.projected_bounds(&v.camera_from_world, &v.intrinsics).unwrap();
        for p in &b.positions {
            let uv = v.intrinsics.project(v.camera_from_world.transform_point3(p.as_dvec3())).unwrap();
            assert!(uv.x >= bounds[0] - 1e-4 && uv.x <= bounds[2] + 1e-4 && uv.y >= bounds[1] - 1e-4 && uv.y <= bounds[3] + 1e-4);
        }
        let Rect { x, y, w, h } = v.screen_rect(Some(bounds));
        // A pixel of margin on every side.
        assert!(
            x as f64 <= bounds[0] - 1.0
                && (x + w) as f64 >= bounds[2] + 1.0
                && y as f64 <= bounds[1] - 1.0
                && (y + h) as f64 >= bounds[3] + 1.0
        );
        // Clipped to the image, and the whole image for a mesh behind the camera.
        assert_eq!(v.screen_rect(Some([-50.0, -50.0, 10.0, 10.0])), Rect::new(0, 0, 11, 11));
        assert_eq!(v.screen_rect(Some([700.0, 10.0, 800.0, 20.0])).w, 0);
        assert_eq!(v.screen_rect(None), Rect::new(0, 0, 640, 480));
        let behind = Placed { mesh: &b, world_from_object: DMat4::from_translation(DVec3::new(0.0, 1.0, 1.5)) };
        assert_eq!(behind.projected_bounds(&v.camera_from_world, &v.intrinsics), None);
    }

    #[test]
    fn the_shadow_map_holds_every_object() {
        let b = cube();
        let objects: Vec<Placed> = [DVec3::new(0.3, 0.0, 0.1), DVec3::new(-0.2, 0.0, -0.4)]
            .iter()
            .map(|t| Placed { mesh: &b, world_from_object: DMat4::from_translation(*t) })
            .collect();
        let light = Vec3::new(0.35, -1.0, 0.25).normalize();
        let fit = fit_shadow_map(&objects, light, 1024).unwrap();
        for o in &objects {
            for p in &o.mesh.positions {
                let q = fit.light_view_proj.project_point3(o.world_from_object.transform_point3(p.as_dvec3()).as_vec3());
                assert!(q.x.abs() <= 1.0 && q.y.abs() <= 1.0 && (0.0..=1.0).contains(&q.z), "{q}");
            }
        }
        assert!(fit.texel_m > 0.0 && fit.bias > 0.0);
        assert_eq!(fit_shadow_map(&[], light, 1024), None);
    }

    fn covers(rects: &[Rect], x: u32, y: u32) -> usize {
        rects.iter().filter(|r| r.contains(x, y)).count()
    }

    #[test]
    fn the_shade_rects_hold_every_plane_pixel_the_objects_can_darken() {
        let b = cube();
        let v = view();
        let objects: Vec<Placed> = [DVec3::new(-0.35, 0.0, 0.0), DVec3::new(0.3, 0.0, -0.2), DVec3::new(0.33, 0.0, -0.1)]
            .iter()
            .map(|t| Placed { mesh: &b, world_from_object: DMat4::from_translation(*t) * DMat4::from_rotation_y(0.4) })
            .collect();
        let support = [(DVec3::ZERO, DVec3::Y); 3];
        let light = Vec3::new(0.8, -1.0, 0.1).normalize();
        let contact = 0.35;
        let shadow = ShadowReach::new(light, 0.004, 2.0);
        let feet = footprints(&objects, &support, contact);
        let rects = v.shade_rects(&objects, &support, &feet, 1, Some(shadow));
        let (mut inside, mut outside) = (0, 0);
        for y in 0..v.height {
            for x in 0..v.width {
                let n = covers(&rects, x, y);
                assert!(n <= 1, "pixel ({x}, {y}) in {n} rectangles");
                inside += n;
                // The plane point seen through the pixel centre, found independently of the
                // regions: it must be far from every footprint and out of every shadow.
                let ray = v.camera_from_world.inverse().transform_vector3(v.intrinsics.ray(DVec2::new(x as f64 + 0.5, y as f64 + 0.5)));
                let eye = v.camera_from_world.inverse().transform_point3(DVec3::ZERO);
                if n == 1 || ray.y >= 0.0 {
                    continue;
                }
                outside += 1;
                let p = eye + ray * (-eye.y / ray.y);
                for (o, f) in objects.iter().zip(&feet) {
                    let d = p - Vec3::from_slice(&f.centre_radius[..3]).as_dvec3();
                    let (da, db) = (d.dot(Vec3::from_slice(&f.axis_a[..3]).as_dvec3()), d.dot(Vec3::from_slice(&f.axis_b[..3]).as_dvec3()));
                    let gap = DVec2::new((da.abs() - f.axis_a[3] as f64).max(0.0), (db.abs() - f.axis_b[3] as f64).max(0.0)).length();
                    assert!(gap >= CONTACT_REACH_FALLOFFS * f.centre_radius[3] as f64, "pixel ({x}, {y}) is near a footprint");
                    // Not in the shadow: the ray back toward the light passes farther than the
                    // lookup's reach from the object's box (sphere-traced in the object's frame).
                    let object_from_world = o.world_from_object.inverse();
                    let (q, d) = (object_from_world.transform_point3(p), object_from_world.transform_vector3(-light.as_dvec3()));
                    let (lo, hi) = (o.mesh.centre - o.mesh.half_extent, o.mesh.centre + o.mesh.half_extent);
                    let mut t = 0.0;
                    while t < 3.0 {
                        let at = q + d * t;
                        let gap = (at - at.clamp(lo.as_dvec3(), hi.as_dvec3())).length();
                        assert!(gap > shadow.blur_m, "pixel ({x}, {y}) may be in a shadow");
                        t += (gap - shadow.blur_m).max(1e-4);
                    }
                }
            }
        }
        // Three objects, two of them close: far fewer pixels than their bounding rectangle.
        assert!(inside > 0 && outside > 0);
        assert!(rects.len() > 1, "{rects:?}");
        let span = |r: &[Rect]| {
            let (x0, y0) = (r.iter().map(|r| r.x).min().unwrap(), r.iter().map(|r| r.y).min().unwrap());
            let (x1, y1) = (r.iter().map(Rect::right).max().unwrap(), r.iter().map(Rect::bottom).max().unwrap());
            (x1 - x0) as usize * (y1 - y0) as usize
        };
        assert!(inside * 10 < span(&rects) * 9, "{inside} pixels of {}", span(&rects));
        // Several planes: the whole image.
        assert_eq!(v.shade_rects(&objects, &support, &feet, 2, None), vec![Rect::new(0, 0, 640, 480)]);
    }

    #[test]
    fn disjoint_rects_cover_the_same_pixels_once() {
        let rects = vec![
            Rect::new(0, 0, 10, 10),
            Rect::new(5, 5, 10, 10),
            Rect::new(2, 2, 3, 3),
            Rect::new(20, 0, 5, 30),
            Rect::new(0, 8, 40, 2),
            Rect::new(7, 0, 1, 1),
            Rect::new(3, 3, 0, 9),
        ];
        let out = disjoint(merge_where_no_dearer(rects.clone()));
        for y in 0..40 {
            for x in 0..50 {
                let want = covers(&rects, x, y) > 0;
                assert_eq!(covers(&out, x, y), want as usize, "pixel ({x}, {y}) in {out:?}");
            }
        }
        // A staircase of overlapping rectangles splits into many pieces: past the cap, one
        // bounding rectangle holds them all.
        let stairs: Vec<Rect> = (0..200).map(|i| Rect::new(i, i, 40, 40)).collect();
        assert_eq!(disjoint(stairs), vec![Rect::new(0, 0, 239, 239)]);
        // One inside another merges; apart they stay apart.
        assert_eq!(merge_where_no_dearer(vec![Rect::new(0, 0, 10, 10), Rect::new(2, 2, 3, 3)]), vec![Rect::new(0, 0, 10, 10)]);
        assert_eq!(merge_where_no_dearer(vec![Rect::new(0, 0, 10, 10), Rect::new(20, 20, 3, 3)]).len(), 2);
    }

    #[test]
    fn contact_occlusion_past_its_reach_is_below_half_a_shade_step() {
        let per_object = (-CONTACT_REACH_FALLOFFS * CONTACT_REACH_FALLOFFS).exp();
        assert!(1.0 - (1.0 - per_object).powi(MAX_FOOTPRINTS as i32) < 0.5 / 255.0);
    }

    #[test]
    fn footprints_are_the_box_base_in_the_plane() {
        let b = cube();
        let turn = DMat4::from_rotation_y(0.5);
        let f = footprints(&[Placed { mesh: &b, world_from_object: turn }], &[(DVec3::ZERO, DVec3::Y)], 0.35);
        assert_eq!(f.len(), 1);
        let f = f[0];
        assert!((f.axis_a[3] - 0.1).abs() < 1e-6 && (f.axis_b[3] - 0.05).abs() < 1e-6);
        assert!((f.centre_radius[3] - 0.35 * 2.0 * 0.05).abs() < 1e-6);
        assert!(f.centre_radius[1].abs() < 1e-7, "on the plane");
        let a = turn.transform_vector3(DVec3::X).as_vec3();
        assert!((Vec3::new(f.axis_a[0], f.axis_a[1], f.axis_a[2]) - a).length() < 1e-6);
    }

    #[test]
    fn a_box_on_its_side_has_the_projected_box_as_footprint() {
        let b = cube(); // half extents 0.1, 0.1, 0.05
                        // On its side (its x vertical), then leaning 0.2 rad about the world x.
        let turn = DMat4::from_rotation_x(0.2) * DMat4::from_rotation_z(std::f64::consts::FRAC_PI_2);
        let f = footprints(&[Placed { mesh: &b, world_from_object: turn }], &[(DVec3::ZERO, DVec3::Y)], 0.35)[0];
        let (a, bb) = (Vec3::from_slice(&f.axis_a[..3]), Vec3::from_slice(&f.axis_b[..3]));
        assert!(a.y.abs() < 1e-6 && bb.y.abs() < 1e-6 && a.dot(bb).abs() < 1e-6, "in the plane and square: {a} {bb}");
        // Along world x: the object's y (0.1); along z: its z (0.05) and x (0.1) leaning by 0.2 rad.
        assert!((f.axis_a[3] - 0.1).abs() < 1e-6, "{f:?}");
        let expected_b = 0.05 * 0.2f64.cos() + 0.1 * 0.2f64.sin();
        assert!((f.axis_b[3] as f64 - expected_b).abs() < 1e-6, "{f:?}");
    }

    #[test]
    fn only_objects_others_reach_may_be_occluded() {
        let rects = [Rect::new(0, 0, 10, 10), Rect::new(5, 5, 10, 10), Rect::new(100, 100, 5, 5), Rect::new(0, 0, 0, 0)];
        assert_eq!(may_be_occluded(&rects, &[]), vec![true, true, false, false]);
        // A holdout over the third: it may be hidden too.
        assert_eq!(may_be_occluded(&rects, &[rects[2]]), vec![true, true, true, false]);
    }

    #[test]
    fn the_detail_level_moves_no_surface_point_more_than_the_limit() {
        use rand::{Rng, SeedableRng};
        let mesh = cube();
        let errors = [0.0, 0.0005, 0.002, 0.008, 0.03];
        let v = view();
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
        let mut chosen = Vec::new();
        for &(distance, lateral, scale) in &[(0.3, 0.0, 1.0), (1.0, 0.4, 1.0), (2.5, -1.0, 1.5), (6.0, 2.0, 0.7), (20.0, 0.0, 1.0)] {
            // Along the view ray through a point `lateral` metres to the side.
            let camera_point = DVec3::new(lateral, 0.1, -distance);
            let world_from_object = v.camera_from_world.inverse()
                * DMat4::from_scale_rotation_translation(DVec3::splat(scale), glam::DQuat::from_rotation_y(0.7), camera_point);
            let placed = Placed { mesh: &mesh, world_from_object };
            let level = placed.detail_level(&errors, &v.camera_from_world, &v.intrinsics, 0.25);
            chosen.push(level);
            // Brute force: points of the mesh's sphere moved by the level's error (scaled as
            // the pose scales it) in random directions, projected.
            let camera_from_object = v.camera_from_world * world_from_object;
            let moved = errors[level] as f64 * scale;
            for _ in 0..4000 {
                let offset = DVec3::new(rng.random_range(-1.0..1.0), rng.random_range(-1.0..1.0), rng.random_range(-1.0..1.0));
                let p = camera_from_object
                    .transform_point3(mesh.centre.as_dvec3() + offset.normalize_or_zero() * mesh.radius as f64 * rng.random::<f64>());
                let d = DVec3::new(rng.random_range(-1.0..1.0), rng.random_range(-1.0..1.0), rng.random_range(-1.0..1.0))
                    .normalize_or_zero()
                    * moved;
                let shift = v.intrinsics.project(p + d).unwrap().distance(v.intrinsics.project(p).unwrap());
                assert!(shift <= 0.25 + 1e-9, "level {level} at {distance} m moves a point {shift} px");
            }
            // Where the principal point and image size differ (the BOP export's tiles), the
            // same level.
            let tile = Intrinsics { cx: v.intrinsics.cx - 640.0, cy: v.intrinsics.cy + 480.0, ..v.intrinsics };
            assert_eq!(placed.detail_level(&errors, &v.camera_from_world, &tile, 0.25), level);
            assert_eq!(placed.detail_level(&errors, &v.camera_from_world, &v.intrinsics, 0.0), 0, "0 px: the full mesh");
        }
        assert_eq!(chosen[0], 0, "near: full detail");
        assert!(chosen.windows(2).all(|w| w[0] <= w[1]) && chosen[4] >= 3, "coarser with distance: {chosen:?}");
        // Reaching the near plane: the full mesh.
        let at_camera =
            Placed { mesh: &mesh, world_from_object: v.camera_from_world.inverse() * DMat4::from_translation(DVec3::new(0.0, 0.0, -0.05)) };
        assert_eq!(at_camera.detail_level(&errors, &v.camera_from_world, &v.intrinsics, 4.0), 0);
    }

    #[test]
    fn coverage_rects_are_whole_words_disjoint_and_hold_every_object_pixel() {
        let rects =
            [Rect::new(3, 2, 10, 5), Rect::new(9, 4, 7, 9), Rect::new(0, 30, 1, 1), Rect::new(21, 0, 0, 4), Rect::new(37, 10, 3, 3)];
        let out = coverage_rects(&rects);
        assert!(out.iter().all(|r| r.x % 4 == 0 && r.w % 4 == 0), "{out:?}");
        for y in 0..45 {
            for x in 0..45 {
                assert!(covers(&out, x, y) <= 1, "pixel ({x}, {y}) twice in {out:?}");
                if covers(&rects, x, y) > 0 {
                    assert_eq!(covers(&out, x, y), 1, "pixel ({x}, {y}) of an object left out of {out:?}");
                }
            }
        }
        assert!(coverage_rects(&[Rect::new(5, 5, 0, 3)]).is_empty(), "an empty rectangle resolves nothing");
    }
}
