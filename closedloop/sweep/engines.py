"""Where sweep runs execute. Every engine takes batches of (key, params) and yields batches of
(key, result) as they finish, in whatever order; the caller stores them. Results never depend on
the engine: a run is a pure function of its parameters.

- `serial`: in this process, one after another (tests, and the baseline of the benchmark);
- `pool`: a local process pool on all cores (the default; no extra dependency);
- `ray`: a Ray cluster (`address="auto"` or "host:port") or, with no address, a local one it
  starts and stops. The package is shipped to the workers with `runtime_env` (py_modules), so the
  cluster needs only Python with numpy, scipy and pyyaml (or `pip_deps=True`; --sitl runs also
  need pymavlink there). At most two tasks
  per cluster CPU are in flight (back-pressure with `ray.wait`); tasks return metrics, never traces.
"""
from __future__ import annotations

import math
import os
import signal
import sys
from typing import Iterator

from closedloop.sweep.worker import execute_batch

ENGINES = ("serial", "pool", "ray")
PIP_DEPS = ["numpy>=1.24", "scipy>=1.10", "pyyaml>=6.0"]


class EngineError(RuntimeError):
    """The engine could not start (missing extra, unreachable cluster); the message says why."""


def batch_size(n_runs: int, workers: int, engine: str) -> int:
    """Runs per task: enough tasks to keep every worker busy and the progress bar moving, and few
    enough that per-task overhead stays small (up to 50 runs per Ray task, 20 per pool task)."""
    hi = 50 if engine == "ray" else 20
    return max(1, min(hi, math.ceil(n_runs / (4 * max(1, workers)))))


def batches(items: list, size: int) -> list[list]:
    return [items[i:i + size] for i in range(0, len(items), size)]


class SerialEngine:
    name = "serial"
    workers = 1

    def run(self, work: list[list]) -> Iterator[list]:
        for b in work:
            yield execute_batch(b)

    def close(self) -> None:
        pass


def _pool_worker_init() -> None:
    """Pool workers die with the sweep (even on SIGKILL of the parent) and leave Ctrl-C to it."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)     # not the parent's handler: terminate() is quiet
    try:
        import ctypes
        ctypes.CDLL("libc.so.6", use_errno=True).prctl(1, signal.SIGKILL)   # PR_SET_PDEATHSIG
    except (OSError, AttributeError):
        pass


class PoolEngine:
    name = "pool"

    def __init__(self, jobs: int | None = None):
        import multiprocessing
        self.workers = jobs or os.cpu_count() or 1
        ctx = multiprocessing.get_context("fork" if sys.platform.startswith("linux") else "spawn")
        self._pool = ctx.Pool(self.workers, initializer=_pool_worker_init)

    def run(self, work: list[list]) -> Iterator[list]:
        yield from self._pool.imap_unordered(execute_batch, work, chunksize=1)

    def close(self) -> None:
        self._pool.terminate()
        self._pool.join()


def _ray_task(batch: list) -> list:
    return execute_batch(batch)


def _check_reachable(address: str, timeout_s: float = 5.0) -> None:
    import socket
    host, _, port = address.rpartition(":")
    try:
        with socket.create_connection((host or "127.0.0.1", int(port)), timeout=timeout_s):
            pass
    except ValueError:
        raise EngineError(f"--address must be auto or HOST:PORT, got {address!r}") from None
    except OSError as exc:
        raise EngineError(f"no Ray cluster at {address}: {exc.strerror or exc} "
                          "(check it with: ray status --address ADDR)") from None


class RayEngine:
    name = "ray"

    def __init__(self, address: str | None = None, jobs: int | None = None, pip_deps: bool = False):
        try:
            import ray
        except ImportError:
            raise EngineError("the ray engine needs Ray: pip install -e '.[ray]' (or pip install 'ray>=2.9')") from None
        import closedloop
        import flightstack
        import groundstation
        import quadcommon
        import sitl
        self._ray = ray
        # the packages themselves (groundstation for --sitl runs, which also need pymavlink)
        # as folders, not module objects: a Ray Client (ray://) pickles the runtime_env, and a
        # module object does not pickle
        env: dict = {"py_modules": [os.path.dirname(m.__file__)
                                    for m in (closedloop, flightstack, groundstation, quadcommon, sitl)]}
        if pip_deps:
            env["pip"] = list(PIP_DEPS)
        kw = dict(runtime_env=env, log_to_driver=False, logging_level="warning")
        if address and address != "auto" and not address.startswith("ray://"):
            _check_reachable(address)      # else Ray retries an unreachable address for minutes
        try:
            if address:
                ray.init(address=address, **kw)
            else:
                ray.init(address="local", num_cpus=jobs or os.cpu_count() or 1, include_dashboard=False, **kw)
        except Exception as exc:       # ConnectionError, RuntimeError, ValueError, ...
            raise EngineError(f"cannot start or reach Ray ({address or 'local'}): "
                              f"{type(exc).__name__}: {str(exc).splitlines()[0] if str(exc) else ''}") from None
        self.workers = max(1, int(ray.cluster_resources().get("CPU", 1)))
        self._task = ray.remote(num_cpus=1)(_ray_task)

    def run(self, work: list[list]) -> Iterator[list]:
        ray = self._ray
        max_in_flight = 2 * self.workers
        todo = iter(work)
        pending: dict = {}
        exhausted = False
        while pending or not exhausted:
            while not exhausted and len(pending) < max_in_flight:
                b = next(todo, None)
                if b is None:
                    exhausted = True
                    break
                pending[self._task.remote(b)] = b
            if not pending:
                break
            done, _ = ray.wait(list(pending), num_returns=1)
            for ref in done:
                b = pending.pop(ref)
                try:
                    got = ray.get(ref)
                except ray.exceptions.RayError as exc:   # a lost worker or node: record, go on
                    why = f"ray: {type(exc).__name__}: {str(exc).splitlines()[0] if str(exc) else ''}"
                    got = [(key, dict(outcome="error", reason=why, metrics={}, wall_s=0.0, cpu_s=0.0))
                           for key, _ in b]
                yield got

    def close(self) -> None:
        self._ray.shutdown()


def make(name: str, jobs: int | None = None, address: str | None = None, pip_deps: bool = False):
    if name == "serial":
        return SerialEngine()
    if name == "pool":
        return PoolEngine(jobs)
    if name == "ray":
        return RayEngine(address, jobs, pip_deps)
    raise EngineError(f"unknown engine {name!r}; expected one of {', '.join(ENGINES)}")
