//! The conventions every module shares (see DESIGN.md): frames, projection, box
//! keypoints, NOCS. This is the only place they are written down in code.
//!
//! - World: the AR session's frame, metres, right-handed, +y up.
//! - Camera: x right, y up, looking along −z; a pose is `world_from_camera`.
//! - Image: origin at the top-left corner of the top-left pixel, u right, v down,
//!   pixel centres at (i + 0.5, j + 0.5).
//! - Object: box centred on the origin, +y up, +z front, +x = y × z.

use glam::{DMat3, DMat4, DVec2, DVec3};
use serde::{Deserialize, Serialize};

/// Pinhole intrinsics in pixels of the image as stored.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Intrinsics {
    pub fx: f64,
    pub fy: f64,
    pub cx: f64,
    pub cy: f64,
}

impl Intrinsics {
    /// From a row-major 3×3 `K = [fx 0 cx; 0 fy cy; 0 0 1]`.
    pub fn from_matrix(k: &[[f64; 3]; 3]) -> Self {
        Self { fx: k[0][0], fy: k[1][1], cx: k[0][2], cy: k[1][2] }
    }

    pub fn to_matrix(&self) -> [[f64; 3]; 3] {
        [[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]]
    }

    /// Projects a camera-frame point; `None` when it is not in front of the camera.
    pub fn project(&self, p: DVec3) -> Option<DVec2> {
        (p.z < 0.0).then(|| self.project_any(p))
    }

    /// The projection formula applied whatever the sign of Z (a point behind the camera
    /// lands mirrored): labels keep every keypoint's projection, truncated or not.
    pub fn project_any(&self, p: DVec3) -> DVec2 {
        let depth = -p.z;
        DVec2::new(self.cx + self.fx * p.x / depth, self.cy - self.fy * p.y / depth)
    }

    /// The camera-frame point at `depth` (= −Z) metres behind pixel `uv`.
    pub fn unproject(&self, uv: DVec2, depth: f64) -> DVec3 {
        DVec3::new((uv.x - self.cx) / self.fx * depth, -(uv.y - self.cy) / self.fy * depth, -depth)
    }

    /// The unit ray direction (camera frame) through pixel `uv`.
    pub fn ray(&self, uv: DVec2) -> DVec3 {
        self.unproject(uv, 1.0).normalize()
    }

    /// These intrinsics (of a `from`-sized image) for the image resampled to `to`: exact, as
    /// pixel coordinates are measured from the top-left corner of the top-left pixel.
    pub fn scaled(&self, from: (u32, u32), to: (u32, u32)) -> Intrinsics {
        let (sx, sy) = (to.0 as f64 / from.0 as f64, to.1 as f64 / from.1 as f64);
        Intrinsics { fx: self.fx * sx, fy: self.fy * sy, cx: self.cx * sx, cy: self.cy * sy }
    }

    pub fn is_valid(&self) -> bool {
        [self.fx, self.fy, self.cx, self.cy].iter().all(|v| v.is_finite()) && self.fx > 0.0 && self.fy > 0.0
    }

    /// The clip-space matrix that makes the rasterizer agree with [`Intrinsics::project`]:
    /// NDC x = 2u/W − 1, NDC y = 1 − 2v/H, depth 0 at `near` and 1 at `far` (wgpu clip space).
    pub fn clip_from_camera(&self, width: u32, height: u32, near: f64, far: f64) -> DMat4 {
        let (w, h) = (width as f64, height as f64);
        let a = -far / (far - near);
        let b = -far * near / (far - near);
        // Columns (glam is column-major). Row i of the clip vector is row i below.
        // clip_x = (2fx/W)·X − (2cx/W − 1)·Z ; clip_y = (2fy/H)·Y − (1 − 2cy/H)·Z
        // clip_z = a·Z + b ; clip_w = −Z
        #[rustfmt::skip]
        let cols = [
            2.0 * self.fx / w,          0.0,                        0.0, 0.0,
            0.0,                        2.0 * self.fy / h,          0.0, 0.0,
            -(2.0 * self.cx / w - 1.0), -(1.0 - 2.0 * self.cy / h), a,   -1.0,
            0.0,                        0.0,                        b,   0.0,
        ];
        DMat4::from_cols_array(&cols)
    }
}

