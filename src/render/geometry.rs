//! The renderer's CPU geometry: where on screen and in the light's view the objects can
//! be, so every pass touches only the pixels and texels it must. Pure functions of the
//! objects' bounds and the camera, tested without a GPU.

use crate::conventions::Intrinsics;
use bytemuck::{Pod, Zeroable};
use glam::{DMat4, DVec3, Mat4, Vec3};

/// Near and far planes of the camera's clip space, metres.
pub const NEAR: f64 = 0.02;
pub const FAR: f64 = 100.0;
/// How far behind the objects (along the light) the shadow map still sees receivers, metres.
const SHADOW_REACH_M: f32 = 30.0;
/// Depth bias of shadow lookups, metres along the light (with the normal offset, against acne).
const SHADOW_BIAS_M: f32 = 0.004;
/// Most contact-shadow footprints the plane pass takes (shaders/plane.wgsl).
pub const MAX_FOOTPRINTS: usize = 32;

/// What the CPU keeps of a mesh's shape at upload (canonical frame).
pub struct MeshBounds {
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
    pub fn of(positions: Vec<Vec3>) -> MeshBounds {
        let (lo, hi) = positions.iter().fold((Vec3::splat(f32::MAX), Vec3::splat(f32::MIN)), |(lo, hi), p| (lo.min(*p), hi.max(*p)));
        let centre = (lo + hi) * 0.5;
        let radius = positions.iter().map(|p| p.distance(centre)).fold(0.0f32, f32::max);
        MeshBounds { positions, centre, half_extent: (hi - lo) * 0.5, radius }
    }
}

/// One drawn object: its mesh's bounds and `world_from_object` (uniform scale included).
#[derive(Clone, Copy)]
pub struct Placed<'a> {
    pub mesh: &'a MeshBounds,
    pub world_from_object: DMat4,
}

impl Placed<'_> {
    /// The bounding sphere in the world.
    pub fn world_sphere(&self) -> (DVec3, f64) {
        let m = self.world_from_object;
        let scale = m.x_axis.truncate().length().max(m.y_axis.truncate().length()).max(m.z_axis.truncate().length());
        (m.transform_point3(self.mesh.centre.as_dvec3()), self.mesh.radius as f64 * scale)
    }

    /// Bounds [u0, v0, u1, v1] of the projected mesh, not clipped to the image; `None` when
    /// part of it lies behind the near plane (it is clipped there, so it is truncated).
    pub fn projected_bounds(&self, camera_from_world: &DMat4, k: &Intrinsics) -> Option<[f64; 4]> {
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
pub struct ShadowFit {
    /// Orthographic light view-projection (wgpu depth 0..1).
    pub light_view_proj: Mat4,
    /// One shadow texel in metres.
    pub texel_m: f32,
    /// Depth bias in the light's NDC units.
    pub bias: f32,
}

/// The shadow map around the objects' bounding spheres for light travelling along
/// `light_dir` (unit); `None` with nothing to cast.
pub fn fit_shadow_map(objects: &[Placed], light_dir: Vec3, map_size: u32) -> Option<ShadowFit> {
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
pub struct View {
    pub intrinsics: Intrinsics,
    pub camera_from_world: DMat4,
    pub width: u32,
    pub height: u32,
}

impl View {
    /// The pixel rectangle [x, y, w, h] around projected bounds (a pixel of margin), clipped
    /// to the image; the whole image when the mesh reaches behind the camera.
    pub fn screen_rect(&self, bounds: Option<[f64; 4]>) -> [u32; 4] {
        let Some([u0, v0, u1, v1]) = bounds else {
            return [0, 0, self.width, self.height];
        };
        let (u0, v0) = (u0 - 1.0, v0 - 1.0);
        let x0 = u0.floor().clamp(0.0, self.width as f64) as u32;
        let y0 = v0.floor().clamp(0.0, self.height as f64) as u32;
        let x1 = (u1.ceil() + 1.0).clamp(0.0, self.width as f64) as u32;
        let y1 = (v1.ceil() + 1.0).clamp(0.0, self.height as f64) as u32;
        [x0, y0, x1.saturating_sub(x0), y1.saturating_sub(y0)]
    }

    /// The pixel rectangle [x, y, w, h] where the objects can darken their planes: around
    /// each object's footprint (contact reach) and its shadow cast along the light onto its
    /// plane. `support`: the plane each object stands on (point, unit normal); `shadow_dir`:
    /// the light's direction when shadows are on. The whole image when a point of it is
    /// behind the camera or there are several planes (a shadow may fall on another one).
    pub fn shade_rect(
        &self,
        objects: &[Placed],
        support: &[(DVec3, DVec3)],
        planes: usize,
        contact_radius: f32,
        shadow_dir: Option<Vec3>,
    ) -> [u32; 4] {
        let full = [0, 0, self.width, self.height];
        if planes != 1 {
            return full;
        }
        let mut b = [f64::INFINITY, f64::INFINITY, f64::NEG_INFINITY, f64::NEG_INFINITY];
        for (object, (p0, n)) in objects.iter().zip(support) {
            for (centre, radius) in shade_discs(object, *p0, *n, contact_radius, shadow_dir) {
                let u = n.any_orthonormal_vector();
                let v = n.cross(u);
                for (su, sv) in [(-1.0, -1.0), (1.0, -1.0), (1.0, 1.0), (-1.0, 1.0)] {
                    let w = centre + (u * su + v * sv) * radius;
                    let pc = self.camera_from_world.transform_point3(w);
                    if -pc.z < NEAR {
                        return full;
                    }
                    let Some(uv) = self.intrinsics.project(pc) else { return full };
                    b = [b[0].min(uv.x), b[1].min(uv.y), b[2].max(uv.x), b[3].max(uv.y)];
                }
            }
        }
        if !b[0].is_finite() {
            return [0, 0, 0, 0];
        }
        self.screen_rect(Some(b))
    }
}

/// Discs (centre, radius) on an object's plane that hold all it darkens there: around its
/// footprint, and around its shadow when the light reaches the plane from above.
fn shade_discs(object: &Placed, p0: DVec3, n: DVec3, contact_radius: f32, shadow_dir: Option<Vec3>) -> Vec<(DVec3, f64)> {
    let (c, r) = object.world_sphere();
    let mut discs = vec![(c - n * (c - p0).dot(n), r * (1.0 + 2.0 * contact_radius as f64))];
    if let Some(l) = shadow_dir.map(|l| l.as_dvec3()) {
        let ln = l.dot(n);
        if ln < -1e-3 {
            let t = (p0 - c).dot(n) / ln;
            discs.push((c + l * t, r / -ln + r));
        }
    }
    discs
}

/// An object's footprint on its plane for contact shadows (the shaders' layout): its box
/// projected into the plane, with the contact falloff radius.
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq, Pod, Zeroable)]
pub struct Footprint {
    /// World centre on the plane; w: falloff radius, metres.
    pub centre_radius: [f32; 4],
    /// Unit axis in the plane (along the object's x when it stands); w: half length.
    pub axis_a: [f32; 4],
    /// Unit axis in the plane, square to `axis_a`; w: half length.
    pub axis_b: [f32; 4],
}

