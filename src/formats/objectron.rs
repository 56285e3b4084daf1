//! Objectron messages (package `mediapipe`), from MediaPipe's
//! `a_r_capture_metadata.proto` (proto2), `object.proto` and `annotation_data.proto`
//! (proto3). Only the messages arsynth reads or writes are defined; prost skips the fields
//! of an `ARFrame` it does not know (depth data, face anchor, point cloud).

/// `ARLightEstimate`: ARKit's ambient and directional light estimate.
#[derive(Clone, PartialEq, prost::Message)]
pub struct ArLightEstimate {
    /// Lumens, about 1000 in a well-lit room.
    #[prost(double, optional, tag = "1")]
    pub ambient_intensity: Option<f64>,
    /// Kelvin, 6500 neutral.
    #[prost(double, optional, tag = "2")]
    pub ambient_color_temperature: Option<f64>,
    /// 27 floats: ARKit's order, three non-interleaved sets of 9 (red, then green, then blue).
    #[prost(float, repeated, packed = "true", tag = "3")]
    pub spherical_harmonics_coefficients: Vec<f32>,
    #[prost(message, optional, tag = "4")]
    pub primary_light_direction: Option<Vec3f>,
    #[prost(float, optional, tag = "5")]
    pub primary_light_intensity: Option<f32>,
}

/// `ARCamera`. Matrices are row-major (DESIGN.md); `transform` is `world_from_camera` of the
/// sensor, `intrinsics` are for `image_resolution_width × image_resolution_height`.
#[derive(Clone, PartialEq, prost::Message)]
pub struct ArCamera {
    #[prost(enumeration = "TrackingState", optional, tag = "1")]
    pub tracking_state: Option<i32>,
    #[prost(float, repeated, packed = "true", tag = "3")]
    pub transform: Vec<f32>,
    #[prost(int32, optional, tag = "5")]
    pub image_resolution_width: Option<i32>,
    #[prost(int32, optional, tag = "6")]
    pub image_resolution_height: Option<i32>,
    #[prost(float, repeated, packed = "true", tag = "7")]
    pub intrinsics: Vec<f32>,
    #[prost(float, repeated, packed = "true", tag = "8")]
    pub projection_matrix: Vec<f32>,
    #[prost(float, repeated, packed = "true", tag = "9")]
    pub view_matrix: Vec<f32>,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, prost::Enumeration)]
#[repr(i32)]
pub enum TrackingState {
    UndefinedTrackingState = 0,
    Unavailable = 1,
    Limited = 2,
    Normal = 3,
}

/// `ARPlaneGeometry.Vertex`, `ARPlaneAnchor.PlaneVector` and `ARLightEstimate.DirectionVector`:
/// the same three optional floats.
#[derive(Clone, PartialEq, prost::Message)]
pub struct Vec3f {
    #[prost(float, optional, tag = "1")]
    pub x: Option<f32>,
    #[prost(float, optional, tag = "2")]
    pub y: Option<f32>,
    #[prost(float, optional, tag = "3")]
    pub z: Option<f32>,
}

impl Vec3f {
    pub fn new(x: f32, y: f32, z: f32) -> Self {
        Self { x: Some(x), y: Some(y), z: Some(z) }
    }
    pub fn to_array(&self) -> [f64; 3] {
        [self.x.unwrap_or(0.0) as f64, self.y.unwrap_or(0.0) as f64, self.z.unwrap_or(0.0) as f64]
    }
}

/// `ARPlaneGeometry`: only the boundary polygon is read (in the anchor's local frame).
#[derive(Clone, PartialEq, prost::Message)]
pub struct ArPlaneGeometry {
    #[prost(message, repeated, tag = "7")]
    pub boundary_vertices: Vec<Vec3f>,
    #[prost(int32, optional, tag = "8")]
    pub boundary_vertex_count: Option<i32>,
}

/// `ARPlaneAnchor`: `transform` is `world_from_plane` (row-major), the plane's local +y its
/// normal; `center` and `extent` (x, z) are in the plane's frame.
#[derive(Clone, PartialEq, prost::Message)]
pub struct ArPlaneAnchor {
    #[prost(string, optional, tag = "1")]
    pub identifier: Option<String>,
    /// proto2 `repeated float` without `packed`: written unpacked (prost reads either).
    #[prost(float, repeated, packed = "false", tag = "2")]
    pub transform: Vec<f32>,
    #[prost(enumeration = "PlaneAlignment", optional, tag = "3")]
    pub alignment: Option<i32>,
    #[prost(message, optional, tag = "4")]
    pub geometry: Option<ArPlaneGeometry>,
    #[prost(message, optional, tag = "5")]
    pub center: Option<Vec3f>,
    #[prost(message, optional, tag = "6")]
    pub extent: Option<Vec3f>,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, prost::Enumeration)]
#[repr(i32)]
pub enum PlaneAlignment {
    Undefined = 0,
    Horizontal = 1,
    Vertical = 2,
}

