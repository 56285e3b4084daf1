//! Pure geometry for checking labels and predictions: exact oriented-box IoU, EPnP with
//! the box fit and its metric scale, Objectron's metrics, and convex polygons (support
//! polygons of resting meshes).

pub mod epnp;
pub mod iou;
pub mod metrics;
pub mod polygon;
