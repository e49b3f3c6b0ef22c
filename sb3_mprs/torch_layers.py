"""Features extractors of :class:`~sb3_mprs.policies.CentralisedCriticPolicy`: what the actor and the critic read.

Each extractor reads one entry (``key``) of a ``Dict`` observation and turns it into a feature vector:

- :class:`KeyFlattenExtractor` (``"flatten"``): the entry flattened, optionally normalised per feature;
- :class:`MapEncoderExtractor` (``"map"``): the map channels of the entry read as images by a small CNN
  (optionally around the UAV, an egocentric window), concatenated with the rest of the entry as a vector.

Both normalise their inputs with :class:`RunningNormalizer` when ``normalize=True``: running
statistics kept in the module's buffers, so they are saved in the model zip and travel with an
exported actor; :meth:`~sb3_mprs.MPRSPPO.train` folds each rollout into them after the PPO update
(``update_statistics``), so the statistics used to act and to train on one rollout are the same.
Both can also append an *action prior* (``prior_block``): the z-scores of a block of the raw entry
with one value per action (the lookahead's next-cell coverage of the rich observation), which
:class:`~sb3_mprs.policies.ResidualPriorHead` adds to the logits.

Every extractor has ``encode(x)`` (the entry's tensor to features: the acting path that
:mod:`sb3_mprs.deploy` exports) and ``forward(observations) = encode(observations[key])``.
"""

from __future__ import annotations

from typing import Any

import gymnasium
import numpy as np
import torch as th
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor
from torch import nn

__all__ = [
    "FEATURES_EXTRACTORS",
    "KeyFlattenExtractor",
    "MapEncoderExtractor",
    "RunningNormalizer",
    "features_extractor_class",
]


class RunningNormalizer(nn.Module):
    """Per-feature (or per-channel) running mean and variance, applied as ``clip((x - mean) / std)``.

    The statistics are merged batch by batch with Chan et al.'s parallel formula (SB3's
    ``RunningMeanStd``, which ``VecNormalize`` uses) in float64 buffers; each :meth:`update` turns
    them into the float32 ``shift`` and ``scale`` that :meth:`forward` applies.  Before the first
    :meth:`update` the module is the identity (mean 0, variance 1) up to the clip.

    :param size: number of features (``x`` is ``(..., size)``), or of channels when ``channel_dim`` is set
    :param clip: the normalised values are clipped to ``[-clip, clip]``
    :param center: subtract the mean (``False``: divide by the root mean square, so that 0 stays 0;
        for maps, where 0 means "no mass" and a window's padding is 0)
    :param channel_dim: ``None`` (statistics per feature of the last axis) or the axis of the channels
        of an image batch ``(B, C, H, W)`` (``1``): statistics per channel over every pixel
    :param epsilon: added to the variance
    """

    mean: th.Tensor
    var: th.Tensor
    count: th.Tensor
    shift: th.Tensor
    scale: th.Tensor

    def __init__(
        self,
        size: int,
        clip: float = 10.0,
        center: bool = True,
        channel_dim: int | None = None,
        epsilon: float = 1e-8,
    ) -> None:
        super().__init__()
        if not isinstance(size, int) or size < 1:
            raise ValueError(f"RunningNormalizer.size must be an int >= 1, got {size!r}")
        if not clip > 0:
            raise ValueError(f"RunningNormalizer.clip must be > 0, got {clip!r}")
        self.size = size
        self.clip = float(clip)
        self.center = bool(center)
        self.channel_dim = channel_dim
        self.epsilon = float(epsilon)
        self.register_buffer("mean", th.zeros(size, dtype=th.float64))
        self.register_buffer("var", th.ones(size, dtype=th.float64))
        self.register_buffer("count", th.tensor(0.0, dtype=th.float64))
        # what forward applies, ``(x - shift) * scale`` in float32, recomputed from the statistics by update()
        self.register_buffer("shift", th.zeros(size))
        self.register_buffer("scale", th.ones(size))
        self._refresh()

    def _refresh(self) -> None:
        with th.no_grad():
            spread = self.var if self.center else self.var + self.mean * self.mean
            self.shift.copy_(self.mean if self.center else th.zeros_like(self.mean))
            self.scale.copy_(1.0 / th.sqrt(spread + self.epsilon))

    def forward(self, x: th.Tensor) -> th.Tensor:
        shift, scale = self.shift, self.scale
        if self.channel_dim is not None:
            shape = [1] * x.dim()
            shape[self.channel_dim] = self.size
            shift, scale = shift.reshape(shape), scale.reshape(shape)
        # in place on the fresh difference: the same values as ((x - shift) * scale).clamp(...), two allocations fewer
        return (x - shift).mul_(scale).clamp_(-self.clip, self.clip)

    @th.no_grad()
    def update(self, x: th.Tensor) -> None:
        """Merge a batch (``(M, size)``, or ``(M, C, H, W)`` with ``channel_dim=1``) into the statistics.

        :raises ValueError: an empty batch, one of another width, or one holding NaN or infinity
        """
        x = x.detach().to(th.float64)
        if self.channel_dim is not None:
            x = x.movedim(self.channel_dim, -1)
        x = x.reshape(-1, x.shape[-1]) if x.dim() > 0 else x
        if x.dim() != 2 or x.shape[-1] != self.size or len(x) == 0:
            raise ValueError(
                f"RunningNormalizer.update needs a non-empty batch of width {self.size}, got {tuple(x.shape)}"
            )
        batch_mean = x.mean(dim=0)
        batch_var = x.var(dim=0, unbiased=False)
        # a NaN or an infinity in a column makes its mean or variance NaN or infinite: checking the two
        # statistics is checking the batch, at a fraction of the cost of th.isfinite(x) on every value
        if not (th.isfinite(batch_mean).all() and th.isfinite(batch_var).all()):
            raise ValueError("RunningNormalizer.update got NaN or infinite values (or values whose variance overflows)")
        n = float(len(x))
        total = self.count + n
        delta = batch_mean - self.mean
        m2 = self.var * self.count + batch_var * n + delta * delta * self.count * n / total
        self.mean.add_(delta * n / total)
        self.var.copy_(m2 / total)
        self.count.copy_(total)
        self._refresh()