/// OpenGL-style projection as ARKit reports `projection_matrix` (and Objectron stores it):
/// the same x and y as [`Intrinsics::clip_from_camera`], NDC depth −1 at `near`, +1 at `far`.
pub const AR_PROJECTION_NEAR: f64 = 0.001;
pub const AR_PROJECTION_FAR: f64 = 1000.0;

impl Intrinsics {
    pub fn gl_projection(&self, width: u32, height: u32, near: f64, far: f64) -> DMat4 {
        let mut m = self.clip_from_camera(width, height, near, far);
        m.z_axis.z = -(far + near) / (far - near);
        m.w_axis.z = -2.0 * far * near / (far - near);
        m
    }
}

/// How a stored image is turned relative to the camera sensor. AR sessions report
/// intrinsics and poses for the sensor's landscape image; a phone held upright stores
/// portrait video, the sensor image turned a quarter turn.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum ImageRotation {
    /// Stored as the sensor sees it.
    None,
    /// Stored image = sensor image turned 90° clockwise (sensor top edge becomes the right edge).
    Clockwise,
    /// Stored image = sensor image turned 90° counter-clockwise.
    Counterclockwise,
}

impl ImageRotation {
    /// `sensor_camera_from_stored_camera`: a turn about the optical axis, so that the stored
    /// camera's x and y run along the stored image's u and −v.
    pub fn sensor_from_stored(self) -> DMat4 {
        match self {
            ImageRotation::None => DMat4::IDENTITY,
            ImageRotation::Clockwise => DMat4::from_rotation_z(std::f64::consts::FRAC_PI_2),
            ImageRotation::Counterclockwise => DMat4::from_rotation_z(-std::f64::consts::FRAC_PI_2),
        }
    }

    /// Size of the stored image of a `width × height` sensor image.
    pub fn stored_size(self, width: f64, height: f64) -> (f64, f64) {
        match self {
            ImageRotation::None => (width, height),
            _ => (height, width),
        }
    }

    /// Sensor intrinsics (for a `width × height` sensor image) as intrinsics of the stored image.
    pub fn stored_intrinsics(self, k: &Intrinsics, width: f64, height: f64) -> Intrinsics {
        match self {
            ImageRotation::None => *k,
            // u' = H − v, v' = u
            ImageRotation::Clockwise => Intrinsics { fx: k.fy, fy: k.fx, cx: height - k.cy, cy: k.cx },
            // u' = v, v' = W − u
            ImageRotation::Counterclockwise => Intrinsics { fx: k.fy, fy: k.fx, cx: k.cy, cy: width - k.cx },
        }
    }
}

/// Objectron's normalized 2D point: `(u/W, v/H, −Z)`.
pub fn normalized_point(uv: DVec2, depth: f64, width: u32, height: u32) -> [f64; 3] {
    [uv.x / width as f64, uv.y / height as f64, depth]
}

/// Signs of the 8 box vertices in Objectron/MediaPipe order (keypoints 1..=8).
pub const BOX_VERTEX_SIGNS: [[f64; 3]; 8] = [
    [-1.0, -1.0, -1.0],
    [-1.0, -1.0, 1.0],
    [-1.0, 1.0, -1.0],
    [-1.0, 1.0, 1.0],
    [1.0, -1.0, -1.0],
    [1.0, -1.0, 1.0],
    [1.0, 1.0, -1.0],
    [1.0, 1.0, 1.0],
];

/// The 12 box edges as keypoint indices (1-based: 0 is the centre).
#[rustfmt::skip]
pub const BOX_EDGES: [[usize; 2]; 12] = [
    [1, 2], [3, 4], [5, 6], [7, 8], // along z
    [1, 3], [2, 4], [5, 7], [6, 8], // along y
    [1, 5], [2, 6], [3, 7], [4, 8], // along x
];

/// An oriented box: `R · diag(scale) · unit_vertex + t`, unit vertices at ±½.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct OrientedBox {
    pub rotation: DMat3,
    pub translation: DVec3,
    pub scale: DVec3,
}

