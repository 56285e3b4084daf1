//! Pure geometry for checking labels and predictions: exact oriented-box IoU, EPnP with
//! the box fit and its metric scale, Objectron's metrics, and convex polygons (support
//! polygons of resting meshes).

pub mod epnp;
pub mod iou;
pub mod metrics;
pub mod polygon;

/// Random boxes for the geometry tests.
#[cfg(test)]
pub(crate) mod random {
    use crate::conventions::OrientedBox;
    use glam::{DMat3, DQuat, DVec3};
    use rand::Rng;
    use std::ops::Range;

    /// A box of uniformly random rotation, its centre's coordinates drawn from `centre` and its
    /// sides from `sides` (x, y, z each).
    pub(crate) fn random_box(rng: &mut impl Rng, centre: [Range<f64>; 3], sides: [Range<f64>; 3]) -> OrientedBox {
        let q = DQuat::from_xyzw(
            rng.random_range(-1.0..1.0),
            rng.random_range(-1.0..1.0),
            rng.random_range(-1.0..1.0),
            rng.random_range(-1.0..1.0),
        )
        .normalize();
        let [cx, cy, cz] = centre;
        let [sx, sy, sz] = sides;
        OrientedBox {
            rotation: DMat3::from_quat(q),
            translation: DVec3::new(rng.random_range(cx), rng.random_range(cy), rng.random_range(cz)),
            scale: DVec3::new(rng.random_range(sx), rng.random_range(sy), rng.random_range(sz)),
        }
    }
}
