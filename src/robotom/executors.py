"""Running independent tasks in parallel: a local process pool or Ray.

Both executors take a picklable function and picklable tasks, start the
costliest first, report ``progress("runs", done, total)``, and end cleanly
when the command is interrupted (Ctrl-C, SIGTERM) or a task fails: every
local worker is ended at once (and on Linux dies with its parent however
the parent dies); Ray tasks are cancelled and a Ray instance started here
is shut down. Workers run one Numba thread each (one process per core).
"""

from __future__ import annotations

import os
from typing import Any, Callable, Sequence, TypeVar

from .errors import RobotomError
from .progress import Progress

T = TypeVar("T")
R = TypeVar("R")


def _init_worker() -> None:
    """Set up a worker process: one Numba thread, and no life of its own.

    Ctrl-C reaches every process of the terminal's group: the workers
    ignore it and the main process ends them (no tracebacks from workers).
    On Linux a worker also dies with its parent, whatever killed the parent.
    """
    import signal

    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.pthread_sigmask(signal.SIG_UNBLOCK, {signal.SIGINT})  # held while it started: see _HoldStops
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    _die_with_parent()
    import numba

    numba.set_num_threads(1)  # one process per core


def _die_with_parent() -> None:
    try:
        import ctypes
        import signal

        libc = ctypes.CDLL(None, use_errno=True)
        libc.prctl(1, int(signal.SIGKILL), 0, 0, 0)  # PR_SET_PDEATHSIG
        if os.getppid() == 1:  # the parent died before prctl took effect
            os._exit(1)
    except (OSError, AttributeError):  # not Linux: Ctrl-C and SIGTERM still end the workers
        pass


class _HoldStops:
    """Stop signals held back while worker processes start, then acted on.

    Starting a worker is not something to interrupt half-way (a worker
    whose start data were never sent prints a traceback of its own), so
    while the pool starts its workers a stop signal is only recorded, and
    raised once they have started. Ctrl-C, which the terminal sends to the
    workers too, is also blocked, not ignored: a process started meanwhile
    inherits the block across ``fork`` and ``exec`` and lifts it only once
    it ignores Ctrl-C (:func:`_init_worker`), and an ignored signal would
    be lost to the main process too.
    """

    def __enter__(self) -> None:
        import signal
        import threading

        from .errors import install_stop_handlers, note_stop_signal

        self.held = threading.current_thread() is threading.main_thread()
        self.restore: dict[int, object] = {}
        if self.held:
            signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT})
            self.restore = install_stop_handlers(note_stop_signal)

    def __exit__(self, exc_type: Any, *exc: Any) -> None:
        import signal

        from .errors import check_terminated, restore_handlers

        if not self.held:
            return
        restore_handlers(self.restore)
        signal.pthread_sigmask(signal.SIG_UNBLOCK, {signal.SIGINT})  # a pending Ctrl-C is handled here
        if exc_type is None:
            check_terminated()


def execute_local(
    fn: Callable[[T], R], tasks: Sequence[T], workers: int, progress: Progress | None = None,
    cost: Callable[[T], float] | None = None,
) -> list[R]:
    """``[fn(t) for t in tasks]`` in a local process pool (in this process when ``workers`` is 1).

    The tasks with the highest ``cost`` start first, so that no worker is
    left alone with a long one at the end. Interrupted, terminated or
    failed, every worker is ended at once.
    """
    results: list[Any] = [None] * len(tasks)
    if progress is not None:
        progress("runs", 0, len(tasks))
    if workers <= 1:
        for i, t in enumerate(tasks):
            results[i] = fn(t)
            if progress is not None:
                progress("runs", i + 1, len(tasks))
        return results
    import concurrent.futures as cf
    import multiprocessing as mp

    ctx = mp.get_context("spawn")
    # The longest runs first, so that no worker is left alone with one at the end.
    order = sorted(range(len(tasks)), key=lambda i: -cost(tasks[i])) if cost else list(range(len(tasks)))
    pool = cf.ProcessPoolExecutor(max_workers=min(workers, len(tasks)), mp_context=ctx, initializer=_init_worker)
    try:
        with _HoldStops():
            futures = {pool.submit(fn, tasks[i]): i for i in order}
        for done, fut in enumerate(cf.as_completed(futures), start=1):
            results[futures[fut]] = fut.result()
            if progress is not None:
                progress("runs", done, len(tasks))
    except BaseException:
        # Interrupted, terminated or failed: end every worker now, not after its run.
        for proc in list(getattr(pool, "_processes", {}).values()):
            proc.kill()
        pool.shutdown(wait=True, cancel_futures=True)
        raise
    pool.shutdown(wait=True)
    return results