impl OrientedBox {
    /// The 9 keypoints: centre, then the 8 vertices in [`BOX_VERTEX_SIGNS`] order.
    pub fn keypoints(&self) -> [DVec3; 9] {
        let mut out = [self.translation; 9];
        for (i, s) in BOX_VERTEX_SIGNS.iter().enumerate() {
            let local = DVec3::new(s[0], s[1], s[2]) * 0.5 * self.scale;
            out[i + 1] = self.rotation * local + self.translation;
        }
        out
    }

    /// Where a camera at `eye` (in the box's frame of reference) is seen from the object:
    /// azimuth in degrees in [0, 360) about its +y, 0 in front of its toe (+z), 90 toward +x;
    /// elevation in degrees above its horizon (its xz plane), 90 straight above.
    pub fn viewpoint_of(&self, eye: DVec3) -> (f64, f64) {
        let c = self.rotation.transpose() * (eye - self.translation);
        let azimuth = c.x.atan2(c.z).to_degrees().rem_euclid(360.0);
        let elevation = (c.y / c.length().max(1e-12)).clamp(-1.0, 1.0).asin().to_degrees();
        (azimuth, elevation)
    }

    /// The same box seen from another frame: `frame_from_here · box`.
    pub fn transformed(&self, frame_from_here: &DMat4) -> Self {
        let r = DMat3::from_mat4(*frame_from_here);
        Self { rotation: r * self.rotation, translation: frame_from_here.transform_point3(self.translation), scale: self.scale }
    }
}

/// NOCS of an object-frame point for a box centred on the origin with size `scale`:
/// `p / ‖diagonal‖ + 0.5`.
pub fn nocs_from_object(p_obj: DVec3, scale: DVec3) -> DVec3 {
    p_obj / scale.length() + DVec3::splat(0.5)
}

/// Inverse of [`nocs_from_object`].
pub fn object_from_nocs(nocs: DVec3, scale: DVec3) -> DVec3 {
    (nocs - DVec3::splat(0.5)) * scale.length()
}

/// Row-major 4×4 (as stored in JSON) to glam.
pub fn mat4_from_rows(rows: &[[f64; 4]; 4]) -> DMat4 {
    DMat4::from_cols_array_2d(rows).transpose()
}

pub fn mat4_to_rows(m: &DMat4) -> [[f64; 4]; 4] {
    m.transpose().to_cols_array_2d()
}

pub fn mat3_to_rows(m: &DMat3) -> [[f64; 3]; 3] {
    m.transpose().to_cols_array_2d()
}

pub fn mat3_from_rows(rows: &[[f64; 3]; 3]) -> DMat3 {
    DMat3::from_cols_array_2d(rows).transpose()
}

/// OpenCV's camera axes (x right, y down, z forward: BOP, COLMAP) from arsynth's (x right,
/// y up, looking down −z): y and z flipped.
pub const OPENCV_FROM_CAMERA: DMat3 = DMat3::from_cols(DVec3::X, DVec3::NEG_Y, DVec3::NEG_Z);

/// A BOP model's frame from the canonical object frame: BOP puts the upright object's up on
/// +z (canonical +y), so canonical (x, y, z) is BOP (x, −z, y); the origin, the box centre,
/// is the same.
pub const BOP_MODEL_FROM_CANONICAL: DMat3 = DMat3::from_cols(DVec3::X, DVec3::Z, DVec3::NEG_Y);

/// The nearest exactly rigid transform to an almost rigid `m` (rotation part replaced by
/// its nearest rotation, via SVD). AR logs store poses to a few decimals, so their
/// rotations are orthonormal only to ~1e-6; labels derived from them must be exact.
pub fn orthonormalized(m: &DMat4) -> DMat4 {
    let r = DMat3::from_mat4(*m);
    let a = nalgebra::Matrix3::from_fn(|i, j| r.col(j)[i]);
    let svd = a.svd(true, true);
    let (Some(u), Some(vt)) = (svd.u, svd.v_t) else { return *m };
    let mut nearest = u * vt;
    if nearest.determinant() < 0.0 {
        let mut d = nalgebra::Matrix3::identity();
        d[(2, 2)] = -1.0;
        nearest = u * d * vt;
    }
    let rot = DMat3::from_cols_array(&std::array::from_fn(|k| nearest[(k % 3, k / 3)]));
    DMat4::from_cols(rot.x_axis.extend(0.0), rot.y_axis.extend(0.0), rot.z_axis.extend(0.0), m.w_axis.truncate().extend(1.0))
}

