"""PyTorch datasets over arsynth (imported only where torch is installed).

- :class:`FrameDataset`: a finished dataset on disk, map-style;
- :class:`StreamDataset`: frames rendered as the loader asks for them, an ``IterableDataset``
  with nothing written to disk;
- :func:`collate`: a batch as stacked tensors, plus the list of label dicts.

Work is split so that each frame is produced exactly once per epoch: a ``StreamDataset``
gives DataLoader worker ``w`` of ``W`` on rank ``r`` of ``R`` the shard ``r * W + w`` of
``R * W`` (the units of ``arsynth generate --shard``, one per sequence); a ``FrameDataset``
is indexed by the DataLoader's sampler (a ``DistributedSampler`` across ranks).
"""

from __future__ import annotations

import multiprocessing
import os
from typing import Any, Dict, Iterator, List, Optional, Sequence, Tuple, Union

import numpy as np
import torch
from torch.utils.data import Dataset as _MapDataset
from torch.utils.data import IterableDataset, get_worker_info

import arsynth

__all__ = ["FrameDataset", "StreamDataset", "collate", "to_tensors", "rank_and_world", "worker_shard"]


def to_tensors(frame: Dict[str, Any]) -> Dict[str, Any]:
    """The frame with its arrays as tensors (sharing their memory); other values unchanged."""
    return {k: torch.from_numpy(v) if isinstance(v, np.ndarray) else v for k, v in frame.items()}


def rank_and_world() -> Tuple[int, int]:
    """This process's rank and the number of ranks: ``torch.distributed`` when it is
    initialized, else the ``RANK`` and ``WORLD_SIZE`` environment variables, else 0 of 1."""
    if torch.distributed.is_available() and torch.distributed.is_initialized():
        return torch.distributed.get_rank(), torch.distributed.get_world_size()
    rank, world = int(os.environ.get("RANK", "0")), int(os.environ.get("WORLD_SIZE", "1"))
    if world < 1 or not 0 <= rank < world:
        raise ValueError(f"RANK={rank} and WORLD_SIZE={world}: a rank is 0 to WORLD_SIZE - 1")
    return rank, world


def worker_shard() -> Tuple[int, int]:
    """The shard ``(index, count)`` of this DataLoader worker on this rank: workers of all
    ranks together cover every unit exactly once."""
    rank, world = rank_and_world()
    info = get_worker_info()
    worker, workers = (info.id, info.num_workers) if info is not None else (0, 1)
    return rank * workers + worker, world * workers


class FrameDataset(_MapDataset):
    """A finished arsynth dataset, map-style: ``dataset[i]`` is frame ``i`` with tensors
    (see :func:`to_tensors`), after ``transform`` when one is given."""

    def __init__(self, path: Union[str, "os.PathLike[str]"], transform: Optional[Any] = None) -> None:
        self.path = os.fspath(path)
        self.transform = transform
        self._dataset: Optional[arsynth.Dataset] = arsynth.open(self.path)
        self._len = len(self._dataset)

    def _frames(self) -> arsynth.Dataset:
        # Opened again in a worker started by spawn or forkserver (the handle is not pickled).
        if self._dataset is None:
            self._dataset = arsynth.open(self.path)
        return self._dataset

    def __getstate__(self) -> Dict[str, Any]:
        state = dict(self.__dict__)
        state["_dataset"] = None
        return state

    def __len__(self) -> int:
        return self._len

    def __getitem__(self, index: int) -> Dict[str, Any]:
        frame = to_tensors(self._frames()[index])
        return self.transform(frame) if self.transform is not None else frame

    def __getitems__(self, indices: Sequence[int]) -> List[Dict[str, Any]]:
        """A batch's frames decoded side by side (the DataLoader calls it for a batch)."""
        frames = [to_tensors(f) for f in self._frames().read_many(list(indices))]
        return [self.transform(f) for f in frames] if self.transform is not None else frames


class StreamDataset(IterableDataset):
    """Frames rendered as the DataLoader asks for them, never stored.

    Each worker of each rank renders its own shard of the dataset ``config`` describes
    (:func:`worker_shard`), so an epoch produces every frame exactly once. :meth:`set_epoch`
    (or ``epoch=``) changes the seed, so each epoch's frames are new; epoch 0 renders what
    ``arsynth generate`` would write for the config and seed.
    """

    def __init__(self, config: arsynth.ConfigLike = None, seed: Optional[int] = None, epoch: int = 0, transform: Optional[Any] = None) -> None:
        super().__init__()
        self.config = config
        self.seed = seed
        self.transform = transform
        # Shared with the workers, so that persistent workers see set_epoch too.
        self._epoch = multiprocessing.RawValue("q", int(epoch))

    @property
    def epoch(self) -> int:
        return int(self._epoch.value)

    def set_epoch(self, epoch: int) -> None:
        """Render epoch ``epoch``'s frames from the next iteration on (in persistent workers too)."""
        if int(epoch) < 0:
            raise ValueError(f"epoch must be 0 or more, not {epoch}")
        self._epoch.value = int(epoch)

    def __iter__(self) -> Iterator[Dict[str, Any]]:
        with arsynth.stream(self.config, seed=self.seed, shard=worker_shard(), epoch=self.epoch) as frames:
            for frame in frames:
                frame = to_tensors(frame)
                yield self.transform(frame) if self.transform is not None else frame


def collate(batch: Sequence[Dict[str, Any]]) -> Dict[str, Any]:
    """A DataLoader's ``collate_fn``: each array key stacked into one tensor (a list where the
    frames' sizes differ), ``labels`` as the list of label dicts, other keys as lists."""
    if not batch:
        return {}
    out: Dict[str, Any] = {}
    for key in batch[0]:
        values = [frame[key] for frame in batch]
        first = values[0]
        stackable = isinstance(first, torch.Tensor) and all(isinstance(v, torch.Tensor) and v.shape == first.shape for v in values)
        out[key] = torch.stack(values) if stackable and key != "labels" else values
    return out
