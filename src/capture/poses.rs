//! Poses as phone apps store them: float32, so orthonormal only to about 1e-7 with a last row
//! that reads 0.99999994. Cleaned to exact rigid transforms within `RIGID_TOLERANCE`; far
//! from rigid (a scale, a shear, a NaN) is an error naming the file and the frame.

use crate::conventions::{orthonormalized, rigid_error, RIGID_TOLERANCE};
use anyhow::{bail, Result};
use glam::{DMat3, DMat4, DQuat, DVec3};

/// `m` made exactly rigid, or an error naming `what` (the file and frame it came from).
pub(crate) fn clean(m: DMat4, what: &str) -> Result<DMat4> {
    let err = rigid_error(&m);
    if err.is_nan() || err >= RIGID_TOLERANCE {
        let why = if err.is_infinite() {
            "it holds a non-finite value or mirrors the frame".to_string()
        } else {
            format!("it is {err:.2e} from rigid")
        };
        bail!(
            "{what}: the camera pose is not a rigid transform ({why}; at most {RIGID_TOLERANCE:e} is float rounding): {:?}",
            crate::conventions::mat4_to_rows(&m)
        );
    }
    Ok(orthonormalized(&m))
}

/// A row-major 4×4 from 16 numbers.
pub(crate) fn from_row_major(v: &[f64]) -> Option<DMat4> {
    (v.len() == 16).then(|| DMat4::from_cols_array(&std::array::from_fn(|k| v[(k % 4) * 4 + k / 4])))
}

/// A pose from a unit quaternion (x, y, z, w; normalized here, as float32 ones drift) and a
/// translation; an error when the quaternion is far from unit length.
pub(crate) fn from_quaternion(q: [f64; 4], t: [f64; 3], what: &str) -> Result<DMat4> {
    let quat = DQuat::from_xyzw(q[0], q[1], q[2], q[3]);
    let len = quat.length();
    if !(len.is_finite() && (len - 1.0).abs() < 1e-3) {
        bail!("{what}: the rotation quaternion {q:?} is not of unit length ({len})");
    }
    let t = DVec3::from_array(t);
    if !t.is_finite() {
        bail!("{what}: the camera position {t:?} is not finite");
    }
    Ok(DMat4::from_rotation_translation(quat.normalize(), t))
}

/// OpenCV's camera axes (x right, y down, looking along +z) to ARKit's (x right, y up, −z):
/// a camera-to-world pose in the one becomes one in the other.
pub(crate) fn from_opencv_camera(world_from_opencv: DMat4) -> DMat4 {
    world_from_opencv * DMat4::from_mat3(DMat3::from_diagonal(DVec3::new(1.0, -1.0, -1.0)))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn float32_poses_are_cleaned_and_far_ones_refused_by_name() {
        let m = DMat4::from_rotation_translation(DQuat::from_euler(glam::EulerRot::YXZ, 0.4, 0.1, -0.2), DVec3::new(1.0, 1.5, -2.0));
        let mut f32ish = DMat4::from_cols_array(&m.to_cols_array().map(|v| v as f32 as f64));
        f32ish.w_axis.w = 0.99999994;
        let c = clean(f32ish, "frame_00001.json").unwrap();
        assert!(rigid_error(&c) < 1e-12 && (c.w_axis.truncate() - m.w_axis.truncate()).length() < 1e-6);
        let e = clean(m * DMat4::from_scale(DVec3::splat(1.02)), "frame_00002.json").unwrap_err().to_string();
        assert!(e.contains("frame_00002.json") && e.contains("not a rigid transform"), "{e}");
        let rows: Vec<f64> = (0..16).map(|k| m.row(k / 4)[k % 4]).collect();
        assert_eq!(from_row_major(&rows).unwrap(), m);
        assert!(from_quaternion([0.0, 0.0, 0.0, 0.5], [0.0; 3], "odometry.csv line 3").unwrap_err().to_string().contains("line 3"));
        // OpenCV's camera looks along +z: ARKit's −z is the same ray.
        let cv = DMat4::IDENTITY;
        assert!((from_opencv_camera(cv).transform_vector3(-DVec3::Z) - DVec3::Z).length() < 1e-12);
    }
}
