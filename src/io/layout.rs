//! The datasets' layout, the one place its names are written: where a frame's files, a
//! sequence's folder, the manifest, the exports and the Synthetic-2D files live.
//!
//! ```text
//! <dataset>/manifest.json
//! <dataset>/<scene>/<sequence>/<frame>.rgb.jpg (or .rgb.png), .mask.png, .nocs.exr,
//!                              .depth.exr, .labels.json [, .heatmap.npy, .offsets.npy, .shape.npy]
//! <dataset>/objectron/annotations/<scene>/<sequence>.pbdata
//! <dataset>/objectron/tfrecords/records-SSSSS-of-NNNNN.tfrecord
//! <dataset>/objectron/sequences/records-SSSSS-of-NNNNN.tfrecord   (SequenceExamples, an option)
//! <dataset>/webdataset/shard-NNNNNN.tar     <key>.rgb.jpg, <key>.mask.png, … per frame
//! <dataset>/bop/camera.json, dataset_info.json, models/models_info.json, models/obj_OOOOOO.ply
//! <dataset>/bop/train_pbr/<scene id>/scene_camera.json, scene_gt.json, scene_gt_info.json,
//!     scene_gt_coco.json, rgb/IIIIII.jpg, depth/IIIIII.png, mask/IIIIII_GGGGGG.png, mask_visib/…
//! <composites>/<index>.<blend>.rgb.jpg, <index>.mask.png, <index>.semantic.png, <index>.labels.json,
//!              coco.json, rejected.json, manifest.json
//! ```

use super::codec::RgbFormat;
use std::path::{Path, PathBuf};

/// The dataset format, in every manifest and journal header: a reader refuses another one
/// with a clear message instead of guessing what an older writer meant. 1: before the field
/// existed; 2: the format versioned.
pub(crate) const DATASET_FORMAT_VERSION: u32 = 2;

/// Written last: a dataset without one did not finish.
pub(crate) const MANIFEST_FILE: &str = "manifest.json";

/// The dataset's bookkeeping folder (journals, caches), relative to the dataset.
pub(crate) const STATE_DIR: &str = ".arsynth";

/// The BLAKE3 of every unit file, in `b3sum`'s format (`b3sum --check BLAKE3SUMS` in the
/// dataset folder verifies them): written by the merge, read by the exports and `check`
/// where the journals are gone (a dataset moved without its `.arsynth/`).
pub(crate) const CHECKSUMS_FILE: &str = "BLAKE3SUMS";

/// The folder `check` writes its report into by default, relative to the dataset.
pub(crate) const CHECK_DIR: &str = "check";

/// The folder `stats` writes into by default, relative to the dataset.
pub(crate) const STATS_DIR: &str = "stats";

/// Suffix of a frame's labels file; its presence means every other file of the frame is there.
pub(crate) const LABELS_SUFFIX: &str = ".labels.json";
pub(crate) const MASK_SUFFIX: &str = ".mask.png";
pub(crate) const NOCS_SUFFIX: &str = ".nocs.exr";
pub(crate) const DEPTH_SUFFIX: &str = ".depth.exr";

/// Folder of the Objectron export, relative to the dataset.
pub(crate) const OBJECTRON_DIR: &str = "objectron";

/// The folder of one sequence's frames, relative to the dataset (`/`-separated, as journals
/// and labels record paths).
pub(crate) fn sequence_path(scene: &str, sequence: &str) -> String {
    format!("{scene}/{sequence}")
}

/// The folder of one sequence's frames.
pub(crate) fn sequence_dir(dataset: &Path, scene: &str, sequence: &str) -> PathBuf {
    dataset.join(sequence_path(scene, sequence))
}

/// The stem every file of frame (or composite) `index` starts with: the index, zero-padded to 6 digits.
pub(crate) fn frame_stem(index: usize) -> String {
    format!("{index:06}")
}

/// The name of a sequence (`seq000`, …) from its index within its scene.
pub(crate) fn sequence_name(index: usize) -> String {
    format!("seq{index:03}")
}

/// The file extension of an RGB format.
pub(crate) fn rgb_extension(format: RgbFormat) -> &'static str {
    match format {
        RgbFormat::Jpeg => "jpg",
        RgbFormat::Png => "png",
    }
}

/// The file names of one frame.
#[derive(Clone, Debug, PartialEq, Eq)]
pub(crate) struct FrameFiles {
    stem: String,
    pub mask: String,
    pub nocs: String,
    pub depth: String,
    pub labels: String,
    pub heatmap: String,
    pub offsets: String,
    pub shape: String,
}

impl FrameFiles {
    pub(crate) fn new(index: usize) -> Self {
        Self::with_stem(&frame_stem(index))
    }

    /// The files of the frame whose labels file is named `labels_name`; `None` when that is
    /// not a labels file.
    pub(crate) fn of_labels(labels_name: &str) -> Option<Self> {
        labels_name.strip_suffix(LABELS_SUFFIX).map(Self::with_stem)
    }

    fn with_stem(stem: &str) -> Self {
        FrameFiles {
            stem: stem.to_string(),
            mask: format!("{stem}{MASK_SUFFIX}"),
            nocs: format!("{stem}{NOCS_SUFFIX}"),
            depth: format!("{stem}{DEPTH_SUFFIX}"),
            labels: format!("{stem}{LABELS_SUFFIX}"),
            heatmap: format!("{stem}.heatmap.npy"),
            offsets: format!("{stem}.offsets.npy"),
            shape: format!("{stem}.shape.npy"),
        }
    }

    /// The frame's index, read from its files' stem.
    pub(crate) fn index(&self) -> Option<usize> {
        self.stem.parse().ok()
    }

