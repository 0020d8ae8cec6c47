"""Where the starts of a design study run: in this process, a local process pool, or a Dask cluster.

A start is a pure function of its index and of the problem (every start is
seeded by (seed, index) alone: :mod:`multistart`), so the backend and the
number of workers change how long a study takes, never what it finds.

* ``jobs <= 1``, no scheduler: in this process, in order.
* ``jobs > 1``: a local pool of forked processes (``ProcessPoolExecutor``).
* ``scheduler="tcp://host:8786"``: the starts become tasks on a Dask
  ``distributed`` scheduler started elsewhere (``dask scheduler``, with
  ``dask worker`` processes on any machines that have this package).  The
  problem is sent to every worker once (``Client.scatter``); each task
  prepares its worker for the problem if it has not yet, then runs one start.

Every start runs with one BLAS thread (:func:`one_blas_thread`, threadpoolctl): the starts are the
parallelism, and two workers with two OpenBLAS threads each on two cores ran a screen at about half the
speed (measured on this project's 2-core machine).  It also keeps the arithmetic the same in every
backend.

``dask`` and ``distributed`` are an optional dependency (the ``cluster``
extra, which ``make setup`` installs): without them ``--scheduler`` says so.

Examples
--------
>>> run_tasks(_square_init, (3,), _square, range(4))
[0, 3, 12, 27]
"""
from __future__ import annotations

import threading
import uuid

from offline_opt.errors import ConfigError


def run_tasks(init, init_args: tuple, task, indices, *, jobs: int = 1, scheduler: str | None = None,
              progress=None) -> list:
    """``[task(i) for i in indices]`` after ``init(*init_args)`` in every process that runs a task.

    ``progress(done)`` is called with the list of results so far after each one comes in (in the order of
    ``indices`` for local processes, whose ``pool.map`` yields in that order; in completion order on Dask);
    the returned list is in the order of ``indices``.
    """
    indices = list(indices)
    if scheduler:
        return _on_dask(scheduler, init, init_args, task, indices, progress)
    results = []
    if jobs <= 1:
        with one_blas_thread():
            init(*init_args)
            for i in indices:
                results.append(task(i))
                if progress:
                    progress(results)
        return results
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor

    ctx = multiprocessing.get_context("fork")
    with ProcessPoolExecutor(max_workers=jobs, mp_context=ctx, initializer=_init_one_blas_thread,
                             initargs=(init, init_args)) as pool:
        for res in pool.map(task, indices):
            results.append(res)
            if progress:
                progress(results)
    return results


def one_blas_thread():
    """A context in which BLAS and LAPACK use one thread (threadpoolctl; restored on exit)."""
    from threadpoolctl import threadpool_limits

    return threadpool_limits(limits=1, user_api="blas")


_limit: list = []  #: a pool worker's or a Dask worker's limit, held for the process's life


def _init_one_blas_thread(init, init_args):
    if not _limit:
        _limit.append(one_blas_thread())
    init(*init_args)


def check_scheduler(address: str, timeout_s: float = 5.0) -> None:
    """Refuse at once, before any fitting, a ``tcp://host:port`` at which nothing listens (the Dask client
    itself would try for 20 s, and only when the starts are sent); other addresses are left to the client.

    >>> check_scheduler("tcp://127.0.0.1:9")
    Traceback (most recent call last):
    ...
    offline_opt.errors.ConfigError: --scheduler tcp://127.0.0.1:9: no Dask scheduler reachable there (Connection refused)
    """
    import socket
    from urllib.parse import urlsplit

    parts = urlsplit(address if "://" in address else f"tcp://{address}")
    if parts.scheme != "tcp" or not parts.hostname or parts.port is None:
        return
    try:
        socket.create_connection((parts.hostname, parts.port), timeout=timeout_s).close()
    except OSError as exc:
        reason = exc.strerror or type(exc).__name__
        raise ConfigError(f"--scheduler {address}: no Dask scheduler reachable there ({reason})") from None


def dask_client(address: str):
    """A ``distributed.Client`` connected to the scheduler at ``address``; a clear error if it cannot be."""
    try:
        from distributed import Client
    except ImportError:
        raise ConfigError("--scheduler needs dask and distributed: pip install -e '.[cluster]' "
                          "(make setup installs them)") from None
    try:
        return Client(address, timeout="20s", set_as_default=False)
    except (OSError, TimeoutError, ValueError) as exc:
        raise ConfigError(f"--scheduler {address}: no Dask scheduler reachable there ({exc})") from None


def _on_dask(address: str, init, init_args, task, indices, progress) -> list:
    from distributed import as_completed

    client = dask_client(address)
    try:
        with client.as_current():  # the futures' own calls look for a current client
            return _gather_on(client, init, init_args, task, indices, progress, as_completed)
    finally:
        client.close()


def _gather_on(client, init, init_args, task, indices, progress, as_completed) -> list:
    study = uuid.uuid4().hex  # this study: a worker prepared for another one prepares again
    problem = client.scatter(init_args, broadcast=True)
    futures = client.map(_remote_task, indices, key=[f"etiso-start-{study}-{n}" for n in range(len(indices))],
                         study=study, init=init, init_args=problem, task=task, pure=False)
    position = {f.key: n for n, f in enumerate(futures)}
    results: list = [None] * len(indices)
    done = []
    for future in as_completed(futures):
        res = future.result()
        results[position[future.key]] = res
        done.append(res)
        if progress:
            progress(done)
    return results


_prepared: dict = {}  #: the module globals a task's init fills (the docstring's example uses it too)
#: A Dask worker's threads: the study whose init filled the module globals, and how many of its tasks run now.
#: Tasks of one study run side by side; a task of another study waits until they are done, then prepares.
_worker = {"study": None, "running": 0, "limit": None}
_turn = threading.Condition()


def _remote_task(index, study: str, init, init_args, task):
    with _turn:
        while _worker["study"] != study and _worker["running"]:
            _turn.wait()
        if not _worker["running"]:
            # BLAS at one thread while this worker runs our tasks (threadpoolctl's limit is the process's, not
            # a thread's: held from the first running task to the last), and its threads back after.
            _worker["limit"] = one_blas_thread()
        _worker["running"] += 1
        try:
            if _worker["study"] != study:
                _worker["study"] = None  # half-prepared until init returns
                init(*init_args)
                _worker["study"] = study
        except BaseException:
            _task_done()
            raise
    try:
        return task(index)
    finally:
        with _turn:
            _task_done()


def _task_done() -> None:
    """One task fewer (called under _turn); the last one gives BLAS its threads back."""
    _worker["running"] -= 1
    if not _worker["running"]:
        _worker["limit"].restore_original_limits()
        _worker["limit"] = None
    _turn.notify_all()


def _square_init(k):  # the docstring's example
    _prepared["k"] = k


def _square(i):
    return _prepared["k"] * i * i
