"""Per-image work through joblib, so that it runs on any joblib backend (Dask included)."""

import contextlib
import multiprocessing
import threading

import cv2
from joblib import Parallel, cpu_count, delayed, effective_n_jobs
from threadpoolctl import ThreadpoolController, threadpool_limits

_worker_limited = False
_controller = None
_blas_lock = threading.Lock()
_blas_owner = None  # the thread whose blas_threads context set the limit


def _limit_worker_threads():
    """In a worker process (loky, multiprocessing, a Dask worker), one BLAS and one OpenCV
    thread: the workers are the parallelism, and nested thread pools oversubscribe the
    cores (reported: up to 50x slower). The caller's own process is never changed."""
    global _worker_limited
    if _worker_limited or multiprocessing.parent_process() is None:
        return
    cv2.setNumThreads(1)
    threadpool_limits(1)
    _worker_limited = True


@contextlib.contextmanager
def blas_threads(n):
    """A context in which BLAS runs on at most ``n`` threads (restored after): a kernel
    that calls BLAS on one image's worth of numbers keeps to its estimator's ``n_jobs``
    (:func:`n_threads`), as the compiled kernels do, instead of BLAS's every core (which,
    beside joblib's workers or other work, oversubscribes them: a 0.2 ms product measured
    at 12 ms on the 2-core machine with a benchmark beside it).

    BLAS's thread count is the process's: of contexts open at once in several threads (a
    thread pool's kneighbors) the first sets the limit and restores it, from its own
    thread; the others change nothing (each saving what it found and restoring it left
    the process on the limit for good when they overlapped)."""
    global _controller, _blas_owner
    with _blas_lock:
        if _controller is None:  # inspecting the loaded libraries costs about 2 ms: once
            _controller = ThreadpoolController()
        owner = _blas_owner is None
        if owner:
            _blas_owner = threading.get_ident()
    if not owner:
        yield
        return
    try:
        with _controller.limit(limits=max(1, int(n)), user_api="blas"):
            yield
    finally:
        with _blas_lock:
            _blas_owner = None


def _call(function, *args):
    _limit_worker_threads()
    return function(*args)


def parallel_map(function, arguments, n_jobs=None, verbose=0, progress=None):
    """``[function(*a) for a in arguments]``, in parallel through joblib when n_jobs asks.

    Parameters
    ----------
    function : callable (picklable for process backends)
    arguments : iterable of tuples
    n_jobs : int or None
        None or 1 runs in this process, in order; otherwise joblib's ``Parallel`` (with
        the backend of any ``joblib.parallel_config`` around the call, Dask included);
        worker processes run with one BLAS and one OpenCV thread each.
    verbose : int
        joblib's messages.
    progress : spacp._progress.Progress, optional
        Advanced by one per finished call.

    Returns
    -------
    list

    Examples
    --------
    >>> from spacp._parallel import parallel_map
    >>> parallel_map(pow, [(2, 3), (3, 2)], n_jobs=2)
    [8, 9]
    """
    if n_jobs not in (None, 1):
        arguments = list(arguments)
    if n_jobs in (None, 1) or len(arguments) <= 1:
        out = []  # one call after the other, each argument made when it is needed
        for a in arguments:
            out.append(function(*a))
            if progress is not None:
                progress.update()
        return out
    out = Parallel(n_jobs=_workers(n_jobs, len(arguments)), verbose=verbose)(
        delayed(_call)(function, *a) for a in arguments)
    if progress is not None:
        progress.update(len(out))
    return out


def _local_backend():
    """Whether joblib's active backend runs its workers on this machine (loky, threads,
    processes), not on a cluster (Dask's), whose cores are not this machine's."""
    from joblib._parallel_backends import LokyBackend, MultiprocessingBackend, SequentialBackend, ThreadingBackend
    from joblib.parallel import get_active_backend

    backend, _ = get_active_backend()  # the classes themselves: Ray's cluster backend is
    # a subclass of the multiprocessing one
    return type(backend) in (LokyBackend, MultiprocessingBackend, SequentialBackend,
                             ThreadingBackend)


def _workers(n_jobs, n_tasks):
    """joblib's ``n_jobs`` for ``n_tasks`` calls: never more workers than calls, nor, on
    this machine, than its cores (a model file's ``n_jobs=400000`` started that many
    worker processes before the first image); -1, -2 ... and a cluster's counts as given."""
    if n_jobs is None or n_jobs < 0:
        return n_jobs
    n = min(int(n_jobs), max(1, n_tasks))
    return min(n, cpu_count()) if _local_backend() else n


def n_threads(n_jobs):
    """The threads a compiled kernel runs on for an estimator's ``n_jobs``: the same rule as
    joblib's workers (None and 1: one; -1: every core; -2: all but one), so that ``n_jobs``
    means how many cores an estimator may use whether the work is split into joblib
    workers (per image) or into threads of one kernel (vocabulary descent, SeqSLAM's
    difference matrix)."""
    return 1 if n_jobs in (None, 1) else max(1, min(effective_n_jobs(n_jobs), cpu_count()))
