"""The sections of ``crestrl bench``, in the order they run: one :class:`Section` per module."""

from __future__ import annotations

from crestrl.bench import collective, diffusion, envs, numerics, scaling, train, video
from crestrl.bench.settings import Section

__all__ = ["REGISTRY", "SECTIONS"]

#: Every section by name, in the order they run; each module's ``SECTION``.
REGISTRY: dict[str, Section] = {
    m.SECTION.name: m.SECTION
    for m in (diffusion, envs, train, scaling, video, collective, numerics)
}

#: The parts of ``crestrl bench``, in the order they run (``--only SECTION``).
SECTIONS = tuple(REGISTRY)
