"""One executor layer for many independent jobs: a local process pool or a Dask cluster.

``pywinch campaign`` (many simulated cases) and ``pywinch replay LOG... --jobs N`` (a
fleet's logs, :mod:`pywinch.fleet`) hand a module-level function of one picklable argument
and a sequence of items to :func:`make_executor`'s executor and consume :class:`Outcome` s
as they complete::

    with make_executor(jobs=2) as ex:                  # or scheduler="tcp://host:8786"
        for out in ex.map_unordered(run_case, cases):
            ...  # out.index, out.ok, out.value or out.error

- A job that raises is an outcome with ``ok=False`` and its error as one line
  (``"ValueError: ..."``); the other jobs go on. A worker process that dies is reported the
  same way for the jobs it had.
- Outcomes arrive in completion order and carry the item's index: callers key the results
  by it, so what they write does not depend on the backend or the number of workers.
- The local pool (``concurrent.futures`` with ``forkserver`` workers, one BLAS/OpenMP thread
  each) is the default; ``scheduler`` connects to a ``distributed`` scheduler. Before the
  first job the Dask path asks every worker for ``pywinch.__version__`` and the C++
  ``_core.build_id`` and refuses, with one line naming the worker, to run on a worker with
  another build: a campaign's numbers must come from one plant and one diagnosis.
- Closing the executor (or leaving the ``with`` block, or Ctrl-C) cancels the jobs not yet
  started.
"""

from __future__ import annotations

import concurrent.futures as cf
import multiprocessing
import os
import traceback
from abc import ABC, abstractmethod
from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import dataclass
from functools import partial
from types import TracebackType
from typing import Any, Generic, TypeVar

from pywinch.errors import Error

__all__ = [
    "BuildInfo",
    "DaskExecutor",
    "Executor",
    "ExecutorError",
    "LocalExecutor",
    "Outcome",
    "build_info",
    "check_workers",
    "make_executor",
]

T = TypeVar("T")
R = TypeVar("R")

_THREAD_VARS = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")


class ExecutorError(Error):
    """The executor cannot run the jobs (no scheduler there, workers of another build)."""


@dataclass(frozen=True)
class BuildInfo:
    """Which pywinch a process runs: the package version and the C++ core's build id."""

    version: str
    core_version: str
    build_id: str

    def describe(self) -> str:
        """``pywinch 0.1.0, _core build 1a2b...`` (for error messages)."""
        return f"pywinch {self.version}, _core {self.core_version} build {self.build_id}"


def build_info() -> BuildInfo:
    """This process's pywinch build."""
    import pywinch
    from pywinch import _core

    return BuildInfo(pywinch.__version__, _core.__version__, _core.build_id)


def check_workers(local: BuildInfo, workers: Mapping[str, BuildInfo | str]) -> None:
    """Raise :class:`ExecutorError` naming the first worker whose build differs from
    ``local`` (a string value: the error the worker gave when asked)."""
    if not workers:
        raise ExecutorError("the scheduler has no workers")
    for address in sorted(workers):
        info = workers[address]
        if isinstance(info, str):
            raise ExecutorError(f"worker {address} cannot import pywinch: {info}")
        if info != local:
            raise ExecutorError(
                f"worker {address} runs {info.describe()}, this machine {local.describe()}: "
                "install the same pywinch build on every worker"
            )


@dataclass(frozen=True)
class Outcome(Generic[R]):
    """One job's result: ``value`` when ``ok``, else ``error`` (one line)."""

    index: int
    ok: bool
    value: R | None = None
    error: str = ""


def _one_line(exc: BaseException) -> str:
    text = " ".join(str(exc).split())
    return f"{type(exc).__name__}: {text}" if text else type(exc).__name__


def _guarded(fn: Callable[[T], R], item: T) -> tuple[bool, R | None, str]:
    """Run ``fn(item)`` in a worker; an exception becomes ``(False, None, "error")``."""
    try:
        return True, fn(item), ""
    except Exception as exc:
        # The traceback's last frame says where, for a job that fails far from home.
        where = traceback.extract_tb(exc.__traceback__)[-1:]
        at = f" (at {os.path.basename(where[0].filename)}:{where[0].lineno})" if where else ""
        return False, None, _one_line(exc) + at


def _worker_init() -> None:
    for var in _THREAD_VARS:
        os.environ[var] = "1"


