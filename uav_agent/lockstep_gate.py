"""Lockstep: the messages between the agents are part of the simulated step. A
follower in flight waits, a bounded wall time, for the leader's prediction of the
period before the one it is about to command (as it has it in real time, and so the
two step side by side); after a miss it waits again only once the leader is
heard from anew (a dead or slow leader must not slow every step)."""
from __future__ import annotations

import threading
import time

WAIT_S = 0.25          # wall time a follower waits for the leader's prediction


class LockstepGate:
    def __init__(self, wait_s: float = WAIT_S) -> None:
        self.wait_s = wait_s
        self._arrived = threading.Event()
        self._latest_t_s: float | None = None
        self._missed_at: float | None = None
        self.waited = 0                # steps that waited
        self.missed = 0                # of them, steps whose prediction did not come in time

    def note_prediction(self, t0_s: float) -> None:
        """The leader's prediction made at ``t0_s`` arrived (any thread)."""
        self._latest_t_s = t0_s
        self._arrived.set()

    def wait_for(self, t_s: float) -> bool:
        """Wait until a prediction of ``t_s`` or later is in; False after a timeout or
        while the leader is still unheard since the last miss."""
        latest = self._latest_t_s
        if latest is None or (self._missed_at is not None and latest <= self._missed_at):
            return False
        self.waited += 1
        deadline = time.monotonic() + self.wait_s
        arrived = lambda: self._latest_t_s >= t_s - 1e-6
        while not arrived():
            self._arrived.clear()
            if arrived():                              # between the test and the clear
                break
            if not self._arrived.wait(max(0.0, deadline - time.monotonic())):
                self.missed += 1
                self._missed_at = self._latest_t_s
                return False
        self._missed_at = None
        return True