/// How far from rigid a pose read from a file may be and still be taken as rigid (then made
/// exactly so by [`orthonormalized`]): the largest entry of RᵀR − I and of the last row less
/// (0 0 0 1). Float32 poses (ARKit, every phone app) are orthonormal to about 1e-7 and their
/// last row reads 0.99999994; poses logged to 6 decimals are off by about 1e-6. A scale or
/// shear of 0.1 % is refused.
pub const RIGID_TOLERANCE: f64 = 1e-3;

/// How far `m` is from a rigid transform (see [`RIGID_TOLERANCE`]); infinite when it holds a
/// non-finite value or turns a right-handed frame into a left-handed one.
pub fn rigid_error(m: &DMat4) -> f64 {
    if !m.to_cols_array().iter().all(|v| v.is_finite()) {
        return f64::INFINITY;
    }
    let r = DMat3::from_mat4(*m);
    if r.determinant() <= 0.0 {
        return f64::INFINITY;
    }
    let rotation = (r.transpose() * r - DMat3::IDENTITY).to_cols_array().iter().fold(0.0f64, |e, v| e.max(v.abs()));
    let row3 = (m.row(3) - glam::DVec4::new(0.0, 0.0, 0.0, 1.0)).abs().max_element();
    rotation.max(row3)
}

/// True when `m` is a finite rigid transform within [`RIGID_TOLERANCE`].
pub fn is_rigid(m: &DMat4) -> bool {
    rigid_error(m) < RIGID_TOLERANCE
}

/// A signed axis of a source frame (`"+x"`, `"-z"`, …), as meshes and sidecars name them.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum Axis {
    #[serde(rename = "+x")]
    PosX,
    #[serde(rename = "-x")]
    NegX,
    #[serde(rename = "+y")]
    PosY,
    #[serde(rename = "-y")]
    NegY,
    #[serde(rename = "+z")]
    PosZ,
    #[serde(rename = "-z")]
    NegZ,
}

impl Axis {
    pub const ALL: [Axis; 6] = [Axis::PosX, Axis::NegX, Axis::PosY, Axis::NegY, Axis::PosZ, Axis::NegZ];
    pub fn vector(self) -> DVec3 {
        match self {
            Axis::PosX => DVec3::X,
            Axis::NegX => DVec3::NEG_X,
            Axis::PosY => DVec3::Y,
            Axis::NegY => DVec3::NEG_Y,
            Axis::PosZ => DVec3::Z,
            Axis::NegZ => DVec3::NEG_Z,
        }
    }
    pub fn index(self) -> usize {
        match self {
            Axis::PosX | Axis::NegX => 0,
            Axis::PosY | Axis::NegY => 1,
            Axis::PosZ | Axis::NegZ => 2,
        }
    }
    pub fn from_index(index: usize, positive: bool) -> Axis {
        Axis::ALL[index * 2 + usize::from(!positive)]
    }
    pub fn name(self) -> &'static str {
        ["+x", "-x", "+y", "-y", "+z", "-z"][Axis::ALL.iter().position(|a| *a == self).unwrap()]
    }
}