    /// The RGB image's name in `format` (the labels name the one written).
    pub(crate) fn rgb(&self, format: RgbFormat) -> String {
        format!("{}.rgb.{}", self.stem, rgb_extension(format))
    }
}

/// The Objectron export's annotation file of a sequence, relative to the dataset.
pub(crate) fn objectron_annotation(scene: &str, sequence: &str) -> String {
    format!("{OBJECTRON_DIR}/annotations/{scene}/{sequence}.pbdata")
}

/// The folder of the Objectron export's TFRecord shards, relative to the dataset.
pub(crate) fn objectron_records_dir() -> String {
    format!("{OBJECTRON_DIR}/tfrecords")
}

/// TFRecord shard `shard` of `shards`, relative to the dataset.
pub(crate) fn objectron_records(shard: usize, shards: usize) -> String {
    format!("{}/records-{shard:05}-of-{shards:05}.tfrecord", objectron_records_dir())
}

/// SequenceExample shard `shard` of `shards` (whole sequences), relative to the dataset.
pub(crate) fn objectron_sequence_records(shard: usize, shards: usize) -> String {
    format!("{OBJECTRON_DIR}/sequences/records-{shard:05}-of-{shards:05}.tfrecord")
}

/// Folder of the WebDataset export, relative to the dataset.
pub(crate) const WEBDATASET_DIR: &str = "webdataset";

/// WebDataset shard `shard`, relative to the dataset.
pub(crate) fn webdataset_shard(shard: usize) -> String {
    format!("{WEBDATASET_DIR}/shard-{shard:06}.tar")
}

/// A frame's sample key in the WebDataset export: `<scene>/<sequence>/<frame stem>` with any
/// dot made an underscore (WebDataset takes a member's key up to its name's first dot).
pub(crate) fn webdataset_key(scene: &str, sequence: &str, index: usize) -> String {
    format!("{}/{}/{}", scene.replace('.', "_"), sequence.replace('.', "_"), frame_stem(index))
}

/// Folder of the BOP export (a BOP dataset root), relative to the dataset.
pub(crate) const BOP_DIR: &str = "bop";

/// The BOP split arsynth's scenes go in: BlenderProc's name for rendered training images.
pub(crate) const BOP_SPLIT: &str = "train_pbr";

/// The BOP export's model of object `obj_id`, relative to the BOP root.
pub(crate) fn bop_model(obj_id: u32) -> String {
    format!("models/obj_{obj_id:06}.ply")
}

/// The folder of BOP scene `scene_id`, relative to the BOP root.
pub(crate) fn bop_scene(scene_id: usize) -> String {
    format!("{BOP_SPLIT}/{scene_id:06}")
}

/// An image's file name in a BOP scene's `rgb/` or `depth/` folder.
pub(crate) fn bop_image(image_id: usize, extension: &str) -> String {
    format!("{image_id:06}.{extension}")
}

/// A ground-truth instance's file name in a BOP scene's `mask/` or `mask_visib/` folder.
pub(crate) fn bop_mask(image_id: usize, gt_id: usize) -> String {
    format!("{image_id:06}_{gt_id:06}.png")
}

/// Where exports are written before they replace the dataset's (nothing half-written is left
/// where a reader looks), one folder per export in progress, relative to the dataset.
pub(crate) const EXPORT_STAGING_DIR: &str = ".arsynth/staging";

/// Synthetic-2D: the COCO instances file and the list of rejected inputs, beside the composites.
pub(crate) const COCO_FILE: &str = "coco.json";
pub(crate) const REJECTED_FILE: &str = "rejected.json";

/// The file names of one composite.
#[derive(Clone, Debug, PartialEq, Eq)]
pub(crate) struct CompositeFiles {
    stem: String,
    pub mask: String,
    /// 8-bit category index per pixel.
    pub semantic: String,
    pub labels: String,
}

impl CompositeFiles {
    pub(crate) fn new(index: usize) -> Self {
        let stem = frame_stem(index);
        CompositeFiles {
            mask: format!("{stem}{MASK_SUFFIX}"),
            semantic: format!("{stem}.semantic.png"),
            labels: format!("{stem}{LABELS_SUFFIX}"),
            stem,
        }
    }

    /// The composite rendered with blending mode `blend`, in `format`.
    pub(crate) fn rgb(&self, blend: &str, format: RgbFormat) -> String {
        format!("{}.{blend}.rgb.{}", self.stem, rgb_extension(format))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_follow_design() {
        let f = FrameFiles::new(12);
        assert_eq!(
            (f.rgb(RgbFormat::Jpeg).as_str(), f.mask.as_str(), f.labels.as_str()),
            ("000012.rgb.jpg", "000012.mask.png", "000012.labels.json")
        );
        assert_eq!(FrameFiles::of_labels("000012.labels.json").unwrap().rgb(RgbFormat::Png), "000012.rgb.png");
        assert_eq!(FrameFiles::of_labels("000012.mask.png"), None);
        assert_eq!(sequence_dir(Path::new("d"), "s", &sequence_name(3)), Path::new("d/s/seq003"));
        assert_eq!(objectron_records(1, 3), "objectron/tfrecords/records-00001-of-00003.tfrecord");
        assert_eq!(objectron_annotation("s", "seq000"), "objectron/annotations/s/seq000.pbdata");
        let c = CompositeFiles::new(7);
        assert_eq!((c.rgb("gaussian", RgbFormat::Jpeg).as_str(), c.semantic.as_str()), ("000007.gaussian.rgb.jpg", "000007.semantic.png"));
    }
}
