"""Fan independent jobs out over local processes or a Ray cluster, results in input order.

:func:`fan_out` is how the long studies split (the leaderboard: one task, seed or PD search
per job; ``examples/stability_boundary.py``: one tau per job; ``examples/theorem1_sweep.py``:
one random scenario per job). Each job is a plain function of one picklable item that returns
a picklable value and depends on nothing but its item, so the three back ends give identical
results:

- Ray, when ``use_ray`` is true or ``$RAY_ADDRESS`` is set: ``ray.init(address=$RAY_ADDRESS)``
  (a local instance when unset), one Ray task per item with ``num_cpus`` CPUs each; a task
  whose worker process or node dies is run again, up to :data:`RAY_RETRIES` times, and then
  :class:`JobFailed` names it. Needs the
  ``rllib`` extra (``pip install "mas_quant_env[rllib]"``); every node must have this package
  installed. Jobs that write files should return their content instead (the leaderboard
  returns each run folder as bytes), since a remote node's disk is not the driver's.
- otherwise ``jobs`` worker processes (spawned, so no state leaks in from the parent), the
  available cores by default;
- in this process when ``jobs`` is 1 (or there is one item).
"""

from __future__ import annotations

import os
from concurrent.futures import ProcessPoolExecutor
from concurrent.futures.process import BrokenProcessPool

#: times Ray runs a job again after its worker process (or node) died
RAY_RETRIES = 3


class JobFailed(RuntimeError):
    """A fanned-out job that could not finish; the message names the job and why."""


def ray_requested(use_ray: bool | None = None) -> bool:
    """True if ``use_ray`` is true, or it is None and ``$RAY_ADDRESS`` is set."""
    return bool(os.environ.get("RAY_ADDRESS")) if use_ray is None else bool(use_ray)


def available_cores() -> int:
    """Cores this process may use (the affinity mask where the OS has one)."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # macOS, Windows
        return os.cpu_count() or 1


def fan_out(
    fn, items, jobs: int | None = None, use_ray: bool | None = None, num_cpus: float = 1.0, on_result=None
) -> list:
    """``[fn(item) for item in items]``, computed in parallel.

    Parameters
    ----------
    fn : callable
        A module-level function (pickled to the workers).
    items : iterable
    jobs : int, optional
        Local worker processes (default :func:`available_cores`); ignored under Ray.
    use_ray : bool, optional
        True: Ray; False: local; None: Ray if ``$RAY_ADDRESS`` is set.
    num_cpus : float
        CPUs Ray reserves per task.
    on_result : callable, optional
        Called as ``on_result(index, result)`` as each job finishes (progress lines).
    """
    items = list(items)
    done = on_result or (lambda k, r: None)
    if ray_requested(use_ray):
        return _ray_map(fn, items, num_cpus, done)
    jobs = available_cores() if jobs is None else int(jobs)
    if jobs < 1:
        raise ValueError(f"jobs must be an integer >= 1, got {jobs}")
    if jobs == 1 or len(items) <= 1:
        out = []
        for k, item in enumerate(items):
            out.append(fn(item))
            done(k, out[-1])
        return out
    import multiprocessing
    from concurrent.futures import as_completed

    out = [None] * len(items)
    with ProcessPoolExecutor(
        max_workers=min(jobs, len(items)), mp_context=multiprocessing.get_context("spawn")
    ) as pool:
        futures = {pool.submit(fn, item): k for k, item in enumerate(items)}
        try:
            for fut in as_completed(futures):
                k = futures[fut]
                try:
                    out[k] = fut.result()
                except BrokenProcessPool as exc:
                    raise JobFailed(
                        f"job {k + 1} of {len(items)} ({_label(fn, items[k])}) failed: a worker "
                        f"process died (killed, or out of memory)"
                    ) from exc
                done(k, out[k])
        except BaseException:  # a failed job (or Ctrl-C): start no more of them
            pool.shutdown(wait=False, cancel_futures=True)
            raise
    return out


def _ray_map(fn, items, num_cpus: float, done) -> list:
    try:
        import ray
    except ImportError:
        raise ImportError('Ray fan-out (--ray or $RAY_ADDRESS) needs Ray: pip install "mas_quant_env[rllib]"') from None
    if not ray.is_initialized():
        import logging

        address = os.environ.get("RAY_ADDRESS") or None
        kw = {"logging_level": logging.WARNING, "log_to_driver": False}
        if address:  # an existing cluster: its CPUs and dashboard are its own
            ray.init(address=address, **kw)
        else:
            ray.init(num_cpus=available_cores(), include_dashboard=False, **kw)
    # a job whose worker process or node dies is run again, up to RAY_RETRIES times; an
    # exception raised by the job itself is not retried (it would raise again)
    remote = ray.remote(num_cpus=num_cpus, max_retries=RAY_RETRIES, retry_exceptions=False)(fn)
    refs = [remote.remote(item) for item in items]
    index = {ref: k for k, ref in enumerate(refs)}
    out = [None] * len(items)
    pending = list(refs)
    try:
        while pending:
            ready, pending = ray.wait(pending, num_returns=1)
            k = index[ready[0]]
            try:
                out[k] = ray.get(ready[0])
            except (
                ray.exceptions.WorkerCrashedError,
                ray.exceptions.NodeDiedError,
                ray.exceptions.ObjectLostError,
            ) as exc:
                raise JobFailed(
                    f"job {k + 1} of {len(items)} ({_label(fn, items[k])}) failed for good: "
                    f"its worker died {RAY_RETRIES + 1} times ({type(exc).__name__})"
                ) from exc
            done(k, out[k])
    except BaseException:  # a failed job (or Ctrl-C): cancel the others
        for ref in pending:
            ray.cancel(ref, force=True)
        raise
    return out


def _label(fn, item) -> str:
    text = repr(item)
    return f"{getattr(fn, '__name__', 'job')}({text if len(text) <= 60 else text[:57] + '...'})"