def _check_block(name: str, block: Any, width: int) -> tuple[int, int] | None:
    """``block`` as ``(start, stop)`` with ``0 <= start < stop <= width``, or ``None``."""
    if block is None:
        return None
    ok = isinstance(block, (tuple, list)) and len(block) == 2 and all(isinstance(v, int) for v in block)
    if not ok or not 0 <= block[0] < block[1] <= width:
        raise ValueError(f"{name} must be None or (start, stop) with 0 <= start < stop <= {width}, got {block!r}")
    return int(block[0]), int(block[1])


def _entry_width(observation_space: gymnasium.spaces.Space, key: str, owner: str) -> int:
    if not isinstance(observation_space, gymnasium.spaces.Dict) or key not in observation_space.spaces:
        raise ValueError(f"{owner} needs a Dict observation space with key {key!r}, got {observation_space}")
    return gymnasium.spaces.flatdim(observation_space[key])


def prior_scores(x: th.Tensor, block: tuple[int, int]) -> th.Tensor:
    """Per-row z-scores of ``x[:, start:stop]`` (0 where the row is constant): one score per action."""
    scores = x[:, block[0] : block[1]]
    centred = scores - scores.mean(dim=1, keepdim=True)
    std = th.sqrt((centred * centred).mean(dim=1, keepdim=True))
    return centred / (std + 1e-6)


class KeyFlattenExtractor(BaseFeaturesExtractor):
    """Flatten one entry of a ``Dict`` observation, optionally normalised per feature.

    :param observation_space: a ``gymnasium.spaces.Dict``
    :param key: the entry to read
    :param normalize: normalise each feature by its running statistics (:class:`RunningNormalizer`)
    :param prior_block: ``None`` or ``(start, stop)`` of a block of the entry with one value per action,
        whose per-row z-scores are appended to the features (read by
        :class:`~sb3_mprs.policies.ResidualPriorHead`)
    """

    def __init__(
        self,
        observation_space: gymnasium.spaces.Dict,
        key: str = "local",
        normalize: bool = False,
        prior_block: tuple[int, int] | None = None,
    ) -> None:
        width = _entry_width(observation_space, key, "KeyFlattenExtractor")
        block = _check_block("KeyFlattenExtractor.prior_block", prior_block, width)
        n_prior = 0 if block is None else block[1] - block[0]
        super().__init__(observation_space, width + n_prior)
        self.key = key
        self.prior_block = block
        self.n_prior = n_prior
        self.flatten = nn.Flatten()
        self.normalizer = RunningNormalizer(width) if normalize else None

    def encode(self, x: th.Tensor) -> th.Tensor:
        """The features of the entry's tensor ``(B, ...)``."""
        flat = self.flatten(x)
        out = flat if self.normalizer is None else self.normalizer(flat)
        if self.prior_block is None:
            return out
        return th.cat([out, prior_scores(flat, self.prior_block)], dim=1)

    def forward(self, observations: dict[str, th.Tensor]) -> th.Tensor:  # type: ignore[override]
        return self.encode(observations[self.key])

    def update_statistics(self, observations: dict[str, th.Tensor]) -> None:
        """Fold a batch of observations into the normaliser (nothing without one)."""
        if self.normalizer is not None:
            self.normalizer.update(self.flatten(observations[self.key]))


