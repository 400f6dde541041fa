"""Where the assessment's constellations are worked on: here, one after another
(:class:`InProcess`), or as one task each on a Dask distributed cluster
(:class:`DaskCluster`): a local one on this machine's cores (the default for more than
a few constellations), or any cluster's scheduler (``mc-gs assess --scheduler
tcp://HOST:8786``, with ``dask worker tcp://HOST:8786`` on each machine). Each task
carries its constellation's image bytes, so that the workers need no shared disk;
the results come back in the constellations' order and are the same as in one process.
The scene model's buildings are tasks of the same engine, after them
(:func:`scene_model.build_model`).

Dask distributed rather than Ray: pure Python wheels of a few megabytes on top of the
NumPy stack already here, a scheduler that any machine with the package runs
(``dask scheduler``), and futures that carry exceptions back as they were raised, so
that a corrupt image is named by the same ``RunError`` wherever it was read.
"""
from __future__ import annotations

import logging
import os
import uuid
import warnings
from collections import deque
from typing import Callable, Iterable

from protocol.errors import RunError

LOCAL_FROM = 16                 # constellations: from this many, a local cluster by default ...
LOCAL_CORES_MIN = 3             # ... on a machine of this many cores (on two its start and transfers cost more)
IN_FLIGHT_PER_WORKER = 3        # tasks submitted ahead of the results, per worker (bounded memory)


class InProcess:
    """Every task here, in order."""

    def map(self, fn: Callable, shared: tuple, items: Iterable[tuple[int, object]], progress=None) -> list:
        """``fn(*shared, key, data)`` for each (key, data) of ``items``, in their order."""
        out = []
        for key, data in items:
            out.append(fn(*shared, key, data))
            if progress:
                progress(out[-1])
        return out

    def close(self) -> None:
        pass

    def __enter__(self):
        return self

    def __exit__(self, *exc) -> None:
        self.close()


class DaskCluster(InProcess):
    """A Dask distributed client: of a local cluster (``address`` None, ``workers``
    processes of one thread, on loopback) or of the scheduler at ``address``."""

    def __init__(self, address: str | None = None, workers: int | None = None, timeout_s: float = 10.0) -> None:
        from dask.distributed import Client, LocalCluster
        for name in ("distributed", "distributed.nanny", "distributed.scheduler", "distributed.worker"):
            logging.getLogger(name).setLevel(logging.ERROR)
        warnings.filterwarnings("ignore", message="Sending large graph", category=UserWarning)
        self.cluster = None
        try:
            if address is None:
                self.cluster = LocalCluster(n_workers=workers or os.cpu_count() or 1, threads_per_worker=1,
                                            processes=True, host="127.0.0.1", dashboard_address=None)
                self.client = Client(self.cluster, timeout=timeout_s)
            else:
                self.client = Client(address, timeout=timeout_s)
        except (OSError, TimeoutError) as exc:
            self.close()
            raise RunError(f"the scheduler {address or 'of the local cluster'} did not answer within "
                           f"{timeout_s:g} s ({exc})") from None
        self.workers = len(self.client.scheduler_info().get("workers", {})) or workers or 1

    def map(self, fn: Callable, shared: tuple, items: Iterable[tuple[int, object]], progress=None) -> list:
        # keys of their own, not of their content: a map after another of the same plan would
        # share its key, which the scheduler forgets when the first map's futures go
        sent = [self.client.scatter(x, broadcast=True, hash=False) for x in shared]
        pending: deque = deque()
        out = []
        for key, data in items:    # in the task graph: scattering each item first was slower (a round trip each)
            pending.append(self.client.submit(fn, *sent, key, data, key=f"{fn.__name__}-{key}-{uuid.uuid4().hex[:8]}",
                                              pure=False))
            while len(pending) >= IN_FLIGHT_PER_WORKER * self.workers:
                out.append(self._next(pending, progress))
        while pending:
            out.append(self._next(pending, progress))
        return out

    @staticmethod
    def _next(pending: deque, progress):
        result = pending.popleft().result()
        if progress:
            progress(result)
        return result

    def close(self) -> None:
        for part in ("client", "cluster"):
            thing = getattr(self, part, None)
            if thing is not None:
                thing.close()
                setattr(self, part, None)


def engine_for(scheduler: str, constellations: int, workers: int | None = None, timeout_s: float = 10.0):
    """``scheduler``: ``auto`` (a local cluster from LOCAL_FROM constellations on a machine
    of LOCAL_CORES_MIN cores, else here), ``local``, ``none`` (here) or a scheduler's address."""
    cores = workers or os.cpu_count() or 1
    if scheduler == "none" or (scheduler == "auto" and (constellations < LOCAL_FROM or cores < LOCAL_CORES_MIN)):
        return InProcess()
    return DaskCluster(None if scheduler in ("auto", "local") else scheduler, workers, timeout_s)
