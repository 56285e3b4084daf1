#!/usr/bin/env python3
"""Reads an arsynth Objectron export with independent clients and dumps what they parsed.

- annotations: `objectron/annotations/**/*.pbdata`, each one `Sequence` message, parsed by
  the Python protobuf runtime with classes compiled from Objectron's .proto files;
- TFRecords: `objectron/tfrecords/*.tfrecord`, framing and masked CRC32C verified here (a
  table-driven CRC32C written from the Castagnoli polynomial), tf.train.Example features
  parsed by the `tfrecord` package.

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
from tfrecord.reader import tfrecord_loader  # noqa: E402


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
    result = {"sequences": {}, "examples": [], "records_crc_checked": 0}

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
    with open(os.path.join(args.out, "parsed.json"), "w") as f:
        json.dump(result, f)
    print(f"parsed {len(result['sequences'])} sequences, {len(result['examples'])} examples ({result['records_crc_checked']} records CRC-checked)")


if __name__ == "__main__":
    main()
