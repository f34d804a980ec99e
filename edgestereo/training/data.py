"""The data stream of a stage: datasets from the config, the step-indexed batch sampler,
per-sample augmentation seeded by (seed, stage, epoch, index), and the loader."""
from __future__ import annotations

import signal

import numpy as np
from torch.utils.data import DataLoader, Dataset, Sampler, default_collate

from ..config import ConfigError


def _dataset_classes():
    from .. import data

    return {"synthetic": data.SyntheticStereo, "layered": data.LayeredStereo, "flyingthings3d": data.FlyingThings3D,
            "kitti": data.KITTIStereo, "middlebury": data.Middlebury, "edge": data.EdgeDataset,
            "multicue": data.MulticueEdges, "pascal_context": data.PascalContextEdges}


EDGE_NAMES = ("edge", "synthetic", "layered", "multicue", "pascal_context", "mix")
SCENES = ("synthetic", "layered")  # stereo generators whose edge_view() is an edge dataset


def _construct(classes, name: str, kwargs: dict, key: str):
    if "root" in kwargs and kwargs["root"] is None:
        raise ConfigError(f"{key}.root: not set; give the {name} directory (--set {key}.root=DIR), "
                          f"or train on synthetic scenes with --config tiny_synthetic")
    for k, v in list(kwargs.items()):
        if isinstance(v, list):
            kwargs[k] = tuple(v)
    try:
        return classes[name](**kwargs)
    except (TypeError, ValueError, FileNotFoundError) as e:
        raise ConfigError(f"{key} ({name}): {e}") from None


def _edge_dataset(spec: dict, key: str) -> Dataset:
    """An edge dataset of ``data.edge``: ``rotations`` and ``flip`` (the paper's offline
    augmentation, :class:`~edgestereo.data.EdgeVariants`) apply to any of them; ``mix``
    concatenates its ``parts`` (name -> spec)."""
    from ..data import EdgeMix, EdgeVariants

    kwargs = dict(spec)
    name = kwargs.pop("name")
    if name not in EDGE_NAMES:
        raise ConfigError(f"{key}.name: stage 1 needs an edge dataset (one of {EDGE_NAMES}), got {name!r}")
    rotations, flip = kwargs.pop("rotations", [0]), kwargs.pop("flip", False)
    if name == "mix":
        parts = kwargs.pop("parts", None)
        if kwargs or not isinstance(parts, dict) or not parts:
            raise ConfigError(f"{key}: 'mix' takes 'parts' (dataset name -> its settings) only, got {spec!r}")
        ds = EdgeMix({part: _edge_dataset({"name": part, **(sub or {})}, f"{key}.parts.{part}")
                      for part, sub in parts.items()})
    else:
        ds = _construct(_dataset_classes(), name, kwargs, key)
        ds = ds.edge_view() if name in SCENES else ds
    try:
        return ds if list(rotations) == [0] and not flip else EdgeVariants(ds, rotations, flip)
    except (TypeError, ValueError) as e:
        raise ConfigError(f"{key}: {e}") from None


def build_dataset(spec: dict, key: str) -> Dataset:
    """The dataset of config section ``key`` (``data.stereo``, ``data.edge``, ``data.val``).

    ``name: synthetic`` (or ``layered``) in ``data.edge`` is the edge view of those synthetic scenes.
    """
    if key == "data.edge":
        return _edge_dataset(spec, key)
    classes = _dataset_classes()
    kwargs = dict(spec)
    name = kwargs.pop("name")
    if name not in classes:
        raise ConfigError(f"{key}.name: expected one of {sorted(classes)}, got {name!r}")
    if name in EDGE_NAMES and name not in SCENES:
        raise ConfigError(f"{key}.name: {name!r} has no stereo pairs; use a stereo dataset")
    return _construct(classes, name, kwargs, key)