/// Most objects in one frame: the renderer's visibility layers, and far below the mask's
/// 16-bit ids.
pub const MAX_OBJECTS_PER_FRAME: usize = 32;

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn opencv_and_bop_model_axes() {
        // In front of arsynth's camera and above its centre: OpenCV's z > 0 and y < 0.
        let p = OPENCV_FROM_CAMERA * DVec3::new(0.1, 0.2, -1.0);
        assert_eq!(p, DVec3::new(0.1, -0.2, 1.0));
        assert_eq!(OPENCV_FROM_CAMERA.determinant(), 1.0);
        // The canonical up (+y) is BOP's +z; the toe (+z) is BOP's −y; a rotation.
        assert_eq!(BOP_MODEL_FROM_CANONICAL * DVec3::Y, DVec3::Z);
        assert_eq!(BOP_MODEL_FROM_CANONICAL * DVec3::Z, DVec3::NEG_Y);
        assert_eq!(BOP_MODEL_FROM_CANONICAL * DVec3::X, DVec3::X);
        assert_eq!(BOP_MODEL_FROM_CANONICAL.determinant(), 1.0);
    }

    #[test]
    fn orthonormalized_is_exactly_rigid_and_close() {
        let mut m =
            DMat4::from_rotation_translation(glam::DQuat::from_euler(glam::EulerRot::YXZ, 0.3, -0.2, 0.1), DVec3::new(1.0, 2.0, 3.0));
        m.x_axis.x += 2e-6; // as a pose log rounded to 6 decimals would be
        m.y_axis.z -= 1e-6;
        let o = orthonormalized(&m);
        let r = DMat3::from_mat4(o);
        let err = (r.transpose() * r - DMat3::IDENTITY).to_cols_array().iter().fold(0.0f64, |e, v| e.max(v.abs()));
        assert!(err < 1e-14 && (r.determinant() - 1.0).abs() < 1e-14);
        assert!((o.to_cols_array().iter().zip(m.to_cols_array()).map(|(a, b)| (a - b).abs()).fold(0.0, f64::max)) < 1e-5);
        assert_eq!(o.w_axis, m.w_axis);
        // A float32 pose: its last row 0.99999994, its rotation orthonormal to ~1e-7.
        let mut f = m;
        f.w_axis.w = 0.99999994;
        f.x_axis.w = 3e-8;
        assert!(is_rigid(&f) && rigid_error(&f) < 1e-5, "{}", rigid_error(&f));
        let exact = orthonormalized(&f);
        assert_eq!(exact.row(3), glam::DVec4::new(0.0, 0.0, 0.0, 1.0));
        // A scale of 1 %, a NaN, a mirror: not rigid.
        assert!(!is_rigid(&(m * DMat4::from_scale(DVec3::splat(1.01)))));
        assert!(!is_rigid(&(m * DMat4::from_scale(DVec3::new(1.0, 1.0, -1.0)))));
        f.y_axis.y = f64::NAN;
        assert!(rigid_error(&f).is_infinite());
    }

    #[test]
    fn projection_matches_design_formula() {
        let k = Intrinsics { fx: 500.0, fy: 480.0, cx: 320.0, cy: 240.0 };
        let p = DVec3::new(0.1, 0.2, -2.0);
        let uv = k.project(p).unwrap();
        assert!((uv.x - (320.0 + 500.0 * 0.1 / 2.0)).abs() < 1e-12);
        assert!((uv.y - (240.0 - 480.0 * 0.2 / 2.0)).abs() < 1e-12);
        assert!(k.project(DVec3::new(0.0, 0.0, 1.0)).is_none());
        let back = k.unproject(uv, 2.0);
        assert!((back - p).length() < 1e-12);
    }

    #[test]
    fn clip_matrix_agrees_with_pixel_projection() {
        let k = Intrinsics { fx: 512.0, fy: 505.0, cx: 318.3, cy: 243.9 };
        let (w, h) = (640u32, 480u32);
        let m = k.clip_from_camera(w, h, 0.05, 50.0);
        for p in [DVec3::new(0.3, -0.2, -1.5), DVec3::new(-0.7, 0.4, -3.0), DVec3::new(0.0, 0.0, -0.05)] {
            let clip = m * p.extend(1.0);
            let ndc = clip.truncate() / clip.w;
            let u = (ndc.x + 1.0) * 0.5 * w as f64;
            let v = (1.0 - ndc.y) * 0.5 * h as f64;
            let uv = k.project(p).unwrap();
            assert!((u - uv.x).abs() < 1e-9 && (v - uv.y).abs() < 1e-9);
            assert!(ndc.z >= -1e-12 && ndc.z <= 1.0);
        }
        let near = m * DVec3::new(0.0, 0.0, -0.05).extend(1.0);
        assert!((near.z / near.w).abs() < 1e-12);
        let far = m * DVec3::new(0.0, 0.0, -50.0).extend(1.0);
        assert!((far.z / far.w - 1.0).abs() < 1e-12);
    }

    #[test]
    fn gl_projection_gives_pixels_and_gl_depth() {
        let k = Intrinsics { fx: 500.0, fy: 520.0, cx: 330.0, cy: 235.0 };
        let m = k.gl_projection(640, 480, 0.01, 100.0);
        for p in [DVec3::new(0.1, -0.2, -1.0), DVec3::new(-0.3, 0.1, -2.5)] {
            let c = m * p.extend(1.0);
            let ndc = c.truncate() / c.w;
            let uv = k.project(p).unwrap();
            assert!((((ndc.x + 1.0) * 0.5 * 640.0) - uv.x).abs() < 1e-9);
            assert!((((1.0 - ndc.y) * 0.5 * 480.0) - uv.y).abs() < 1e-9);
        }
        let near = m * DVec3::new(0.0, 0.0, -0.01).extend(1.0);
        let far = m * DVec3::new(0.0, 0.0, -100.0).extend(1.0);
        assert!((near.z / near.w + 1.0).abs() < 1e-9 && (far.z / far.w - 1.0).abs() < 1e-9);
    }

    #[test]
    fn rotated_storage_projects_the_same_points_to_the_turned_pixels() {
        let (w, h) = (1920.0, 1440.0);
        let k = Intrinsics { fx: 1590.0, fy: 1588.0, cx: 955.0, cy: 718.0 };
        let p = DVec3::new(0.12, -0.07, -0.9); // sensor camera frame
        let uv = k.project(p).unwrap();
        for (rot, expect) in [
            (ImageRotation::None, uv),
            (ImageRotation::Clockwise, DVec2::new(h - uv.y, uv.x)),
            (ImageRotation::Counterclockwise, DVec2::new(uv.y, w - uv.x)),
        ] {
            let ks = rot.stored_intrinsics(&k, w, h);
            let stored_cam = rot.sensor_from_stored().inverse().transform_point3(p);
            let got = ks.project(stored_cam).unwrap();
            assert!((got - expect).length() < 1e-9, "{rot:?}: {got} vs {expect}");
        }
    }

    #[test]
    fn keypoint_order_is_objectron() {
        let b = OrientedBox { rotation: DMat3::IDENTITY, translation: DVec3::ZERO, scale: DVec3::new(2.0, 4.0, 6.0) };
        let k = b.keypoints();
        assert_eq!(k[0], DVec3::ZERO);
        assert_eq!(k[1], DVec3::new(-1.0, -2.0, -3.0));
        assert_eq!(k[2], DVec3::new(-1.0, -2.0, 3.0));
        assert_eq!(k[3], DVec3::new(-1.0, 2.0, -3.0));
        assert_eq!(k[8], DVec3::new(1.0, 2.0, 3.0));
        // Each edge joins vertices that differ in exactly one sign.
        for [a, b] in BOX_EDGES {
            let d = (k[a] - k[b]).abs();
            assert_eq!([d.x > 0.0, d.y > 0.0, d.z > 0.0].iter().filter(|x| **x).count(), 1);
        }
    }

    #[test]
    fn nocs_round_trip_and_range() {
        let s = DVec3::new(0.1, 0.12, 0.28);
        for sx in [-0.5, 0.5] {
            for sy in [-0.5, 0.5] {
                for sz in [-0.5, 0.5] {
                    let p = DVec3::new(sx, sy, sz) * s;
                    let n = nocs_from_object(p, s);
                    assert!(n.min_element() >= 0.0 && n.max_element() <= 1.0);
                    assert!((object_from_nocs(n, s) - p).length() < 1e-15);
                }
            }
        }
    }

    #[test]
    fn row_major_round_trip() {
        let m = DMat4::from_rotation_y(0.3) * DMat4::from_translation(DVec3::new(1.0, 2.0, 3.0));
        let rows = mat4_to_rows(&m);
        assert_eq!(rows[0][3], m.w_axis.x);
        assert_eq!(mat4_from_rows(&rows), m);
        assert!(is_rigid(&m));
        let mut bad = rows;
        bad[1][1] = f64::NAN;
        assert!(!is_rigid(&mat4_from_rows(&bad)));
    }
}
