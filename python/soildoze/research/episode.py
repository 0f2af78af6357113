"""What a dataset source hands the writer: an episode's columns and metadata.

:class:`EpisodeSource` is the contract between the sources
(:mod:`soildoze.research.rig_source`, :mod:`soildoze.research.machine_source`) and the
writer (:mod:`soildoze.research.dataset`); :class:`DatasetError` is the error all of them
raise.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np
from numpy.typing import NDArray

from soildoze import _core


class DatasetError(_core.SoilDozeError):
    """The dataset cannot be written or resumed (the message names the folder or file)."""


@dataclass
class Episode:
    """One collected episode: per-step columns and per-episode metadata."""

    columns: dict[str, NDArray[Any]]
    meta: dict[str, Any] = field(default_factory=dict)


class EpisodeSource(Protocol):
    """A scene that produces episodes (the blade rig or a grading machine)."""

    def info(self) -> dict[str, Any]:
        """Constants of the scene that every episode shares (written to the manifest)."""
        ...

    def episode(self, index: int, rng: np.random.Generator) -> Episode:
        """Collects episode ``index`` from its own generator."""
        ...
