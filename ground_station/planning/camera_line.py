"""The line of k cameras along a wall that a constellation is (docs/planning.md): where
its leader stands, how far its farthest follower is, and the wall points its depth
cost is taken at."""
from __future__ import annotations

SAMPLES = 21   # evenly spread wall points for J_depth


def leader_index(views: int) -> int:
    """The leader's place on the line of k cameras: the middle (the first of two middles)."""
    return (views - 1) // 2


def reach(views: int) -> int:
    """How many spacings the farthest follower is from the leader."""
    m = leader_index(views)
    return max(m, views - 1 - m)
