//! Pure geometry for checking labels and predictions: exact oriented-box IoU, EPnP with
//! the box fit and its metric scale, and Objectron's metrics.

pub mod epnp;
pub mod iou;
pub mod metrics;