def execute_ray(
    fn: Callable[[T], R], tasks: Sequence[T], workers: int, address: str | None = None,
    progress: Progress | None = None, cost: Callable[[T], float] | None = None,
) -> list[R]:
    """``[fn(t) for t in tasks]`` as Ray tasks, on a new local instance or the cluster at ``address``."""
    if not address:
        import os

        # before Ray is imported (Ray 2.61 reads it then): a local instance writes no token under the home folder
        os.environ.setdefault("RAY_AUTH_MODE", "disabled")
    try:
        import ray
    except ImportError:
        raise RobotomError("--executor ray needs Ray: pip install 'robotom[ray]'") from None
    import signal
    import threading

    main_thread = threading.current_thread() is threading.main_thread()
    own_sigterm = signal.getsignal(signal.SIGTERM) if main_thread else None
    started = False
    if not ray.is_initialized():
        if address:
            _check_reachable(address)
            try:
                ray.init(address=address, log_to_driver=False)
            except Exception as exc:  # a malformed address, no cluster at "auto", Ray Client not installed, ...
                raise RobotomError(f"--address {address}: Ray cannot connect there "
                                   f"({type(exc).__name__}: {str(exc).strip() or 'no reason given'})") from None
        else:
            ray.init(
                num_cpus=workers,
                include_dashboard=False,
                log_to_driver=False,
                object_store_memory=200 * 1024 * 1024,  # not 30 % of memory
            )
        started = True
        if main_thread and own_sigterm is not None:
            signal.signal(signal.SIGTERM, own_sigterm)  # ray.init replaces it: SIGTERM stays a clean stop
    try:
        remote = ray.remote(num_cpus=1)(_ray_call)
        order = sorted(range(len(tasks)), key=lambda i: -cost(tasks[i])) if cost else list(range(len(tasks)))
        refs: list[Any] = [None] * len(tasks)
        for i in order:
            refs[i] = remote.remote(fn, tasks[i])
        index = {r: i for i, r in enumerate(refs)}
        results: list[Any] = [None] * len(tasks)
        pending = list(refs)
        if progress is not None:
            progress("runs", 0, len(tasks))
        try:
            while pending:
                ready, pending = ray.wait(pending, num_returns=1)
                results[index[ready[0]]] = ray.get(ready[0])
                if progress is not None:
                    progress("runs", len(tasks) - len(pending), len(tasks))
        except BaseException:
            if not started:  # on a cluster that outlives us: stop our tasks there too
                for ref in pending:  # (a local instance is shut down below, tasks and all)
                    try:
                        ray.cancel(ref, force=True)
                    except Exception:
                        pass
            raise
        return results
    finally:
        if started:
            ray.shutdown()


def _ray_call(fn: Callable[[T], R], task: T) -> R:
    _init_worker()
    return fn(task)


def _check_reachable(address: str, timeout: float = 5.0) -> None:
    """A ``HOST:PORT`` that nothing answers on is a one-line error, not minutes of Ray's retries."""
    import socket

    host, sep, port = address.rpartition(":")
    if not sep or "://" in address or not port.isdigit():
        return  # "auto", "ray://...", ...: Ray's own business
    try:
        socket.create_connection((host.strip("[]") or "127.0.0.1", int(port)), timeout=timeout).close()
    except (OSError, ValueError, OverflowError) as exc:
        raise RobotomError(f"--address {address}: no Ray cluster answers there ({getattr(exc, 'strerror', None) or exc})") from None
