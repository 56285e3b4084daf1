//! `tf.train.Example` and `tf.train.SequenceExample` (TensorFlow's `example.proto` and
//! `feature.proto`). Feature maps are `BTreeMap`s so that a record always encodes to the same
//! bytes.

use std::collections::BTreeMap;

#[derive(Clone, PartialEq, prost::Message)]
pub struct Example {
    #[prost(message, optional, tag = "1")]
    pub features: Option<Features>,
}

/// A video as one record: per-video `context`, and per feature one value per frame.
#[derive(Clone, PartialEq, prost::Message)]
pub struct SequenceExample {
    #[prost(message, optional, tag = "1")]
    pub context: Option<Features>,
    #[prost(message, optional, tag = "2")]
    pub feature_lists: Option<FeatureLists>,
}

#[derive(Clone, PartialEq, prost::Message)]
pub struct FeatureList {
    #[prost(message, repeated, tag = "1")]
    pub feature: Vec<Feature>,
}

#[derive(Clone, PartialEq, prost::Message)]
pub struct FeatureLists {
    #[prost(btree_map = "string, message", tag = "1")]
    pub feature_list: BTreeMap<String, FeatureList>,
}

#[derive(Clone, PartialEq, prost::Message)]
pub struct Features {
    #[prost(btree_map = "string, message", tag = "1")]
    pub feature: BTreeMap<String, Feature>,
}

#[derive(Clone, PartialEq, prost::Message)]
pub struct Feature {
    #[prost(oneof = "Kind", tags = "1, 2, 3")]
    pub kind: Option<Kind>,
}

#[derive(Clone, PartialEq, prost::Oneof)]
pub enum Kind {
    #[prost(message, tag = "1")]
    BytesList(BytesList),
    #[prost(message, tag = "2")]
    FloatList(FloatList),
    #[prost(message, tag = "3")]
    Int64List(Int64List),
}

#[derive(Clone, PartialEq, prost::Message)]
pub struct BytesList {
    #[prost(bytes = "vec", repeated, tag = "1")]
    pub value: Vec<Vec<u8>>,
}

#[derive(Clone, PartialEq, prost::Message)]
pub struct FloatList {
    #[prost(float, repeated, packed = "true", tag = "1")]
    pub value: Vec<f32>,
}

#[derive(Clone, PartialEq, prost::Message)]
pub struct Int64List {
    #[prost(int64, repeated, packed = "true", tag = "1")]
    pub value: Vec<i64>,
}

impl Feature {
    pub fn bytes(values: Vec<Vec<u8>>) -> Self {
        Feature { kind: Some(Kind::BytesList(BytesList { value: values })) }
    }
    pub fn floats(values: Vec<f32>) -> Self {
        Feature { kind: Some(Kind::FloatList(FloatList { value: values })) }
    }
    pub fn ints(values: Vec<i64>) -> Self {
        Feature { kind: Some(Kind::Int64List(Int64List { value: values })) }
    }
}

impl Example {
    pub fn from_features(feature: BTreeMap<String, Feature>) -> Self {
        Example { features: Some(Features { feature }) }
    }
    pub fn get(&self, name: &str) -> Option<&Kind> {
        self.features.as_ref()?.feature.get(name)?.kind.as_ref()
    }
}

impl SequenceExample {
    /// The frames' features as feature lists (frame order), each name listed in every frame
    /// that has it; `context` as is.
    pub fn from_frames(context: BTreeMap<String, Feature>, frames: Vec<BTreeMap<String, Feature>>) -> Self {
        let mut lists: BTreeMap<String, FeatureList> = BTreeMap::new();
        for frame in frames {
            for (name, feature) in frame {
                lists.entry(name).or_default().feature.push(feature);
            }
        }
        SequenceExample { context: Some(Features { feature: context }), feature_lists: Some(FeatureLists { feature_list: lists }) }
    }
}