/// Footprints of the objects (at most [`MAX_FOOTPRINTS`]) on the planes they stand on.
pub fn footprints(objects: &[Placed], support: &[(DVec3, DVec3)], contact_radius: f32) -> Vec<Footprint> {
    objects
        .iter()
        .zip(support)
        .take(MAX_FOOTPRINTS)
        .map(|(o, (point, normal))| {
            let m = o.world_from_object;
            let centre = m.transform_point3(o.mesh.centre.as_dvec3());
            let on_plane = centre - *normal * (centre - *point).dot(*normal);
            let (a, ha, b, hb) = footprint_axes(&m, o.mesh.half_extent.as_dvec3(), *normal);
            let radius = contact_radius as f64 * 2.0 * ha.min(hb);
            Footprint {
                centre_radius: on_plane.as_vec3().extend(radius.max(1e-3) as f32).to_array(),
                axis_a: a.as_vec3().extend(ha as f32).to_array(),
                axis_b: b.as_vec3().extend(hb as f32).to_array(),
            }
        })
        .collect()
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
pub fn may_be_occluded(rects: &[[u32; 4]]) -> Vec<bool> {
    let overlaps = |a: [u32; 4], b: [u32; 4]| a[0] < b[0] + b[2] && b[0] < a[0] + a[2] && a[1] < b[1] + b[3] && b[1] < a[1] + a[3];
    (0..rects.len())
        .map(|i| rects[i][2] > 0 && rects[i][3] > 0 && (0..rects.len()).any(|j| j != i && overlaps(rects[i], rects[j])))
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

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
        let [x, y, w, h] = v.screen_rect(Some(bounds));
        // A pixel of margin on every side.
        assert!(
            x as f64 <= bounds[0] - 1.0
                && (x + w) as f64 >= bounds[2] + 1.0
                && y as f64 <= bounds[1] - 1.0
                && (y + h) as f64 >= bounds[3] + 1.0
        );
        // Clipped to the image, and the whole image for a mesh behind the camera.
        assert_eq!(v.screen_rect(Some([-50.0, -50.0, 10.0, 10.0])), [0, 0, 11, 11]);
        assert_eq!(v.screen_rect(Some([700.0, 10.0, 800.0, 20.0]))[2], 0);
        assert_eq!(v.screen_rect(None), [0, 0, 640, 480]);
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

    #[test]
    fn the_shade_rect_holds_the_footprint_and_the_shadow() {
        let b = cube();
        let v = view();
        let objects = [Placed { mesh: &b, world_from_object: DMat4::IDENTITY }];
        let support = [(DVec3::ZERO, DVec3::Y)];
        let light = Vec3::new(1.0, -1.0, 0.0).normalize();
        let without = v.shade_rect(&objects, &support, 1, 0.35, None);
        let with = v.shade_rect(&objects, &support, 1, 0.35, Some(light));
        // The shadow falls toward +x: the rectangle grows that way.
        assert!(with[0] <= without[0] && with[0] + with[2] > without[0] + without[2], "{without:?} {with:?}");
        let centre = v.intrinsics.project(v.camera_from_world.transform_point3(DVec3::ZERO)).unwrap();
        assert!(centre.x > without[0] as f64 && centre.x < (without[0] + without[2]) as f64);
        assert_eq!(v.shade_rect(&objects, &support, 2, 0.35, None), [0, 0, 640, 480]);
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
        let rects = [[0, 0, 10, 10], [5, 5, 10, 10], [100, 100, 5, 5], [0, 0, 0, 0]];
        assert_eq!(may_be_occluded(&rects), vec![true, true, false, false]);
    }
}
