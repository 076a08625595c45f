"""Where chunks of rollouts run: in this process (``LocalExecutor``, the default) or on a Ray cluster
(``RayExecutor``, Ray 2.x, the optional extra ``[ray]``).

An executor maps a module-level function over work items and yields ``(tag, result)`` pairs, in any order;
``evaluate`` gives it chunk tasks (``evaluate.ChunkTask``: gains, terrains and draws of one chunk, already
padded) and ``evaluate.run_chunk``, and puts each result in its place by its tag. Every chunk is computed
from the same inputs by the same compiled program wherever it runs, so a sweep's results do not depend on
the executor (tested byte for byte). The driver alone writes chunks (``chunk_store``), reports progress and
writes outputs.

An executor is an object passed down explicitly: the command line makes one for the run (``make``) and hands
it to the sweep, tune, compare or robustness entry point, which passes it to every evaluation it makes; where
none is passed, the chunks run in this process (``or_local``). The command line closes it when the run ends.
``import tecvp_jax.tuning.executor`` does not import Ray; only ``make("ray", ...)`` does, after checking that it
is installed (one line saying how to install it).

On Ray, long-lived worker actors (``ChunkWorker``, ``cpus_per_worker`` CPUs each, as many as the cluster's
CPUs allow) each build a scenario's program once (``evaluate.program``, from the program and compilation
caches where they are warm) and then evaluate the chunks sent to them; the driver keeps at most
``IN_FLIGHT_PER_WORKER`` chunks queued on each worker, so a worker does not wait for the driver, and it
builds a chunk's inputs only when a worker has room for it.

Faults: a chunk whose worker dies (its process killed, its node lost) is sent again, to another worker,
up to ``max_chunk_retries`` times; the dead worker is replaced by a new actor, which takes work once it has
started. A chunk that raises (a bug, not a fault) stops the run with that error. Before a worker gets work
it reports the digest of its tecvp-jax source and its library versions; a worker that runs other code than
the driver is refused (its results could differ).
"""

from __future__ import annotations

import collections
import importlib.util
import os
import socket
from typing import Callable, Iterable, Iterator

from tecvp_jax import _xla
from tecvp_jax._errors import TecvpError
from tecvp_jax.store import fingerprint

EXECUTORS = ("local", "ray")
RAY_INSTALL_HINT = "pip install 'tecvp-jax[ray]' (or: pip install -c constraints.txt -e '.[ray]' in a checkout)"


class ExecutorError(TecvpError, RuntimeError):
    """An executor that cannot run (Ray missing, no cluster at the address, a worker of other code)."""


class LocalExecutor:
    """Every item in this process, in order."""

    kind = "local"

    def map(self, fn: Callable, items: Iterable) -> Iterator:
        """Yield ``(tag, fn(item))`` for every ``(tag, item)`` of ``items``, in order, in this process.

        Args:
          fn: the function of one item.
          items: ``(tag, item)`` pairs.

        Yields:
          ``(tag, fn(item))``; an exception of ``fn`` propagates as it is.
        """
        for tag, item in items:
            yield tag, fn(item)

    def on_every_worker(self, fn: Callable, *args) -> list:
        """``[fn(*args)]``: this process is the only worker."""
        return [fn(*args)]

    def record(self) -> dict | None:
        """What provenance records of this executor: nothing (a run without an ``executor`` block ran
        locally)."""
        return None

    def close(self) -> None:
        """Do nothing: a local executor holds nothing to release."""
        pass


def or_local(executor):
    """The executor to run on: ``executor``, or a new ``LocalExecutor`` where it is None.

    Args:
      executor: a ``LocalExecutor``, a ``RayExecutor`` or None.

    Returns:
      ``executor``, or a ``LocalExecutor`` (this process) for None.
    """
    return LocalExecutor() if executor is None else executor


def record(executor) -> dict | None:
    """What provenance records of where the chunks ran (``provenance.record``'s ``executor``).

    Args:
      executor: a ``LocalExecutor``, a ``RayExecutor`` or None (this process).

    Returns:
      ``executor.record()``; None for a local run.
    """
    return or_local(executor).record()


def ray_available() -> bool:
    """Whether Ray is installed (looked up without importing it)."""
    return importlib.util.find_spec("ray") is not None


