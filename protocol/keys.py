"""Zenoh key expressions, built in one place."""
from __future__ import annotations

import re

from .errors import ConfigError

_NAME = re.compile(r"^[A-Za-z0-9_\-]+$")


def _check(name: str) -> str:
    if not _NAME.match(name):
        raise ConfigError(f"fleet name {name!r}: use letters, digits, '-' and '_' only")
    return name


class Keys:
    """Key expressions of one fleet: ``mc/<fleet>/...``."""

    def __init__(self, fleet: str) -> None:
        self.fleet = _check(fleet)
        self.root = f"mc/{fleet}"

    def state(self, uav: int | str) -> str:
        return f"{self.root}/uav/{uav}/state"

    def prediction(self, uav: int | str) -> str:
        return f"{self.root}/uav/{uav}/prediction"

    def status(self, uav: int | str) -> str:
        return f"{self.root}/uav/{uav}/status"

    def features(self, uav: int | str) -> str:
        return f"{self.root}/uav/{uav}/features"

    def relative_fix(self, uav: int | str) -> str:
        """Follower ``uav``'s relative-localization fixes (its vision process to its agent)."""
        return f"{self.root}/uav/{uav}/relative_fix"

    def plan(self, uav: int | str) -> str:
        """Queryable of agent ``uav``: a get with a MissionPlan payload uploads it."""
        return f"{self.root}/uav/{uav}/plan"

    def command(self, uav: int | str) -> str:
        """Queryable of agent ``uav``: a get with a MissionCommand payload."""
        return f"{self.root}/uav/{uav}/command"

    def history(self, uav: int | str) -> str:
        """Queryable of agent ``uav``: its MissionEvents of the current mission, one reply
        each (a ground station that was down catches up with them)."""
        return f"{self.root}/uav/{uav}/history"

    @property
    def capture(self) -> str:
        return f"{self.root}/mission/capture"

    @property
    def events(self) -> str:
        return f"{self.root}/mission/events"

    def camera(self, uav: int | str) -> str:
        return f"{self.root}/sim/uav/{uav}/camera/down"

    def battery_swap(self, uav: int | str) -> str:
        """Queryable of the simulator: a get swaps vehicle ``uav``'s battery (the operator's hands)."""
        return f"{self.root}/sim/uav/{uav}/battery/swap"

    def uwb(self, uav: int | str) -> str:
        return f"{self.root}/sim/uav/{uav}/uwb"

    def alive(self, kind: str, ident: int | str) -> str:
        return f"{self.root}/alive/{kind}/{ident}"

    @staticmethod
    def alive_id(key: str) -> tuple[str, str]:
        """(kind, id) of a liveliness key."""
        parts = str(key).split("/")
        return parts[-2], parts[-1]