class MapEncoderExtractor(BaseFeaturesExtractor):
    """Read the map channels of one entry as images (a small CNN), the rest of it as a vector.

    The entry (flat, width ``L``) holds ``C`` maps of ``G x G`` cells, row-major, at
    ``map_block = (start, start + C*G*G)``; everything else is the vector part.  With ``position``,
    the maps are read in an egocentric window of ``(2G-1) x (2G-1)`` cells centred on the UAV's
    cell (read from ``x[:, position[0]]`` and ``x[:, position[1]]``, which hold the cell's
    coordinates divided by ``G - 1``), with one more channel marking the cells inside the grid; the
    window holds the whole map wherever the UAV is, and a convolution reads "how far is the mass
    from me" the same everywhere.  Without it, the ``G x G`` maps as they are.

    Features: ``[CNN(maps) (cnn_dim) | vector part (normalised) | prior scores]``.

    :param observation_space: a ``gymnasium.spaces.Dict``
    :param key: the entry to read
    :param map_block: ``(start, stop)`` of the maps in the flat entry
    :param grid_size: ``G``
    :param position: ``None`` or the indices ``(i, j)`` of the UAV's scaled cell coordinates in the entry
    :param channels: output channels of the convolutions (3x3 kernels, no padding)
    :param strides: their strides (as many as ``channels``)
    :param cnn_dim: size of the CNN's output (a linear layer after the convolutions)
    :param normalize: normalise the vector part per feature and each map channel by its running root
        mean square (:class:`RunningNormalizer`)
    :param prior_block: as :class:`KeyFlattenExtractor`'s
    """

    def __init__(
        self,
        observation_space: gymnasium.spaces.Dict,
        key: str = "local",
        map_block: tuple[int, int] | None = None,
        grid_size: int | None = None,
        position: tuple[int, int] | None = None,
        channels: tuple[int, ...] = (16, 32),
        strides: tuple[int, ...] = (2, 2),
        cnn_dim: int = 128,
        normalize: bool = True,
        prior_block: tuple[int, int] | None = None,
    ) -> None:
        width = _entry_width(observation_space, key, "MapEncoderExtractor")
        block = _check_block("MapEncoderExtractor.map_block", map_block, width)
        if block is None or not isinstance(grid_size, int) or grid_size < 2:
            raise ValueError(
                f"MapEncoderExtractor needs map_block=(start, stop) and grid_size >= 2 (MPRSPPO fills both from the "
                f"env's SearchConfig), got map_block={map_block!r}, grid_size={grid_size!r}"
            )
        n_cells = grid_size * grid_size
        if (block[1] - block[0]) % n_cells:
            raise ValueError(
                f"MapEncoderExtractor.map_block {block} must hold whole maps of grid_size**2 = {n_cells} cells"
            )
        if position is not None:
            ok = isinstance(position, (tuple, list)) and len(position) == 2
            ok = ok and all(isinstance(p, int) and 0 <= p < width and not block[0] <= p < block[1] for p in position)
            if not ok:
                raise ValueError(
                    f"MapEncoderExtractor.position must be None or two indices in [0, {width}) outside map_block "
                    f"{block}, got {position!r}"
                )
        channels, strides = tuple(channels), tuple(strides)
        if not channels or not all(isinstance(c, int) and c >= 1 for c in channels):
            raise ValueError(f"MapEncoderExtractor.channels must be a non-empty tuple of ints >= 1, got {channels!r}")
        if len(strides) != len(channels) or not all(isinstance(v, int) and v >= 1 for v in strides):
            raise ValueError(
                f"MapEncoderExtractor.strides must be {len(channels)} ints >= 1 (one per channel), got {strides!r}"
            )
        if not isinstance(cnn_dim, int) or cnn_dim < 1:
            raise ValueError(f"MapEncoderExtractor.cnn_dim must be an int >= 1, got {cnn_dim!r}")
        prior = _check_block("MapEncoderExtractor.prior_block", prior_block, width)
        n_maps = (block[1] - block[0]) // n_cells
        n_vector = width - (block[1] - block[0])
        n_prior = 0 if prior is None else prior[1] - prior[0]
        super().__init__(observation_space, cnn_dim + n_vector + n_prior)
        self.key = key
        self.map_block = block
        self.grid_size = grid_size
        self.n_maps = n_maps
        self.position = None if position is None else (int(position[0]), int(position[1]))
        self.prior_block = prior
        self.n_prior = n_prior
        self.flatten = nn.Flatten()
        side = 2 * grid_size - 1 if position is not None else grid_size
        in_channels = n_maps + (1 if position is not None else 0)
        layers: list[nn.Module] = []
        for out_channels, stride in zip(channels, strides, strict=True):
            layers += [nn.Conv2d(in_channels, out_channels, 3, stride=stride), nn.ReLU()]
            in_channels = out_channels
        layers.append(nn.Flatten())
        self.cnn = nn.Sequential(*layers)
        with th.no_grad():
            n_flat = self.cnn(th.zeros(1, n_maps + (1 if position is not None else 0), side, side)).shape[1]
        self.head = nn.Sequential(nn.Linear(n_flat, cnn_dim), nn.ReLU())
        # peaks of a map are what matter: a wide clip (a cell may hold many times the map's root mean square)
        self.map_normalizer = RunningNormalizer(n_maps, clip=100.0, center=False, channel_dim=1) if normalize else None
        self.vector_normalizer = RunningNormalizer(n_vector) if normalize and n_vector else None
        self._side = side
        # each grid cell's flat index in a window whose cell (0, 0) is the grid's (0, 0)
        cells = (th.arange(grid_size)[:, None] * side + th.arange(grid_size)[None, :]).reshape(-1)
        self._cells: th.Tensor
        self.register_buffer("_cells", cells, persistent=False)

    def _split(self, flat: th.Tensor) -> tuple[th.Tensor, th.Tensor]:
        start, stop = self.map_block
        g = self.grid_size
        maps = flat[:, start:stop].reshape(-1, self.n_maps, g, g)
        vector = th.cat([flat[:, :start], flat[:, stop:]], dim=1)
        return maps, vector

    def _window(self, maps: th.Tensor, flat: th.Tensor) -> th.Tensor:
        """The egocentric ``(2G-1) x (2G-1)`` window of the maps, plus the inside-the-grid channel.

        Each sample's window is a zero canvas with its ``G x G`` maps, and a channel of ones, placed so that the
        UAV's cell lands on the centre: one scatter of the maps' cells into the canvases (no padded copy of the
        maps, no gather of every window cell). ``(B, C+1, W, W)``, in memory channels last."""
        assert self.position is not None
        g, side = self.grid_size, self._side
        n, c = maps.shape[0], maps.shape[1]
        cell = th.round(flat[:, list(self.position)] * (g - 1)).long().clamp(0, g - 1)  # (B, 2)
        corner = (g - 1 - cell[:, 0]) * side + (g - 1 - cell[:, 1])  # where each sample's cell (0, 0) lands
        index = (corner[:, None] + self._cells[None, :])[:, :, None].expand(n, g * g, c + 1)
        values = th.cat([maps.reshape(n, c, g * g), maps.new_ones(n, 1, g * g)], dim=1).transpose(1, 2)
        canvas = maps.new_zeros(n, side * side, c + 1)
        # built channels last (the channels of a cell side by side): the layout CPU convolutions read fastest
        return canvas.scatter_(1, index, values).view(n, side, side, c + 1).permute(0, 3, 1, 2)

    def encode(self, x: th.Tensor) -> th.Tensor:
        """The features of the entry's tensor ``(B, ...)``."""
        flat = self.flatten(x)
        maps, vector = self._split(flat)
        if self.map_normalizer is not None:
            maps = self.map_normalizer(maps)
        if self.vector_normalizer is not None:
            vector = self.vector_normalizer(vector)
        images = maps if self.position is None else self._window(maps, flat)
        parts = [self.head(self.cnn(images)), vector]
        if self.prior_block is not None:
            parts.append(prior_scores(flat, self.prior_block))
        return th.cat(parts, dim=1)

    def forward(self, observations: dict[str, th.Tensor]) -> th.Tensor:  # type: ignore[override]
        return self.encode(observations[self.key])

    def update_statistics(self, observations: dict[str, th.Tensor]) -> None:
        """Fold a batch of observations into the normalisers (nothing without them)."""
        maps, vector = self._split(self.flatten(observations[self.key]))
        if self.map_normalizer is not None:
            self.map_normalizer.update(maps)
        if self.vector_normalizer is not None:
            self.vector_normalizer.update(vector)


FEATURES_EXTRACTORS: dict[str, type[BaseFeaturesExtractor]] = {
    "flatten": KeyFlattenExtractor,
    "map": MapEncoderExtractor,
}
"""The actor's features extractors by name (``MPRSPPO(features_extractor=...)``, the CLI, ``RunSpec``)."""


def features_extractor_class(name: str) -> type[BaseFeaturesExtractor]:
    """The extractor called ``name``; ``ValueError`` naming the allowed names otherwise."""
    if not isinstance(name, str) or name not in FEATURES_EXTRACTORS:
        raise ValueError(f"features_extractor must be one of {sorted(FEATURES_EXTRACTORS)}, got {name!r}")
    return FEATURES_EXTRACTORS[name]


def numpy_batch(observations: dict[str, np.ndarray], device: th.device) -> dict[str, th.Tensor]:
    """A dict of arrays ``(..., *shape)`` as float tensors on ``device`` (leading axes kept)."""
    return {k: th.as_tensor(np.asarray(v), device=device).float() for k, v in observations.items()}