def check_available(kind: str) -> None:
    """Check that executor ``kind`` can run here; nothing is imported.

    Args:
      kind: one of ``EXECUTORS``.

    Raises:
      ExecutorError: ``kind`` is not one of ``EXECUTORS``, or it is ``ray`` and Ray is not installed (one line,
        with ``RAY_INSTALL_HINT``).
    """
    if kind not in EXECUTORS:
        raise ExecutorError(f"executor: must be one of {', '.join(EXECUTORS)}, got {kind!r}")
    if kind == "ray" and not ray_available():
        raise ExecutorError(f"--executor ray needs Ray, which is not installed: {RAY_INSTALL_HINT}")


def make(kind: str, address: str | None = None, cpus_per_worker: int = 1, max_chunk_retries: int = 3,
         address_field: str = "--ray-address"):
    """The executor ``kind`` names: ``local``, or ``ray`` connected to ``address``.

    Args:
      kind: one of ``EXECUTORS``.
      address: ``ray`` only: ``HOST:PORT`` of a running cluster's head, ``"auto"``, or ``None`` (start a local
        Ray instance for the run).
      cpus_per_worker: ``ray`` only: CPUs of each worker actor (>= 1).
      max_chunk_retries: ``ray`` only: how often a chunk whose worker died is sent again.
      address_field: the option or config field that gave ``address``, named in error messages.

    Returns:
      A ``LocalExecutor`` or a started ``RayExecutor``.

    Raises:
      ExecutorError: ``kind`` is unknown or Ray is missing (``check_available``), or Ray cannot start or reach
        the cluster (``RayExecutor``).
    """
    check_available(kind)
    if kind == "local":
        return LocalExecutor()
    return RayExecutor(address, cpus_per_worker=cpus_per_worker, max_chunk_retries=max_chunk_retries,
                       address_field=address_field)


# ---------------------------------------------------------------- Ray

IN_FLIGHT_PER_WORKER = 2


def _faults():
    """The errors that mean "the worker (or its node) died", after which the chunk is sent again."""
    import ray.exceptions as e  # lazy: optional dependency ray (extra [ray])

    return (e.RayActorError, e.WorkerCrashedError, e.ObjectLostError, e.NodeDiedError)


class ChunkWorker:
    """One Ray worker process (an actor, ``_actor_class``): evaluates the chunks sent to it with ``threads``
    C MuJoCo threads.

    Args:
      threads: the C MuJoCo threads of this process (``TECVP_THREADS``; the actor's CPUs).
    """

    def __init__(self, threads: int):
        _xla.configure()  # the driver's XLA flags (compared through identity's versions) and cache
        os.environ["TECVP_THREADS"] = str(threads)  # read by backend_mujoco.thread_count, before its pool exists
        os.environ["TECVP_OVERLAP"] = "0"  # the actor's CPUs are its share: none is left to overlap the JAX step

    def identity(self) -> dict:
        """What the driver checks before this worker gets work.

        Returns:
          ``pid``, ``node_ip``, ``hostname``, ``source_digest`` (of its tecvp-jax source) and ``versions`` (its
          library versions, ``fingerprint.versions``).
        """
        import ray  # lazy: optional dependency ray (extra [ray])

        return {"pid": os.getpid(), "node_ip": ray.util.get_node_ip_address(), "hostname": socket.gethostname(),
                "source_digest": fingerprint.source_digest(), "versions": fingerprint.versions()}

    def run(self, fn, *args):
        """``fn(*args)`` in this worker process (``fn`` a module-level function)."""
        return fn(*args)


_ACTOR = {}


def _actor_class():
    """``ChunkWorker`` as a Ray actor class (made once, when Ray is first used)."""
    import ray  # lazy: optional dependency ray (extra [ray])

    if "class" not in _ACTOR:
        _ACTOR["class"] = ray.remote(max_restarts=0, max_task_retries=0)(ChunkWorker)
    return _ACTOR["class"]


def _check_reachable(address: str, field: str = "--ray-address", timeout_s: float = 5.0) -> None:
    """One line instead of Ray's long wait when nothing listens at ``address`` (HOST:PORT).

    ``timeout_s`` guards only an address that never answers: a listening head's kernel accepts the connection
    however busy the head's machine is."""
    host, port = address.rsplit(":", 1)
    try:
        with socket.create_connection((host, int(port)), timeout=timeout_s):
            pass
    except OSError as error:
        raise ExecutorError(f"{field} {address}: no Ray head answers there ({error.strerror or error}); "
                            "start one with: ray start --head --port " + port) from None


class _Worker:
    def __init__(self, cpus: int):
        self.handle = _actor_class().options(num_cpus=cpus).remote(cpus)
        self.ready_ref = self.handle.identity.remote()
        self.identity: dict | None = None
        self.load = 0


