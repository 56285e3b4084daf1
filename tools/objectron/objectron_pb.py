"""Objectron's .proto files compiled with grpcio-tools' protoc at import time.

`load(proto_dir)` returns the generated modules (a_r_capture_metadata_pb2,
annotation_data_pb2, object_pb2) compiled from the .proto files in proto_dir, the files
arsynth's own message definitions are written from.
"""
import atexit
import importlib
import os
import shutil
import sys
import tempfile

from grpc_tools import protoc


def load(proto_dir):
    out = tempfile.mkdtemp(prefix="objectron_pb_")
    atexit.register(shutil.rmtree, out, True)
    names = ["a_r_capture_metadata.proto", "object.proto", "annotation_data.proto"]
    args = ["protoc", f"-I{proto_dir}", f"--python_out={out}"] + [os.path.join(proto_dir, n) for n in names]
    if protoc.main(args) != 0:
        raise RuntimeError(f"protoc failed on {proto_dir}")
    sys.path.insert(0, out)
    return {n[:-6] + "_pb2": importlib.import_module(n[:-6] + "_pb2") for n in names}