class StageBatches(Sampler):
    """This process's share of each global batch of one stage, as lists of ``(epoch, index)``.

    Step ``i`` (``start <= i < stop``) of a stage takes global batch ``i mod S`` (``S = n // B``
    full batches per epoch) of epoch ``e = i // S``, in the permutation ``default_rng([seed, 1,
    stage, e])``; rank ``r`` of ``P`` takes its slice ``[r B/P, (r+1) B/P)``. A function of the
    step alone: resuming at step i continues the same stream.
    """

    def __init__(self, n: int, global_batch: int, seed: int, stage: int, start: int, stop: int,
                 rank: int = 0, world_size: int = 1):
        if global_batch % world_size:
            raise ConfigError(f"stage{stage}.batch_size: {global_batch} is not divisible by the "
                              f"{world_size} processes")
        if n < global_batch:
            raise ConfigError(f"stage{stage}.batch_size: {global_batch} is larger than the training set ({n})")
        self.n, self.batch, self.seed, self.stage = n, global_batch, seed, stage
        self.start, self.stop, self.rank, self.per_rank = start, stop, rank, global_batch // world_size
        self.per_epoch = n // global_batch
        self._perm = (None, None)

    def position(self, step: int) -> tuple[int, int]:
        """(epoch, batch within the epoch) of ``step``."""
        return divmod(step, self.per_epoch)

    def permutation(self, epoch: int) -> np.ndarray:
        if self._perm[0] != epoch:
            self._perm = (epoch, np.random.default_rng([self.seed, 1, self.stage, epoch]).permutation(self.n))
        return self._perm[1]

    def global_batch(self, step: int) -> list[tuple[int, int]]:
        epoch, k = self.position(step)
        perm = self.permutation(epoch)
        return [(epoch, int(j)) for j in perm[k * self.batch:(k + 1) * self.batch]]

    def __len__(self) -> int:
        return max(self.stop - self.start, 0)

    def __iter__(self):
        lo = self.rank * self.per_rank
        for step in range(self.start, self.stop):
            yield self.global_batch(step)[lo:lo + self.per_rank]


class StageData(Dataset):
    """``dataset`` indexed by ``(epoch, index)``: the sample restricted to ``keys``, augmented
    with ``default_rng([seed, 2, stage, epoch, index])``."""

    def __init__(self, dataset, augment, keys, seed: int, stage: int):
        self.dataset, self.augment, self.keys, self.seed, self.stage = dataset, augment, tuple(keys), seed, stage

    def __len__(self) -> int:
        return len(self.dataset)

    def __getitem__(self, item):
        epoch, index = item
        sample = self.dataset[index]
        sample = {k: sample[k] for k in self.keys}
        if self.augment is not None:
            sample = self.augment(sample, np.random.default_rng([self.seed, 2, self.stage, epoch, index]))
        return sample


def _worker_init(_worker_id):
    # Ctrl-C reaches the whole process group: the main process handles it (saves and stops);
    # a worker dying of it would turn a clean stop into a DataLoader error.
    signal.signal(signal.SIGINT, signal.SIG_IGN)


def _augment(cfg: dict, stage: int, sample_size):
    """The stage's augmentation: ``data``'s settings, with the stage's crop (``null`` = ``data.crop``)
    and without the random scaling / photometric changes where the stage turns them off (the
    paper's stage 1 only crops, and pads images smaller than its 513 x 513 crop)."""
    from ..data import StereoAugment

    d, s = cfg["data"], cfg[f"stage{stage}"]
    crop = s["crop"] or d["crop"]
    scale_range = d["scale_range"] if s["random_scale"] else None
    pad = s.get("pad", False)
    if crop is not None and scale_range is None and not pad and (crop[0] > sample_size[0] or crop[1] > sample_size[1]):
        raise ConfigError(f"data.crop: {list(crop)} is larger than the training samples {list(sample_size)} "
                          f"and stage {stage} neither rescales nor pads them")
    return StereoAugment(crop_size=None if crop is None else tuple(crop), scale_range=scale_range,
                         color_shift=d["color_shift"] / 255.0 if s["photometric"] else 0.0,
                         contrast_range=d["contrast_range"] if s["photometric"] else None, pad=pad)


def stage_loader(dataset, sampler: StageBatches, cfg: dict, stage: int, keys, size) -> DataLoader:
    """The DataLoader of one stage: ``sampler``'s batches of ``dataset`` restricted to
    ``keys`` and augmented as the config says (``size``: the samples' height and width)."""
    stage_data = StageData(dataset, _augment(cfg, stage, size), keys, cfg["seed"], stage)
    workers = cfg["data"]["workers"]
    return DataLoader(stage_data, batch_sampler=sampler, num_workers=workers, collate_fn=default_collate,
                      worker_init_fn=_worker_init if workers else None,
                      persistent_workers=False, prefetch_factor=2 if workers else None)
