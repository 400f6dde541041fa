"""The agent's side of the zenoh bus: what it publishes, what it listens to and what
it answers, by role. Handlers run on the bus thread: they only store or queue.

A follower listens to its leader's prediction and the capture orders; every agent
listens to every UAV's state (its team's for the formation, the others' for the
separation between teams) and watches its team mates' liveliness."""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Callable, Protocol

from protocol.keys import Keys
from protocol.messages import (AgentStatus, CaptureOrder, MissionEvent, PredictedTrajectory, Role, UavState)


class AgentHandlers(Protocol):
    def on_prediction(self, msg: PredictedTrajectory) -> None: ...
    def on_state(self, msg: UavState) -> None: ...
    def on_peer_alive(self, key: str, alive: bool) -> None: ...
    def on_capture_order(self, msg: CaptureOrder) -> None: ...
    def on_plan(self, payload: bytes) -> bytes: ...
    def on_command(self, payload: bytes) -> bytes: ...
    def history_replies(self, payload: bytes) -> list[bytes]: ...


@dataclass(frozen=True)
class Publishers:
    state: Any
    status: Any
    events: Any
    prediction: Any = None          # leader
    capture: Any = None             # leader


def wire(bus, keys: Keys, uav_id: int, role: Role, peer_ids: tuple[int, ...], handlers: AgentHandlers) -> Publishers:
    """Declare everything an agent of ``role`` publishes and subscribes to; ``peer_ids``:
    a leader's followers, or a follower's leader."""
    leader = role == Role.LEADER
    pubs = Publishers(
        state=bus.publisher(keys.state(uav_id), UavState),
        status=bus.publisher(keys.status(uav_id), AgentStatus),
        events=bus.publisher(keys.events, MissionEvent),
        prediction=bus.publisher(keys.prediction(uav_id), PredictedTrajectory) if leader else None,
        capture=bus.publisher(keys.capture, CaptureOrder) if leader else None)
    if not leader:
        bus.subscribe(keys.prediction(peer_ids[0]), PredictedTrajectory,
                      _only_from(peer_ids[0], handlers.on_prediction), inline=True)
        bus.subscribe(keys.capture, CaptureOrder, handlers.on_capture_order, inline=True)
    bus.subscribe(keys.state("*"), UavState, _not_from(uav_id, handlers.on_state), inline=True)
    for peer in peer_ids:
        bus.watch_liveliness(keys.alive("agent", peer), handlers.on_peer_alive)
    bus.queryable(keys.plan(uav_id), handlers.on_plan)
    bus.queryable(keys.command(uav_id), handlers.on_command)
    bus.queryable(keys.history(uav_id), handlers.history_replies, inline=True)
    return pubs


def _only_from(uav_id: int, handler: Callable) -> Callable:
    """Drop a message on the peer's key that speaks for another UAV."""
    return lambda msg: handler(msg) if msg.uav_id == uav_id else None


def _not_from(uav_id: int, handler: Callable) -> Callable:
    return lambda msg: handler(msg) if msg.uav_id != uav_id else None