/// `ARFrame`: one record of `geometry.pbdata`.
#[derive(Clone, PartialEq, prost::Message)]
pub struct ArFrame {
    #[prost(double, optional, tag = "1")]
    pub timestamp: Option<f64>,
    #[prost(message, optional, tag = "4")]
    pub camera: Option<ArCamera>,
    #[prost(message, optional, tag = "5")]
    pub light_estimate: Option<ArLightEstimate>,
    #[prost(message, repeated, tag = "7")]
    pub plane_anchor: Vec<ArPlaneAnchor>,
}

/// `KeyPoint` (object.proto): a keypoint in the object's local frame.
#[derive(Clone, PartialEq, prost::Message)]
pub struct KeyPoint {
    #[prost(float, tag = "1")]
    pub x: f32,
    #[prost(float, tag = "2")]
    pub y: f32,
    #[prost(float, tag = "3")]
    pub z: f32,
    #[prost(float, tag = "4")]
    pub confidence_radius: f32,
    #[prost(string, tag = "5")]
    pub name: String,
    #[prost(bool, tag = "6")]
    pub hidden: bool,
}

/// `Object`: a box in the world frame, `rotation · diag(scale) · keypoint + translation`.
#[derive(Clone, PartialEq, prost::Message)]
pub struct Object {
    #[prost(int32, tag = "1")]
    pub id: i32,
    #[prost(string, tag = "2")]
    pub category: String,
    #[prost(enumeration = "ObjectType", tag = "3")]
    pub r#type: i32,
    /// 3×3 row-major.
    #[prost(float, repeated, tag = "4")]
    pub rotation: Vec<f32>,
    #[prost(float, repeated, tag = "5")]
    pub translation: Vec<f32>,
    #[prost(float, repeated, tag = "6")]
    pub scale: Vec<f32>,
    #[prost(message, repeated, tag = "7")]
    pub keypoints: Vec<KeyPoint>,
    #[prost(enumeration = "ObjectMethod", tag = "8")]
    pub method: i32,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, prost::Enumeration)]
#[repr(i32)]
pub enum ObjectType {
    UndefinedType = 0,
    BoundingBox = 1,
    Skeleton = 2,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, prost::Enumeration)]
#[repr(i32)]
pub enum ObjectMethod {
    UnknownMethod = 0,
    Annotation = 1,
    Augmentation = 2,
}

/// `NormalizedPoint2D`: `(u/W, v/H)` and `depth = −Z` in metres.
#[derive(Clone, PartialEq, prost::Message)]
pub struct NormalizedPoint2D {
    #[prost(float, tag = "1")]
    pub x: f32,
    #[prost(float, tag = "2")]
    pub y: f32,
    #[prost(float, tag = "3")]
    pub depth: f32,
}

/// `Point3D`: camera frame, metres.
#[derive(Clone, PartialEq, prost::Message)]
pub struct Point3D {
    #[prost(float, tag = "1")]
    pub x: f32,
    #[prost(float, tag = "2")]
    pub y: f32,
    #[prost(float, tag = "3")]
    pub z: f32,
}

#[derive(Clone, PartialEq, prost::Message)]
pub struct AnnotatedKeyPoint {
    #[prost(int32, tag = "1")]
    pub id: i32,
    #[prost(message, optional, tag = "2")]
    pub point_3d: Option<Point3D>,
    #[prost(message, optional, tag = "3")]
    pub point_2d: Option<NormalizedPoint2D>,
    #[prost(bool, tag = "4")]
    pub hidden: bool,
}

/// `ObjectAnnotation`: one object in one frame, pose in the camera frame.
#[derive(Clone, PartialEq, prost::Message)]
pub struct ObjectAnnotation {
    #[prost(int32, tag = "1")]
    pub object_id: i32,
    #[prost(message, repeated, tag = "2")]
    pub keypoints: Vec<AnnotatedKeyPoint>,
    #[prost(float, tag = "3")]
    pub visibility: f32,
    #[prost(float, repeated, tag = "4")]
    pub rotation: Vec<f32>,
    #[prost(float, repeated, tag = "5")]
    pub translation: Vec<f32>,
    #[prost(float, repeated, tag = "6")]
    pub scale: Vec<f32>,
}

#[derive(Clone, PartialEq, prost::Message)]
pub struct FrameAnnotation {
    #[prost(int32, tag = "1")]
    pub frame_id: i32,
    #[prost(message, repeated, tag = "2")]
    pub annotations: Vec<ObjectAnnotation>,
    #[prost(message, optional, tag = "3")]
    pub camera: Option<ArCamera>,
    #[prost(double, tag = "4")]
    pub timestamp: f64,
    #[prost(float, repeated, tag = "5")]
    pub plane_center: Vec<f32>,
    #[prost(float, repeated, tag = "6")]
    pub plane_normal: Vec<f32>,
}

/// `Sequence`: one video's annotation, written as a single message (no length prefix).
#[derive(Clone, PartialEq, prost::Message)]
pub struct Sequence {
    #[prost(message, repeated, tag = "1")]
    pub objects: Vec<Object>,
    #[prost(message, repeated, tag = "2")]
    pub frame_annotations: Vec<FrameAnnotation>,
}
