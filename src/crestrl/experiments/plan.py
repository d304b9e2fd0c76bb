"""What ``crestrl reproduce`` can make: its targets and the training stages they need.

Plain data, kept apart from :mod:`crestrl.experiments.reproduce` so that the command line can
list the targets and stages without importing the learners.
"""

from __future__ import annotations

from dataclasses import dataclass

__all__ = ["NEEDS", "STAGES", "TARGETS", "Stage"]

TARGETS = ("fig4", "figS1", "fig5", "fig6", "videos")


@dataclass(frozen=True)
class Stage:
    """One training run: a bundled scenario, overrides, and the stage it starts from."""

    scenario: str
    sets: tuple[str, ...] = ()
    init: str | None = None


STAGES: dict[str, Stage] = {
    "single_leader": Stage("single_leader"),
    "leaders_cil": Stage("leaders_cil", init="single_leader"),
    "leaders_coa": Stage("leaders_coa", init="single_leader"),
    "single_leader_row": Stage("single_leader_row"),
    "leaders_followers_leaders": Stage(
        "leaders_followers", ('train.learn=["leader"]',), init="single_leader_row"
    ),
    "leaders_followers": Stage(
        "leaders_followers", ('train.learn=["follower"]',), init="leaders_followers_leaders"
    ),
    "leaders_followers_leader_c3a": Stage(
        "leaders_followers_leader_c3a",
        ('train.learn=["follower"]',),
        init="leaders_followers_leaders",
    ),
}

NEEDS: dict[str, tuple[str, ...]] = {
    "fig4": ("single_leader",),
    "figS1": ("single_leader",),
    "fig5": ("leaders_cil", "leaders_coa"),
    "fig6": ("leaders_followers", "leaders_followers_leader_c3a"),
    "videos": ("leaders_cil", "leaders_coa", "leaders_followers"),
}
