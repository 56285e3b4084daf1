#!/usr/bin/env python3
"""Reads an arsynth Objectron export with independent clients and dumps what they parsed.

- annotations: `objectron/annotations/**/*.pbdata`, each one `Sequence` message, parsed by
  the Python protobuf runtime with classes compiled from Objectron's .proto files;
- TFRecords: `objectron/tfrecords/*.tfrecord`, framing and masked CRC32C verified here (a
  table-driven CRC32C written from the Castagnoli polynomial), tf.train.Example features
  parsed by the `tfrecord` package, and every feature Objectron's FEATURE_MAP reads checked
  for its type and length (the table below, from Objectron's schema/features.py);
- SequenceExamples (when exported): `objectron/sequences/*.tfrecord`, CRC-verified, parsed by
  the `tfrecord` package's sequence loader and checked against Objectron's
  SEQUENCE_FEATURE_MAP and SEQUENCE_CONTEXT_MAP the same way.

Writes OUT/parsed.json and, per example, the raw image/encoded and image/alpha bytes to
OUT/images/ so the caller can compare them byte for byte.
Usage: read_export.py DATASET OUT [--proto-dir DIR]
"""
import argparse
import glob
import json
import os
import struct
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import objectron_pb  # noqa: E402
from tfrecord import example_pb2  # noqa: E402
from tfrecord.reader import sequence_loader, tfrecord_iterator, tfrecord_loader  # noqa: E402


def _crc_table():
    poly = 0x82F63B78  # CRC-32C (Castagnoli), reflected
    table = []
    for i in range(256):
        c = i
        for _ in range(8):
            c = (c >> 1) ^ poly if c & 1 else c >> 1
        table.append(c)
    return table


TABLE = _crc_table()


def crc32c(data):
    c = 0xFFFFFFFF
    for b in data:
        c = TABLE[(c ^ b) & 0xFF] ^ (c >> 8)
    return c ^ 0xFFFFFFFF


def masked(data):
    c = crc32c(data)
    return ((((c >> 15) | (c << 17)) & 0xFFFFFFFF) + 0xA282EAD8) & 0xFFFFFFFF


def verify_framing(path):
    assert crc32c(b"123456789") == 0xE3069283
    data = open(path, "rb").read()
    at, n = 0, 0
    while at < len(data):
        length_bytes = data[at:at + 8]
        (length,) = struct.unpack("<Q", length_bytes)
        (lcrc,) = struct.unpack("<I", data[at + 8:at + 12])
        if lcrc != masked(length_bytes):
            raise ValueError(f"{path}: record {n}: length CRC mismatch")
        body = data[at + 12:at + 12 + length]
        (dcrc,) = struct.unpack("<I", data[at + 12 + length:at + 16 + length])
        if dcrc != masked(body):
            raise ValueError(f"{path}: record {n}: data CRC mismatch")
        at += 16 + length
        n += 1
    return n


# Objectron's FEATURE_MAP: name -> (TF list kind, values per frame for its fixed-length
# features; None for its VarLenFeatures, which may also be absent).
OBJECTRON_FEATURES = {
    "image/encoded": ("bytes_list", 1),
    "image/format": ("bytes_list", 1),
    "image/filename": ("bytes_list", 1),
    "image/width": ("int64_list", 1),
    "image/height": ("int64_list", 1),
    "image/alpha": ("bytes_list", 1),
    "image/colorspace": ("bytes_list", 1),
    "image/channels": ("int64_list", 1),
    "image/timestamp": ("int64_list", 1),
    "image/id": ("int64_list", 1),
    "instance_num": ("int64_list", 1),
    "point_2d": ("float_list", None),
    "point_3d": ("float_list", None),
    "point_num": ("int64_list", None),
    "camera/projection": ("float_list", None),
    "camera/view": ("float_list", None),
    "camera/intrinsics": ("float_list", None),
    "camera/extrinsics": ("float_list", None),
    "camera/orientation": ("bytes_list", None),
    "object/name": ("bytes_list", None),
    "object/translation": ("float_list", None),
    "object/orientation": ("float_list", None),
    "object/scale": ("float_list", None),
    "object/visibility": ("float_list", None),
    "plane/center": ("float_list", None),
    "plane/normal": ("float_list", None),
}
# SEQUENCE_FEATURE_MAP holds the same names but image/alpha; SEQUENCE_CONTEXT_MAP these.
SEQUENCE_FEATURES = {k: v for k, v in OBJECTRON_FEATURES.items() if k != "image/alpha"}
SEQUENCE_CONTEXT = {"sequence_id": ("bytes_list", 1), "count": ("int64_list", 1)}


def check_feature(where, name, feature, kind, count):
    got = feature.WhichOneof("kind")
    if got != kind:
        raise ValueError(f"{where}: {name} is a {got}, Objectron reads a {kind}")
    n = len(getattr(feature, kind).value)
    if count is not None and n != count:
        raise ValueError(f"{where}: {name} holds {n} values, Objectron's fixed-length feature {count}")


def check_features(where, features, table):
    for name, (kind, count) in table.items():
        if name not in features:
            if count is not None:
                raise ValueError(f"{where}: {name} missing (Objectron's parser would use its default)")
            continue
        check_feature(where, name, features[name], kind, count)


def raw_records(path):
    for record in tfrecord_iterator(path):
        yield bytes(record)


