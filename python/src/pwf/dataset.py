"""A recording's trials as a map-style dataset, for PyTorch or any loop.

``TrialDataset`` has ``__len__`` and ``__getitem__``, which is all
``torch.utils.data.DataLoader`` asks of a dataset; it needs no torch
itself. With ``tensors=True`` (``pip install 'pwf[torch]'``) its arrays
come as ``torch.Tensor``.
"""

from __future__ import annotations

import os
from collections.abc import Iterable
from typing import Any

import numpy as np

from .recording import ARM_STATE, AUDIO_CHUNK, IMAGE, Recording, TrialData


class TrialDataset:
    """Each playing or cutting trial of one or more recordings: its labels,
    the arm's states as a (samples, fields) float array with
    :attr:`arm_columns`, each microphone's sound as (frames, channels)
    float32, and each camera's frames, decoded.

    ``topics`` narrows what is read (default: every arm, microphone and
    camera); ``transform`` is applied to each item."""

    def __init__(
        self,
        recordings: str | os.PathLike | Iterable[str | os.PathLike],
        topics: Iterable[str] | None = None,
        tensors: bool = False,
        transform: Any = None,
    ):
        paths = [recordings] if isinstance(recordings, (str, os.PathLike)) else list(recordings)
        self.transform = transform
        self._to_tensor = _torch_from_numpy() if tensors else None
        self.items: list[dict] = []
        self.arm_columns: list[str] = []
        for path in paths:
            recording = Recording(path)
            wanted = topics
            if wanted is None:
                kinds = (ARM_STATE, AUDIO_CHUNK, IMAGE)
                wanted = [t for t, e in recording.topics.items() if e["schema"] in kinds]
            for data in recording.iter_trials(wanted):
                self.items.append(self._item(data))

    def __len__(self) -> int:
        return len(self.items)

    def __getitem__(self, index: int) -> dict:
        item = self.items[index]
        if self._to_tensor is not None:
            item = _map_arrays(item, self._to_tensor)
        return self.transform(item) if self.transform else item

    def _item(self, data: TrialData) -> dict:
        item: dict[str, Any] = {"id": data.trial.id, "labels": data.trial.labels, "audio": {}, "images": {}}
        for topic in data.topics(ARM_STATE):
            table = data.table(topic).drop(columns=["seq", "t_ns"])
            self.arm_columns = list(table.columns)
            item.setdefault("arm", {})[topic] = table.to_numpy(np.float64)
        for topic in data.topics(AUDIO_CHUNK):
            item["audio"][topic] = data.audio(topic).samples
        for topic in data.topics(IMAGE):
            item["images"][topic] = [frame for _, frame in data.images(topic)]
        return item


def _torch_from_numpy():
    try:
        import torch
    except ImportError:
        raise ImportError("tensors=True needs PyTorch: pip install 'pwf[torch]'") from None
    return torch.from_numpy


def _map_arrays(value: Any, convert) -> Any:
    if isinstance(value, np.ndarray):
        return convert(np.array(value))  # a writable copy: frames decode read-only
    if isinstance(value, dict):
        return {k: _map_arrays(v, convert) for k, v in value.items()}
    if isinstance(value, list):
        return [_map_arrays(v, convert) for v in value]
    return value
