"""Per-image work through joblib, so that it runs on any joblib backend (Dask included)."""

from joblib import Parallel, delayed


def parallel_map(function, arguments, n_jobs=None, verbose=0, progress=None):
    """``[function(*a) for a in arguments]``, in parallel through joblib when n_jobs asks.

    Parameters
    ----------
    function : callable (picklable for process backends)
    arguments : iterable of tuples
    n_jobs : int or None
        None or 1 runs in this process, in order; otherwise joblib's ``Parallel``.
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
    arguments = list(arguments)
    if n_jobs in (None, 1) or len(arguments) <= 1:
        out = []
        for a in arguments:
            out.append(function(*a))
            if progress is not None:
                progress.update()
        return out
    out = Parallel(n_jobs=n_jobs, verbose=verbose)(delayed(function)(*a) for a in arguments)
    if progress is not None:
        progress.update(len(out))
    return out
