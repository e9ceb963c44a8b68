"""Mixed splits: the union of the frozen splits of several terrain generators.

``TerrainMixture((TerrainGenerator(), TerrainGenerator(difficulty="extreme")))`` behaves as one
generator whose ``train`` split is the default tier's 10,000 train terrains followed by the
extreme tier's 10,000 (likewise ``test``): index ``i`` of a split is terrain ``i`` of the first
generator, index ``size_0 + j`` terrain ``j`` of the second, and so on, each bit for bit the
component's own (its name keeps the component's prefix: ``extreme-train-0007``). A random-terrain
env draws an index uniformly, so each tier is drawn in proportion to its split's size (one half
each for two full tiers). ``terrain_generator="default+extreme"`` (a string, e.g. from a YAML
file's ``env_kwargs``) names this mixture: difficulty names joined by ``+``, ``default`` for the
original generator (:func:`generator_of`).

This module does not define any terrain (each one is its component generator's), so the optimum's
problem fingerprint (:func:`optimal.cases.problem_fingerprint`) does not hash it.
"""

from __future__ import annotations

import dataclasses

from tfenv.generator import DIFFICULTIES, TerrainGenerator

__all__ = ["TerrainMixture", "generator_of", "DEFAULT_NAME"]

#: The name of the original generator (difficulty None) in a mixture's name.
DEFAULT_NAME = "default"


@dataclasses.dataclass(frozen=True)
class TerrainMixture:
    """The concatenated splits of ``generators`` (at least two, all different).

    Has what the environments ask of a generator: :meth:`sample` and :meth:`split_size`; it is
    hashable, so :class:`tfenv.terrain_bank.TerrainBank` keeps one bank per mixture and split.
    """

    generators: tuple

    def __post_init__(self):
        generators = tuple(self.generators) if isinstance(self.generators, (list, tuple)) else None
        if generators is None or len(generators) < 2:
            raise ValueError(f"TerrainMixture needs a tuple of at least two TerrainGenerators, "
                             f"got {self.generators!r}")
        for g in generators:
            if not hasattr(g, "sample") or not hasattr(g, "split_size") or isinstance(g, TerrainMixture):
                raise ValueError(f"TerrainMixture.generators must be TerrainGenerators, got {g!r}")
        if len(set(generators)) != len(generators):
            raise ValueError(f"TerrainMixture.generators must differ from each other, got {generators!r}")
        clearances = {float(g.clearance_ft) for g in generators}
        if len(clearances) != 1:
            raise ValueError(f"the generators of a TerrainMixture must share one clearance_ft (F - G), "
                             f"got {sorted(clearances)} ft")
        object.__setattr__(self, "generators", generators)

    @property
    def name(self) -> str:
        """The mixture's name, e.g. ``default+extreme`` (:func:`generator_of` reads it back)."""
        return "+".join(getattr(g, "difficulty", None) or DEFAULT_NAME for g in self.generators)

    @property
    def clearance_ft(self) -> float:
        """F - G of every terrain [ft]: the generators' common clearance."""
        return float(self.generators[0].clearance_ft)

    def split_size(self, split: str) -> int:
        """Terrains in ``split``: the sum over the generators."""
        return sum(g.split_size(split) for g in self.generators)

    def locate(self, split: str, index: int) -> tuple[TerrainGenerator, int]:
        """The generator and its own index of terrain ``index`` of ``split``.

        Raises
        ------
        ValueError
            An unknown split, or ``index`` outside ``[0, split_size(split))``.
        """
        size = self.split_size(split)
        i = int(index)
        if not 0 <= i < size:
            raise ValueError(f"terrain index must be in [0, {size}) for split {split!r} of the "
                             f"mixture {self.name}, got {index}")
        for g in self.generators:
            n = g.split_size(split)
            if i < n:
                return g, i
            i -= n
        raise AssertionError("unreachable")  # pragma: no cover

    def sample(self, split: str = "train", index: int = 0):
        """Terrain ``index`` of the mixture's ``split``: its generator's own terrain."""
        generator, i = self.locate(split, index)
        return generator.sample(split, i)


def generator_of(value):
    """A terrain generator from ``value``: a generator or mixture (returned as is), a difficulty
    name (``"extreme"``) or difficulty names joined by ``+`` (``"default+extreme"``; ``default``
    is the original generator).

    Raises
    ------
    ValueError
        An unknown or repeated name, naming the known ones.
    """
    if not isinstance(value, str):
        return value
    names = [part.strip() for part in value.split("+")]
    known = [DEFAULT_NAME, *sorted(DIFFICULTIES)]
    for name in names:
        if name not in known:
            raise ValueError(f"unknown terrain generator {value!r}: give a difficulty name or names "
                             f"joined by '+', each one of {known}")
    if len(set(names)) != len(names):
        raise ValueError(f"terrain generator {value!r} names a difficulty twice")
    generators = tuple(TerrainGenerator(difficulty=None if n == DEFAULT_NAME else n) for n in names)
    return generators[0] if len(generators) == 1 else TerrainMixture(generators)