def point(p, names):
    return [getattr(p, n) for n in names]


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("dataset")
    ap.add_argument("out")
    ap.add_argument("--proto-dir", default=os.path.join(os.path.dirname(__file__), "../../../shared/formats/objectron"))
    args = ap.parse_args()
    pb = objectron_pb.load(args.proto_dir)["annotation_data_pb2"]
    root = os.path.join(args.dataset, "objectron")
    result = {"sequences": {}, "examples": [], "sequence_examples": [], "records_crc_checked": 0}

    for path in sorted(glob.glob(os.path.join(root, "annotations", "**", "*.pbdata"), recursive=True)):
        seq = pb.Sequence()
        seq.ParseFromString(open(path, "rb").read())
        key = os.path.relpath(path, os.path.join(root, "annotations"))[: -len(".pbdata")]
        result["sequences"][key] = {
            "objects": [
                {
                    "id": o.id,
                    "category": o.category,
                    "type": o.type,
                    "method": o.method,
                    "rotation": list(o.rotation),
                    "translation": list(o.translation),
                    "scale": list(o.scale),
                    "keypoints": [point(k, "xyz") for k in o.keypoints],
                }
                for o in seq.objects
            ],
            "frames": [
                {
                    "frame_id": fa.frame_id,
                    "timestamp": fa.timestamp,
                    "plane_center": list(fa.plane_center),
                    "plane_normal": list(fa.plane_normal),
                    "camera": {
                        "transform": list(fa.camera.transform),
                        "intrinsics": list(fa.camera.intrinsics),
                        "view_matrix": list(fa.camera.view_matrix),
                        "projection_matrix": list(fa.camera.projection_matrix),
                        "width": fa.camera.image_resolution_width,
                        "height": fa.camera.image_resolution_height,
                    },
                    "annotations": [
                        {
                            "object_id": a.object_id,
                            "visibility": a.visibility,
                            "rotation": list(a.rotation),
                            "translation": list(a.translation),
                            "scale": list(a.scale),
                            "keypoints": [
                                {"id": k.id, "point_3d": point(k.point_3d, "xyz"), "point_2d": point(k.point_2d, ["x", "y", "depth"])}
                                for k in a.keypoints
                            ],
                        }
                        for a in fa.annotations
                    ],
                }
                for fa in seq.frame_annotations
            ],
        }

    images = os.path.join(args.out, "images")
    os.makedirs(images, exist_ok=True)
    for path in sorted(glob.glob(os.path.join(root, "tfrecords", "*.tfrecord"))):
        result["records_crc_checked"] += verify_framing(path)
        for n, raw in enumerate(raw_records(path)):
            ex = example_pb2.Example()
            ex.ParseFromString(raw)
            check_features(f"{path} record {n}", ex.features.feature, OBJECTRON_FEATURES)
        for ex in tfrecord_loader(path, None):
            i = len(result["examples"])
            open(os.path.join(images, f"{i:06}.image"), "wb").write(ex.pop("image/encoded"))
            open(os.path.join(images, f"{i:06}.alpha"), "wb").write(ex.pop("image/alpha"))
            record = {"shard": os.path.basename(path)}
            for k, v in ex.items():
                if isinstance(v, bytes):
                    record[k] = v.decode()
                elif v.dtype.kind == "S" or v.dtype == object:
                    record[k] = [x.decode() for x in v]
                else:
                    record[k] = v.tolist()
            result["examples"].append(record)
    for path in sorted(glob.glob(os.path.join(root, "sequences", "*.tfrecord"))):
        result["records_crc_checked"] += verify_framing(path)
        for n, raw in enumerate(raw_records(path)):
            seq = example_pb2.SequenceExample()
            seq.ParseFromString(raw)
            where = f"{path} record {n}"
            check_features(where, seq.context.feature, SEQUENCE_CONTEXT)
            frames = seq.context.feature["count"].int64_list.value[0]
            for name, (kind, count) in SEQUENCE_FEATURES.items():
                if name not in seq.feature_lists.feature_list:
                    if count is not None:
                        raise ValueError(f"{where}: feature list {name} missing")
                    continue
                per_frame = seq.feature_lists.feature_list[name].feature
                if len(per_frame) != frames:
                    raise ValueError(f"{where}: {name} has {len(per_frame)} frames, count says {frames}")
                for i, feature in enumerate(per_frame):
                    check_feature(f"{where} frame {i}", name, feature, kind, count)
        for context, features in sequence_loader(path, None):
            record = {"shard": os.path.basename(path), "sequence_id": context["sequence_id"].decode(), "count": int(context["count"][0])}
            record["image/id"] = [int(v[0]) for v in features["image/id"]]
            record["image/timestamp"] = [int(v[0]) for v in features["image/timestamp"]]
            record["point_2d"] = [v.tolist() for v in features["point_2d"]]
            record["image/encoded_crc"] = [crc32c(v) for v in features["image/encoded"]]
            result["sequence_examples"].append(record)
    with open(os.path.join(args.out, "parsed.json"), "w") as f:
        json.dump(result, f)
    print(
        f"parsed {len(result['sequences'])} sequences, {len(result['examples'])} examples, "
        f"{len(result['sequence_examples'])} sequence examples ({result['records_crc_checked']} records CRC-checked)"
    )


if __name__ == "__main__":
    main()
