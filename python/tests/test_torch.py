"""arsynth.torch against real torch: map-style and streaming datasets under a DataLoader,
across workers and ranks, each frame exactly once per epoch."""

import json
import os

import pytest
import torch
from torch.utils.data import DataLoader

import arsynth
import arsynth.torch as at
from conftest import cli, config_toml, frame_files, run_python


def key(frame):
    return f"{frame['sequence']}/{frame['index']:06}"


def test_frame_dataset_under_workers_gives_every_frame_once(cli_dataset):
    _, dataset = cli_dataset
    frames = at.FrameDataset(dataset)
    loader = DataLoader(frames, batch_size=3, num_workers=2, collate_fn=at.collate)
    seen = []
    for batch in loader:
        assert batch["rgb"].dtype == torch.uint8 and batch["rgb"].shape[1:] == (480, 640, 3)
        assert batch["mask"].dtype == torch.uint16 and batch["nocs"].dtype == torch.float32
        assert batch["depth"].shape == batch["mask"].shape and batch["heatmap"].dim() == 3
        assert isinstance(batch["labels"], list) and len(batch["labels"]) == batch["rgb"].shape[0]
        seen += [f"{s}/{i:06}" for s, i in zip(batch["sequence"], batch["index"])]
        for labels, image in zip(batch["labels"], batch["rgb"]):
            assert image.shape[:2] == (labels["image"]["height"], labels["image"]["width"])
    want = [str(p.relative_to(dataset)).removesuffix(".labels.json") for p in frame_files(dataset)]
    assert sorted(seen) == sorted(want) and len(seen) == len(set(seen))


@pytest.fixture(scope="module")
def four_sequences(tmp_path_factory):
    """(config, dataset) with a unit for each of 2 workers × 2 ranks."""
    root = tmp_path_factory.mktemp("four")
    config = root / "config.toml"
    config.write_text(config_toml(sequences=4, frames=2, seed=9))
    cli("generate", "--quiet", "--config", config, "--out", root / "dataset")
    return config, root / "dataset"


def test_stream_dataset_two_workers_times_two_ranks_cover_every_frame_once(four_sequences):
    config, dataset = four_sequences
    script = f"""
import json, torch
from torch.utils.data import DataLoader
import arsynth.torch as at
loader = DataLoader(at.StreamDataset({str(config)!r}), batch_size=2, num_workers=2, collate_fn=at.collate)
seen = []
for batch in loader:
    seen += [[f"{{s}}/{{i:06}}", l] for s, i, l in zip(batch["sequence"], batch["index"], batch["labels"])]
print(json.dumps(seen))
"""
    seen = []
    for rank in range(2):
        r = run_python(script, env={"RANK": str(rank), "WORLD_SIZE": "2"})
        assert r.returncode == 0, r.stderr
        mine = json.loads(r.stdout.strip().splitlines()[-1])
        assert len(mine) == 4, f"rank {rank}: {len(mine)} frames, one unit for each worker expected"
        seen += mine
    want = {str(p.relative_to(dataset)).removesuffix(".labels.json"): json.loads(p.read_text()) for p in frame_files(dataset)}
    keys = [k for k, _ in seen]
    assert len(keys) == len(set(keys)), "a frame produced twice"
    assert dict(seen) == want


def test_worker_shards_follow_ranks_and_workers(monkeypatch):
    monkeypatch.setenv("RANK", "1")
    monkeypatch.setenv("WORLD_SIZE", "3")
    assert at.rank_and_world() == (1, 3)
    assert at.worker_shard() == (1, 3)
    monkeypatch.setenv("RANK", "3")
    with pytest.raises(ValueError):
        at.rank_and_world()


def test_set_epoch_reaches_persistent_workers(four_sequences):
    config, _ = four_sequences
    script = f"""
import json
from torch.utils.data import DataLoader
import arsynth.torch as at
data = at.StreamDataset({str(config)!r}, seed=9)
loader = DataLoader(data, batch_size=2, num_workers=2, persistent_workers=True, collate_fn=at.collate)
epochs = []
for epoch in range(3):
    data.set_epoch(epoch % 2)
    epochs.append(sorted(json.dumps(l["objects"]) for batch in loader for l in batch["labels"]))
print(json.dumps(epochs))
"""
    r = run_python(script)
    assert r.returncode == 0, r.stderr
    first, second, third = json.loads(r.stdout.strip().splitlines()[-1])
    assert len(first) == len(second) == 8 and first != second and third == first


def test_set_epoch_renders_new_frames(cli_dataset):
    config, _ = cli_dataset
    data = at.StreamDataset(config, seed=5)
    first = [f["labels"]["objects"] for f in data]
    data.set_epoch(1)
    second = [f["labels"]["objects"] for f in data]
    assert len(first) == len(second) == 6 and first != second
    data.set_epoch(0)
    assert [f["labels"]["objects"] for f in data] == first


def test_a_fork_reads_but_does_not_render_after_its_parent_rendered(cli_dataset):
    """A forked child of a parent that read frames reads too (the package's pool is made again
    per process); one of a parent that rendered is told why it cannot render (rayon's global
    threads do not survive a fork) instead of waiting forever."""
    config, dataset = cli_dataset
    script = f"""
import arsynth, os
d = arsynth.open({str(dataset)!r})
d[0]
def child(work):
    pid = os.fork()
    if pid == 0:
        try:
            work()
            os._exit(0)
        except RuntimeError as e:
            os._exit(5 if "spawn" in str(e) else 4)
    return os.waitstatus_to_exitcode(os.waitpid(pid, 0)[1])
read = child(lambda: d.read_many([1, 2]))
list(arsynth.stream({str(config)!r}, frames=1))
render = child(lambda: list(arsynth.stream({str(config)!r}, frames=1)))
read_after = child(lambda: d[3])
print(read, render, read_after)
"""
    r = run_python(script, timeout=300)
    assert r.returncode == 0, r.stderr
    assert r.stdout.strip().splitlines()[-1] == "0 5 0", r.stdout