def _worker_info() -> BuildInfo | str:
    try:
        return build_info()
    except Exception as exc:
        return _one_line(exc)


class Executor(ABC):
    """Runs ``fn`` over items somewhere; outcomes as they complete. A context manager."""

    workers: int

    @abstractmethod
    def map_unordered(self, fn: Callable[[T], R], items: Sequence[T]) -> Iterator[Outcome[R]]:
        """Every item's outcome, in completion order (``fn``: a module-level function of
        one picklable argument, returning something picklable and small)."""

    @abstractmethod
    def close(self) -> None:
        """Cancel what has not started and release the workers."""

    def __enter__(self) -> Executor:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()


class LocalExecutor(Executor):
    """A pool of ``jobs`` worker processes on this machine."""

    def __init__(self, jobs: int | None = None) -> None:
        self.workers = jobs if jobs is not None else (os.cpu_count() or 1)
        if self.workers < 1:
            raise ExecutorError(f"--jobs must be >= 1, not {self.workers}")
        self._pool: cf.ProcessPoolExecutor | None = None

    def _get_pool(self) -> cf.ProcessPoolExecutor:
        if self._pool is None:
            self._pool = cf.ProcessPoolExecutor(
                self.workers,
                mp_context=multiprocessing.get_context("forkserver"),
                initializer=_worker_init,
            )
        return self._pool

    def map_unordered(self, fn: Callable[[T], R], items: Sequence[T]) -> Iterator[Outcome[R]]:
        """Every item's outcome, in completion order."""
        pool = self._get_pool()
        futures = {pool.submit(_guarded, fn, item): k for k, item in enumerate(items)}
        try:
            for fut in cf.as_completed(futures):
                yield _outcome(futures[fut], fut)
        finally:
            for fut in futures:
                fut.cancel()

    def close(self) -> None:
        """Cancel the jobs not started; wait for the running ones."""
        if self._pool is not None:
            self._pool.shutdown(wait=True, cancel_futures=True)
            self._pool = None


def _outcome(index: int, fut: Any) -> Outcome[Any]:
    """The outcome of a finished future of ``_guarded`` (either backend)."""
    try:
        ok, value, error = fut.result()
    except Exception as exc:  # the worker died, the job was cancelled or not unpicklable
        return Outcome(index, False, None, _one_line(exc))
    return Outcome(index, ok, value, error)


class DaskExecutor(Executor):
    """The jobs on a Dask ``distributed`` cluster (its scheduler's address)."""

    def __init__(self, scheduler: str, *, timeout: float = 30.0) -> None:
        try:
            import distributed
        except ImportError as exc:  # pragma: no cover - distributed is a dependency
            raise ExecutorError(f"--scheduler needs the distributed package: {exc}") from None
        self._dask: Any = distributed  # untyped: its calls go through Any
        try:
            self._client: Any = self._dask.Client(scheduler, timeout=timeout)
        except (OSError, TimeoutError) as exc:
            raise ExecutorError(f"cannot reach the Dask scheduler {scheduler}: {exc}") from None
        try:
            infos = self._client.run(_worker_info)
            check_workers(build_info(), infos)
        except BaseException:
            self._client.close()
            raise
        self.workers = len(infos)
        self._futures: list[Any] = []

    def map_unordered(self, fn: Callable[[T], R], items: Sequence[T]) -> Iterator[Outcome[R]]:
        """Every item's outcome, in completion order."""
        if not items:
            return
        futures = self._client.map(partial(_guarded, fn), list(items), pure=False)
        self._futures = futures
        index = {fut.key: k for k, fut in enumerate(futures)}
        try:
            for fut in self._dask.as_completed(futures):
                yield _outcome(index[fut.key], fut)
                fut.release()
        finally:
            self._client.cancel([f for f in futures if not f.done()])

    def close(self) -> None:
        """Cancel what is pending and disconnect (the cluster stays up)."""
        pending = [f for f in self._futures if not f.done()]
        if pending:
            self._client.cancel(pending)
        self._client.close()


def make_executor(jobs: int | None = None, scheduler: str | None = None) -> Executor:
    """The Dask executor when ``scheduler`` is given, else a local pool of ``jobs``
    processes (default: one per core)."""
    if scheduler:
        return DaskExecutor(scheduler)
    return LocalExecutor(jobs)