class RayExecutor:
    """Chunks as tasks of worker actors on the cluster at ``address``.

    Connecting starts ``CPUs // cpus_per_worker`` workers (the cluster's CPUs); each takes work once it has
    reported its identity.

    Args:
      address: ``HOST:PORT`` of the cluster's head, ``"auto"``, or ``None`` (a local Ray instance started for
        this run and stopped at ``close``).
      cpus_per_worker: CPUs (and C MuJoCo threads) of each worker actor, >= 1.
      max_chunk_retries: how often a chunk whose worker died is sent again before the run stops.
      address_field: the option or config field that gave ``address``, named in error messages.

    Attributes:
      retried_chunks: chunks sent again after their worker died.
      replaced_workers: workers that died and were replaced.

    Raises:
      ExecutorError: nothing answers at ``address`` (``HOST:PORT``), Ray could not start or connect, or the
        cluster has fewer CPUs than ``cpus_per_worker``.
    """

    kind = "ray"

    def __init__(self, address: str | None, cpus_per_worker: int = 1, max_chunk_retries: int = 3,
                 address_field: str = "--ray-address"):
        if address not in (None, "auto"):
            _check_reachable(address, address_field)
        # Ray's C++ warnings (its outward-address lookup, ...) would land on the user's terminal; errors still do
        os.environ.setdefault("RAY_BACKEND_LOG_LEVEL", "error")
        import ray  # lazy: optional dependency ray (extra [ray])

        self.address, self.cpus_per_worker, self.max_chunk_retries = address, cpus_per_worker, max_chunk_retries
        self.retried_chunks = 0
        self.replaced_workers = 0
        self._workers: list[_Worker] = []
        self._starting: dict = {}  # identity ref -> _Worker not yet ready
        kwargs = dict(include_dashboard=False, configure_logging=False, log_to_driver=False)
        try:
            if address is None:
                ray.init(_node_ip_address="127.0.0.1", **kwargs)
            else:  # a head on loopback: this driver is on loopback too (no lookup of an outward address)
                local = address.split(":")[0] in ("127.0.0.1", "localhost")
                ray.init(address=address, **({"_node_ip_address": "127.0.0.1"} if local else {}), **kwargs)
        except Exception as error:  # ConnectionError, auth errors, a malformed address: one line
            where = f"{address_field} {address}" if address else "a local Ray instance"
            line = str(error).strip().splitlines()[0] if str(error).strip() else type(error).__name__
            raise ExecutorError(f"{where}: Ray could not start or connect: {line}") from None
        cpus = int(ray.cluster_resources().get("CPU", 0))
        count = cpus // cpus_per_worker
        if count < 1:
            self.close()
            raise ExecutorError(f"ray.cpus_per_worker: {cpus_per_worker} CPUs per worker, but the cluster has {cpus}")
        for _ in range(count):
            self._start_worker()

    # ---------------------------------------------------------------- workers

    def _start_worker(self) -> None:
        worker = _Worker(self.cpus_per_worker)
        self._starting[worker.ready_ref] = worker

    def _admit(self, ref) -> None:
        import ray  # lazy: optional dependency ray (extra [ray])

        worker = self._starting.pop(ref)
        try:
            worker.identity = ray.get(ref)
        except _faults():
            self.replaced_workers += 1
            self._start_worker()
            return
        differences = fingerprint.version_differences(worker.identity["versions"])
        if differences:
            raise ExecutorError(
                f"the worker on {worker.identity['node_ip']} runs other versions than this driver "
                f"({'; '.join(differences)}): its results would differ; install the same versions on every node "
                "(pip install -c constraints.txt)")
        mine = fingerprint.source_digest()
        if worker.identity["source_digest"] != mine:
            raise ExecutorError(
                f"the worker on {worker.identity['node_ip']} runs other tecvp-jax code than this driver (source "
                f"{worker.identity['source_digest'][:12]} there, {mine[:12]} here): install the same tecvp-jax on "
                "every node")
        self._workers.append(worker)

    def _replace(self, worker: _Worker) -> None:
        import ray  # lazy: optional dependency ray (extra [ray])

        if worker in self._workers:
            self._workers.remove(worker)
            self.replaced_workers += 1
            try:
                ray.kill(worker.handle, no_restart=True)
            except Exception:  # already gone
                pass
            self._start_worker()

    def _free_worker(self, avoid=None):
        ready = [w for w in self._workers if w.load < IN_FLIGHT_PER_WORKER]
        if not ready:
            return None
        others = [w for w in ready if w is not avoid]
        return min(others or ready, key=lambda w: w.load)

    @property
    def worker_count(self) -> int:
        """Workers started or starting (a replaced worker counts once)."""
        return len(self._workers) + len(self._starting)

    # ---------------------------------------------------------------- work

    def map(self, fn, items):
        """Yield ``(tag, fn(item))`` for every ``(tag, item)`` of ``items``, as they finish.

        Items are taken from ``items`` only when a worker has room (``IN_FLIGHT_PER_WORKER`` each); a chunk
        whose worker died goes again, to another worker where there is one.

        Args:
          fn: a module-level function of one item.
          items: ``(tag, item)`` pairs.

        Yields:
          ``(tag, fn(item))``, in any order.

        Raises:
          ExecutorError: a chunk lost its worker more than ``max_chunk_retries`` times, no worker is left, or a
            new worker runs other library versions or other tecvp-jax source than the driver. An exception
            that ``fn`` raised is raised as it was.
        """
        import ray  # lazy: optional dependency ray (extra [ray])

        items = iter(items)
        exhausted = False
        retry = collections.deque()  # (tag, item, attempts, the worker it failed on)
        pending = {}  # result ref -> (tag, item, attempts, worker)
        while True:
            while True:  # fill every worker's queue
                avoid = retry[0][3] if retry else None
                worker = self._free_worker(avoid)
                if worker is None:
                    break
                if retry:
                    tag, item, attempts, _ = retry.popleft()
                elif not exhausted:
                    try:
                        tag, item = next(items)
                    except StopIteration:
                        exhausted = True
                        break
                    attempts = 0
                else:
                    break
                pending[worker.handle.run.remote(fn, item)] = (tag, item, attempts, worker)
                worker.load += 1
            if not pending and not retry and exhausted:
                return
            waiting = list(pending) + list(self._starting)
            if not waiting:
                raise ExecutorError("the Ray cluster has no worker left to run the remaining chunks")
            (ref,), _ = ray.wait(waiting, num_returns=1)
            if ref in self._starting:
                self._admit(ref)
                continue
            tag, item, attempts, worker = pending.pop(ref)
            worker.load -= 1
            try:
                result = ray.get(ref)
            except _faults() as error:
                self.retried_chunks += 1
                if attempts >= self.max_chunk_retries:
                    line = str(error).strip().splitlines()[0] if str(error).strip() else type(error).__name__
                    raise ExecutorError(f"chunk {tag} lost its worker {attempts + 1} times "
                                        f"(ray.max_chunk_retries {self.max_chunk_retries}): {line}") from None
                retry.append((tag, item, attempts + 1, worker))
                self._replace(worker)
                continue
            except ray.exceptions.RayTaskError as error:  # the chunk itself raised: that error, as it was
                raise error.as_instanceof_cause() from None
            yield tag, result

    def on_every_worker(self, fn: Callable, *args) -> list:
        """``fn(*args)`` on every started worker (module-level ``fn``), e.g. the compilations each made."""
        import ray  # lazy: optional dependency ray (extra [ray])

        out = []
        for ref in [w.handle.run.remote(fn, *args) for w in self._workers]:
            try:
                out.append(ray.get(ref))
            except _faults():  # a worker that died since: it has nothing to report
                pass
        return out

    def record(self) -> dict:
        """The executor and the cluster's nodes, for provenance."""
        import ray  # lazy: optional dependency ray (extra [ray])

        nodes = [{"node_ip": n.get("NodeManagerAddress"), "alive": bool(n.get("Alive")),
                  "cpus": n.get("Resources", {}).get("CPU", 0)} for n in ray.nodes()] if ray.is_initialized() else []
        return {"type": "ray", "address": self.address or "local instance", "ray": ray.__version__,
                "cpus_per_worker": self.cpus_per_worker, "nodes": nodes,
                "workers": [{"node_ip": w.identity["node_ip"], "pid": w.identity["pid"]}
                            for w in self._workers if w.identity],
                "retried_chunks": self.retried_chunks, "replaced_workers": self.replaced_workers}

    def close(self) -> None:
        """Kill every worker actor and shut Ray down in this process (a local instance stops)."""
        import ray  # lazy: optional dependency ray (extra [ray])

        for worker in self._workers + list(self._starting.values()):
            try:
                ray.kill(worker.handle, no_restart=True)
            except Exception:
                pass
        self._workers, self._starting = [], {}
        if ray.is_initialized():
            ray.shutdown()
