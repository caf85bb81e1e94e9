"""The executors a study runs on, all `concurrent.futures.Executor`s: a local process pool
(spawned workers that persist across jobs, one BLAS/OpenMP thread each), a Dask LocalCluster
on 127.0.0.1 (one single-threaded process per worker) and an existing Dask scheduler. Dask is
optional (`pip install 'rolling_drake[dask]'`); the process pool needs only the standard
library.
"""

from __future__ import annotations

import multiprocessing
import os
from concurrent.futures import ProcessPoolExecutor

from rolling_drake.batch.worker import initialize, set_environment, worker_environment
from rolling_drake.errors import RollingDrakeError


class ExecutorError(RollingDrakeError, RuntimeError):
    """An executor cannot be started (Dask missing, a scheduler that does not answer)."""


def default_workers() -> int:
    """The cores this process may use."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not Linux
        return os.cpu_count() or 1


def dask_available() -> bool:
    try:
        import distributed  # noqa: F401
    except ImportError:
        return False
    return True


class ProcessPool:
    """A ProcessPoolExecutor of `workers` spawned processes, recreated by `restart()` after a
    worker died (which breaks the whole pool: BrokenProcessPool)."""

    kind = "process pool"
    broken_errors: tuple = ()

    def __init__(self, workers: int):
        from concurrent.futures.process import BrokenProcessPool

        self.workers = workers
        self.broken_errors = (BrokenProcessPool,)
        self.executor = self._start()

    def _start(self) -> ProcessPoolExecutor:
        return ProcessPoolExecutor(
            max_workers=self.workers,
            mp_context=multiprocessing.get_context("spawn"),
            initializer=initialize,
            initargs=(worker_environment(),),
        )

    def restart(self) -> None:
        self.executor.shutdown(wait=True, cancel_futures=True)
        self.executor = self._start()

    def close(self) -> None:
        self.executor.shutdown(wait=True, cancel_futures=True)

    def describe(self) -> str:
        return f"a process pool of {self.workers} worker(s)"


class DaskExecutor:
    """Jobs on Dask distributed (Client.get_executor): a LocalCluster bound to 127.0.0.1 with
    `workers` single-threaded processes, or the scheduler at `address`. Dask re-runs a task
    whose worker died itself (distributed.scheduler.allowed-failures) and then raises
    KilledWorker, which the study records as `worker_died`."""

    kind = "dask"

    def __init__(self, workers: int | None = None, address: str | None = None):
        try:
            from distributed import Client, LocalCluster
            from distributed.scheduler import KilledWorker
        except ImportError as e:
            raise ExecutorError(
                "--dask-local/--scheduler: Dask is not installed "
                "(pip install 'rolling_drake[dask]')"
            ) from e
        self.broken_errors = (KilledWorker,)
        self.address, self.cluster = address, None
        env = worker_environment()
        try:
            if address is None:
                self.cluster = LocalCluster(
                    n_workers=workers,
                    threads_per_worker=1,
                    processes=True,
                    host="127.0.0.1",
                    dashboard_address=None,
                    env=env,
                )
                self.client = Client(self.cluster)
            else:
                self.client = Client(address, timeout=10)
        except (OSError, TimeoutError) as e:
            if self.cluster is not None:
                self.cluster.close()
            raise ExecutorError(f"--scheduler {address}: cannot connect: {e}") from e
        # Workers started by someone else: set the variables now (for what loads later).
        self.client.run(set_environment, env)
        self.workers = len(self.client.scheduler_info()["workers"])
        self.executor = self.client.get_executor(pure=False)

    def restart(self) -> None:  # Dask replaces dead workers itself
        return None

    def close(self) -> None:
        self.client.close()
        if self.cluster is not None:
            self.cluster.close()

    def describe(self) -> str:
        where = "a local Dask cluster on 127.0.0.1" if self.cluster else f"Dask at {self.address}"
        return f"{where} ({self.workers} worker(s))"
