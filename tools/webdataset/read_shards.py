#!/usr/bin/env python3
"""Reads an arsynth WebDataset export with the `webdataset` package and checks it against the
dataset's own files.

For every sample the `webdataset` package yields from DATASET/webdataset/shard-*.tar (in
order, unshuffled): its key names a frame of the dataset (<scene>/<sequence>/<stem>), and its
members are exactly that frame's files (<stem>.<suffix> in the sequence folder), byte for byte.
Every frame the manifest lists is one sample. The tar members' metadata is checked with
Python's tarfile: regular files, mode 0644, mtime 0, uid and gid 0.
Prints a JSON summary. Usage: read_shards.py DATASET
"""
import glob
import json
import os
import sys
import tarfile

import webdataset as wds


def main():
    dataset = sys.argv[1]
    shards = sorted(glob.glob(os.path.join(dataset, "webdataset", "shard-*.tar")))
    if not shards:
        raise SystemExit(f"no shards in {dataset}/webdataset")
    for path in shards:
        with tarfile.open(path) as t:
            for m in t.getmembers():
                if not m.isfile() or m.mode != 0o644 or m.mtime != 0 or m.uid != 0 or m.gid != 0:
                    raise ValueError(f"{path}: {m.name}: mode {m.mode:o}, mtime {m.mtime}, uid {m.uid}, gid {m.gid}")
    manifest = json.load(open(os.path.join(dataset, "manifest.json")))
    # Per frame in order: its key (dots in names made underscores, as README says) and folder.
    frames = [
        (f"{s['scene'].replace('.', '_')}/{s['sequence'].replace('.', '_')}/{i:06}", os.path.join(dataset, s["scene"], s["sequence"]), f"{i:06}")
        for s in manifest["sequences"]
        for i in range(s["frames"])
    ]
    expected = [k for k, _, _ in frames]
    keys, per_shard, members = [], {}, 0
    for sample in wds.WebDataset(shards, shardshuffle=False):
        key = sample["__key__"]
        keys.append(key)
        shard = os.path.basename(sample["__url__"])
        per_shard[shard] = per_shard.get(shard, 0) + 1
        if len(keys) > len(frames) or frames[len(keys) - 1][0] != key:
            raise ValueError(f"sample {len(keys) - 1} is {key}, the manifest's frame there {frames[len(keys) - 1][0] if len(keys) <= len(frames) else 'none'}")
        _, folder, stem = frames[len(keys) - 1]
        files = {n[len(stem) + 1:] for n in os.listdir(folder) if n.startswith(stem + ".")}
        got = {k for k in sample if not k.startswith("__")}
        if got != files:
            raise ValueError(f"{key}: members {sorted(got)}, the frame's files {sorted(files)}")
        for suffix in got:
            with open(os.path.join(folder, f"{stem}.{suffix}"), "rb") as f:
                if f.read() != sample[suffix]:
                    raise ValueError(f"{key}.{suffix} differs from the dataset's file")
            members += 1
    if keys != expected:
        raise ValueError(f"samples {keys[:5]}… are not the manifest's frames in order {expected[:5]}…")
    print(json.dumps({"samples": len(keys), "members": members, "per_shard": per_shard}))


if __name__ == "__main__":
    main()
