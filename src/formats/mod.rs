//! Wire formats arsynth reads and writes for other tools: Objectron's protobuf messages,
//! TensorFlow's `tf.train.Example` and the TFRecord framing around them, COCO's instances JSON
//! with its RLE masks (Synthetic-2D and the BOP export write it). Message
//! definitions are written by hand with prost derives from the `.proto` files (no protoc
//! at build time); field numbers and types follow those files exactly.

pub mod coco;
pub mod objectron;
pub mod pbdata;
pub mod tf_example;
pub mod tfrecord;
