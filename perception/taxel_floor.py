"""The per-taxel noise floor and hot-taxel mask learnt from idle frames: the frozen values stored
in ``SensationParams.taxel_floor`` (``TaxelFloor``, one ``PartFloor`` per part). Learnt by
``perception.frame_filters.fit_taxel_floor``, applied by ``perception.frame_filters.FramePrefilter``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .errors import ConfigError


@dataclass(frozen=True)
class PartFloor:
    """The learnt floor of one part (``TaxelFloor.parts``).

    Attributes:
        part: skin part name.
        floor: ``(n,)`` raw units per value of the port (0 for thermal pads and absent slots).
        hot: ``(n,)`` True for a masked (hot or stuck) taxel.
        idle_frames: how many idle frames it was learnt from.
        hot_level: raw level a hot taxel's floored idle values exceed (``deadband + onset_raw``
            of the settings it was learnt with), None without a hot mask.
    """

    part: str
    floor: tuple[float, ...]
    hot: tuple[bool, ...]
    idle_frames: int
    hot_level: float | None = None


@dataclass(frozen=True)
class TaxelFloor:
    """Per-taxel noise floor and hot-taxel mask learnt from idle frames (``fit_taxel_floor``):
    a frozen, hashable value stored in ``SensationParams.taxel_floor`` and its settings file.

    Attributes:
        parts: one ``PartFloor`` per part, in the order they were given.
        quantile: the ``floor_quantile`` it was learnt with (None: floors are 0).
        hot_fraction: the ``hot_fraction`` it was learnt with (None: no taxel masked).
    """

    parts: tuple[PartFloor, ...]
    quantile: float | None
    hot_fraction: float | None

    def get(self, part: str) -> PartFloor | None:
        return next((p for p in self.parts if p.part == part), None)

    def effective_floor(self, part: str, size: int) -> np.ndarray:
        """``(size,)`` float64: the floor of ``part``, ``+inf`` at masked taxels (so that
        ``max(0, v - floor)`` is 0 there). Raises ``ConfigError`` for a part it was not learnt on."""
        pf = self.get(part)
        if pf is None:
            raise ConfigError(
                f"the taxel floor was learnt on {', '.join(p.part for p in self.parts)}, not on {part}: "
                "learn it on this array's idle frames (train --from with --floor-quantile/--hot-fraction)"
            )
        if len(pf.floor) != size:
            raise ConfigError(f"the taxel floor of {part} has {len(pf.floor)} values, the port {size}")
        return np.where(np.asarray(pf.hot, bool), np.inf, np.asarray(pf.floor, np.float64))

    def describe(self) -> str:
        return "; ".join(
            f"{p.part}: {sum(p.hot)} hot, median floor {np.median(p.floor):g} raw, from {p.idle_frames} idle frames"
            for p in self.parts
        )

    def to_dict(self) -> dict:
        """JSON-able: per part its floor (raw units, one per port value) and hot taxels (indices)."""
        return {
            "quantile": self.quantile,
            "hot_fraction": self.hot_fraction,
            "parts": [
                {
                    "part": p.part,
                    "idle_frames": p.idle_frames,
                    "hot_level": p.hot_level,
                    "floor": list(p.floor),
                    "hot": [i for i, h in enumerate(p.hot) if h],
                }
                for p in self.parts
            ],
        }

    @classmethod
    def from_dict(cls, d, source: str = "sensation settings") -> "TaxelFloor":
        """Read ``to_dict`` output; ``ConfigError`` (one line) for one that does not hold together."""
        try:
            entries = []
            for e in d["parts"]:
                floor = tuple(float(x) for x in e["floor"])
                if not all(math.isfinite(x) and x >= 0 for x in floor):
                    raise ValueError("floors must be finite and >= 0")
                hot = [False] * len(floor)
                for i in e["hot"]:
                    if isinstance(i, bool) or int(i) != i or not 0 <= int(i) < len(floor):
                        raise ValueError(f"hot taxel {i!r} is not a taxel index")
                    hot[int(i)] = True
                level = e.get("hot_level")
                entries.append(
                    PartFloor(
                        part=str(e["part"]),
                        floor=floor,
                        hot=tuple(hot),
                        idle_frames=int(e["idle_frames"]),
                        hot_level=None if level is None else float(level),
                    )
                )
            q, h = d["quantile"], d["hot_fraction"]
            return cls(
                parts=tuple(entries),
                quantile=None if q is None else float(q),
                hot_fraction=None if h is None else float(h),
            )
        except (KeyError, TypeError, ValueError) as exc:
            raise ConfigError(f"{source}: bad taxel_floor ({type(exc).__name__}: {exc})") from None
