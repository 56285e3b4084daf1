#!/usr/bin/env python3
"""The Python package's benchmarks (figures, not pass/fail), with the package installed in the
running interpreter (e.g. target/python-venv/bin/python):

  tools/bench/python.py speed [SEQUENCES=4] [FRAMES=24]   stream vs generate frames/s, one sitting
  tools/bench/python.py loader [SEQUENCES=10] [FRAMES=24] open + DataLoader frames/s, 0/2/4 workers
  tools/bench/python.py rss [FRAMES=10000]                a stream loop's resident memory, every 1,000 frames

Each runs on the bundled scene and shoe (1–3 objects) under WORK (default /tmp/arsynth-bench-python).
Compare figures only within a sitting: this machine's speed drifts over minutes."""

import os
import pathlib
import shutil
import sys
import time

import arsynth

WORK = pathlib.Path(os.environ.get("WORK", "/tmp/arsynth-bench-python"))


def config(sequences, frames, **output):
    return {"sequences": {"per_scene": sequences, "frames": frames}, "output": dict(output)}


def speed(sequences=4, frames=24):
    WORK.mkdir(parents=True, exist_ok=True)
    for rgb in ("jpeg", "png"):
        cfg = config(sequences, frames, rgb_format=rgb)
        out = WORK / f"speed-{rgb}"
        shutil.rmtree(out, ignore_errors=True)
        t = time.perf_counter()
        arsynth.generate(cfg, out=out)
        generate_s = time.perf_counter() - t
        t = time.perf_counter()
        n = sum(1 for _ in arsynth.stream(cfg))
        stream_s = time.perf_counter() - t
        total = sequences * frames
        assert n == total, (n, total)
        print(f"rgb {rgb}: {total} frames; generate {total / generate_s:.2f} frames/s ({generate_s:.1f} s), "
              f"stream {total / stream_s:.2f} frames/s ({stream_s:.1f} s); stream/generate {generate_s / stream_s:.2f}x")


def loader(sequences=10, frames=24):
    import torch
    from torch.utils.data import DataLoader

    import arsynth.torch as at

    out = WORK / "loader"
    if not (out / "manifest.json").exists():
        shutil.rmtree(out, ignore_errors=True)
        arsynth.generate(config(sequences, frames), out=out)
    data = at.FrameDataset(out)
    for workers in (0, 2, 4):
        for batch_size in (1, 8):
            loader = DataLoader(data, batch_size=batch_size, num_workers=workers, collate_fn=at.collate)
            t = time.perf_counter()
            n = 0
            for batch in loader:
                n += batch["rgb"].shape[0]
            s = time.perf_counter() - t
            print(f"{len(data)} frames, {workers} workers, batches of {batch_size}: {n / s:.1f} frames/s ({s:.1f} s, worker start included)")


def rss_kib():
    for line in open("/proc/self/status"):
        if line.startswith("VmRSS:"):
            return int(line.split()[1])
    raise RuntimeError("no VmRSS")


def rss(frames=10000):
    per_sequence = 24
    cfg = config(-(-frames // per_sequence), per_sequence)
    t = time.perf_counter()
    with arsynth.stream(cfg, frames=frames) as s:
        for k, _ in enumerate(s, 1):
            if k == 1 or k % 1000 == 0:
                print(f"frame {k}: RSS {rss_kib() / 1024:.1f} MiB, {k / (time.perf_counter() - t):.2f} frames/s", flush=True)


if __name__ == "__main__":
    what = sys.argv[1] if len(sys.argv) > 1 else "speed"
    {"speed": speed, "loader": loader, "rss": rss}[what](*map(int, sys.argv[2:]))
