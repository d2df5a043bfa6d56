"""Running a sweep on Dask: a LocalCluster by default, any scheduler by address, or the caller's client.

Each task is one variant x one architecture over every cycle (:func:`blendopt.sweep.task.run_task`: seconds
of work, against a Dask task's ~11 ms). Results reach the client as tasks finish and go straight to the
sweep's folder (:mod:`blendopt.sweep.store`), so a run stopped in any way resumes where it was. A worker
lost mid-task has its task rerun by the scheduler on another (or its restarted) worker; a task that kills
workers again and again (Dask's ``allowed-failures``) is recorded failed with the scheduler's error, as is a
variant whose own computation fails.
"""

from __future__ import annotations

import contextlib
import os
import sys
import time
import uuid
import warnings

from blendopt._version import __version__
from blendopt.errors import BlendoptError, BlendoptWarning

THREADS_ONE = {"OPENBLAS_NUM_THREADS": "1", "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1",
               "NUMBA_NUM_THREADS": "1"}
BUILTIN_CYCLES = ("wltc3b", "nedc", "us06", "decel_test", "fsae_endurance")
MALLOC_TRIM = "MALLOC_TRIM_THRESHOLD_"
# Dask's housekeeping on the local cluster, at rates that suit tasks of seconds: the event-loop tick monitor
# (20 ms by default, in the scheduler, each nanny and worker), the system monitor (500 ms, for a dashboard
# nobody opens), the nanny's memory check (100 ms) and work stealing (the scheduler queues tasks and hands
# one to each free thread; nothing to steal). Measured on an idle one-worker cluster: 0.066 CPU-seconds a
# second with Dask's defaults, 0.011 with these (bench_sweep's client and worker CPU).
QUIET = {"distributed.admin.tick.interval": "1s", "distributed.admin.system-monitor.interval": "5s",
         "distributed.worker.memory.monitor-interval": "1s", "distributed.scheduler.work-stealing": False,
         "distributed.worker.profile.enabled": False}


def _need_dask():
    try:
        import distributed  # noqa: F401
    except ImportError:
        raise BlendoptError("sweep: needs dask[distributed], pyarrow and xarray (pip install -e '.[sweep]')") from None


@contextlib.contextmanager
def local_cluster(workers: int):
    """A LocalCluster of ``workers`` single-threaded worker processes on 127.0.0.1, one BLAS/numba thread each.

    The thread variables are set before each worker process starts (Dask's ``pre-spawn-environ``, which a
    restarted worker gets too), whatever the calling shell has; the scheduler's HTTP (diagnostics) server
    listens on a free port of 127.0.0.1 (the scheduler always starts one; never on every interface). Dask's
    ``MALLOC_TRIM_THRESHOLD_=65536`` is not set: with it glibc hands every freed block back to the system and
    the designer's numpy temporaries fault their pages in again (measured: system time equal to user time,
    80 million page faults in 17 tasks, 2-3x the CPU time of the same work in a plain process). Dask's
    periodic housekeeping runs at the rates of :data:`QUIET` while the cluster lives (the workers get the
    same configuration from their nannies).
    """
    import logging

    import dask
    from distributed import LocalCluster

    saved = {k: os.environ.get(k) for k in (*THREADS_ONE, MALLOC_TRIM)}
    os.environ.update(THREADS_ONE)  # the nannies read these at start (they win over Dask's config)
    os.environ.pop(MALLOC_TRIM, None)  # left by an earlier cluster's nannies (they set it in this process)
    pre_spawn = {**dask.config.get("distributed.nanny.pre-spawn-environ", {}), **THREADS_ONE, MALLOC_TRIM: None}
    # (no statistical profiler in the workers either: its thread samples the task's stack every 10 ms, for a
    # dashboard the local cluster does not start)
    with dask.config.set({**QUIET, "distributed.nanny.pre-spawn-environ": pre_spawn}):
        try:
            cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True, host="127.0.0.1",
                                   dashboard_address="127.0.0.1:0", silence_logs=logging.ERROR, env=dict(THREADS_ONE))
        finally:
            for k, v in saved.items():
                if v is None:
                    os.environ.pop(k, None)
                else:
                    os.environ[k] = v
        try:
            yield cluster
        finally:
            with contextlib.suppress(Exception):
                cluster.close(timeout=20)


@contextlib.contextmanager
def sweep_client(client=None, scheduler: str | None = None, workers: int | None = None):
    """The Dask client a sweep runs on: the caller's (left open), one connected to ``scheduler``, or a
    LocalCluster of ``workers`` processes (default: the CPU count)."""
    if client is not None:
        yield client
        return
    _need_dask()
    from distributed import Client

    if scheduler is not None:
        try:
            c = Client(scheduler, timeout="10s")
        except (OSError, TimeoutError) as exc:
            raise BlendoptError(f"--scheduler: cannot reach a Dask scheduler at {scheduler} ({exc})") from None
        except ValueError as exc:
            raise BlendoptError(f"--scheduler: expected an address such as tcp://10.0.0.5:8786, got "
                                f"{scheduler!r} ({exc})") from None
        try:
            yield c
        finally:
            c.close()
        return
    n = workers if workers is not None else (os.cpu_count() or 1)
    with local_cluster(n) as cluster, Client(cluster) as c:
        yield c


def _check_workers(client) -> None:
    """Warn about workers that run several threads or several BLAS/numba threads (tasks fight over cores)."""
    from blendopt.sweep.task import worker_environment

    info = client.scheduler_info(n_workers=-1).get("workers", {})
    try:
        envs = client.run(worker_environment)
    except Exception:  # a worker going away during the call: nothing to check
        envs = {}
    for addr, w in info.items():
        env = dict(envs.get(addr, {}))
        trim = env.pop(MALLOC_TRIM, None)
        bad = [f"{k}={v}" for k, v in env.items() if v != "1"]
        if w.get("nthreads", 1) > 1:
            bad.append(f"{w['nthreads']} threads")
        if bad:
            warnings.warn(f"worker {addr} runs with {', '.join(bad)}: start workers with --nthreads 1 and "
                          f"OPENBLAS_NUM_THREADS=OMP_NUM_THREADS=NUMBA_NUM_THREADS=1 (results do not depend on "
                          f"it; tasks compete for cores)", BlendoptWarning, stacklevel=3)
        if trim is not None:
            warnings.warn(f"worker {addr} runs with {MALLOC_TRIM}={trim} (a Dask nanny's default): the designer "
                          f"then spends 2-3x the CPU time in page faults; start workers with --no-nanny, or set "
                          f"distributed.nanny.pre-spawn-environ.{MALLOC_TRIM} to null in the Dask config",
                          BlendoptWarning, stacklevel=3)


def _cycle_args(spec) -> list:
    """What a task gets for each cycle: a built-in's name (read on the worker) when the cycle is that
    built-in sample for sample, else the Cycle itself (a CSV cycle named like a built-in is sent whole)."""
    from blendopt.cycles import get_cycle
    from blendopt.sweep.spec import cycle_digest

    out = []
    for c in spec.cycles:
        builtin = c.name in BUILTIN_CYCLES and cycle_digest(get_cycle(c.name)) == cycle_digest(c)
        out.append(c.name if builtin else c)
    return out


def _rows_frame(spec, variant, architecture: str, rows: list[dict]):
    import pandas as pd

    head = {"variant": variant.index, **variant.changes}
    if spec.samples:
        head["sample"] = variant.sample
    head["architecture"] = architecture
    return pd.DataFrame([{**head, **r} for r in rows])


def _failed_rows(spec, error: str) -> list[dict]:
    return [{"cycle": c.name, "status": "failed", "error": error} for c in spec.cycles]


class _Progress:
    """Tasks done, running, failed and the ETA on stderr (tqdm), or nothing."""

    def __init__(self, enabled: bool, total: int, initial: int, failed: int) -> None:
        self.failed = failed
        self.running = 0
        self.bar = None
        if enabled:
            from tqdm import tqdm

            self.bar = tqdm(total=total, initial=initial, unit="task", file=sys.stderr, dynamic_ncols=True,
                            desc="sweep", smoothing=0.1)
            self._post()

    def _post(self) -> None:
        if self.bar is not None:
            self.bar.set_postfix_str(f"running {self.running}, failed {self.failed}", refresh=True)

    def done(self, failed: bool) -> None:
        self.failed += int(failed)
        if self.bar is not None:
            self.bar.update(1)
            self._post()

    def running_now(self, n: int) -> None:
        if n >= 0 and n != self.running:
            self.running = n
            self._post()

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()


def _running(client) -> int:
    """Tasks running now: those the workers hold, at most one per worker thread."""
    try:
        threads = client.nthreads()
        return sum(min(len(keys), threads.get(addr, 1)) for addr, keys in client.processing().items())
    except Exception:  # the scheduler busy or a worker leaving: show the last count
        return -1


def run_sweep(spec, client=None, out=None, *, scheduler: str | None = None, workers: int | None = None,
              progress: bool = False, retry_failed: bool = False):
    """Run a sweep: every variant x architecture as one Dask task, results as they finish.

    Parameters
    ----------
    spec : str, Path, dict or SweepSpec
        A sweep spec file, its content, or a spec as read (:func:`blendopt.sweep.spec.read_spec`) [-].
    client : distributed.Client, optional
        Run on this client's cluster (left open). Default: ``scheduler`` or a LocalCluster [-].
    out : str or Path, optional
        The sweep's folder: ``results.parquet``, ``sweep.json``, ``tasks/``; an earlier run of the same
        sweep there is resumed (its finished tasks are not run again). Without it nothing is written [-].
    scheduler : str, optional
        Address of a running Dask scheduler (``tcp://host:8786``) [-].
    workers : int, optional
        Worker processes of the LocalCluster (default: the CPU count) [-].
    progress : bool
        Show tasks done, running, failed and the ETA on stderr [-].
    retry_failed : bool
        Run a resumed sweep's failed tasks again (default: they stay recorded as failed) [-].

    Returns
    -------
    SweepResult
        ``frame`` (a DataFrame, one row per variant x architecture x cycle) and ``to_xarray()`` [-].

    Raises
    ------
    ProblemError
        A bad spec (one line naming the key and the value).
    BlendoptError
        ``out`` holds another sweep, or the scheduler cannot be reached.
    """
    from blendopt.sweep.results import SweepResult
    from blendopt.sweep.spec import SweepSpec, read_spec
    from blendopt.sweep.store import SweepStore, open_store, sweep_document, task_name

    if not isinstance(spec, SweepSpec):
        spec = read_spec(spec)
    _need_dask()
    # the folder is checked (and a run to resume read) now, but written only once the cluster is reached
    store = open_store(out, spec, write=False) if out is not None else SweepStore(None, sweep_document(spec))
    if retry_failed:
        for name in store.failed():
            store.frames.pop(name)
    tasks = [(v, a) for v in spec.variants for a in spec.architectures]
    todo = [(v, a) for v, a in tasks if task_name(v.index, a) not in store.frames]
    ran = 0
    if todo:
        with sweep_client(client, scheduler, workers) as c:
            if out is not None:
                store.write_document()
            _check_workers(c)
            bar = _Progress(progress, len(tasks), len(tasks) - len(todo), len(store.failed()))
            try:
                ran = _collect(c, spec, store, todo, bar)
            finally:
                bar.close()
                if out is not None:
                    store.flush()
    return SweepResult(frame=store.frame(), document=store.document, out=store.out, tasks=len(tasks), ran=ran)


def _collect(c, spec, store, todo, bar) -> int:
    """Submit ``todo`` to the client's cluster and record each task as it finishes; the tasks recorded."""
    from distributed import as_completed

    from blendopt.sweep.store import task_name
    from blendopt.sweep.task import error_text, run_task

    run_id = uuid.uuid4().hex[:8]
    cycles = _cycle_args(spec)
    futures = {}
    for v, a in todo:
        key = f"blendopt-sweep-{task_name(v.index, a)}-{run_id}"
        fut = c.submit(run_task, spec.problem, v.changes, a, cycles, spec.kpis, spec.kind, __version__,
                       spec.bound, key=key, pure=False)
        futures[fut] = (v, a)
    ac = as_completed(list(futures))
    ran, last = 0, 0.0
    while not ac.is_empty():
        batch = ac.next_batch(block=False)
        for fut in batch:
            v, a = futures.pop(fut)
            if fut.status == "finished":
                rows = fut.result()
            else:  # KilledWorker (the task took workers down again and again), cancelled, lost
                exc = fut.exception() if fut.status == "error" else None
                rows = _failed_rows(spec, error_text(exc) if exc is not None else f"task {fut.status}")
            frame = _rows_frame(spec, v, a, rows)
            if store.out is not None:
                store.add(task_name(v.index, a), frame)
            else:
                store.frames[task_name(v.index, a)] = frame
            ran += 1
            bar.done(bool((frame["status"] == "failed").all()))
            fut.release()
        if not batch:
            now = time.monotonic()
            if now - last >= 1.0:
                bar.running_now(_running(c))
                last = now
            time.sleep(0.1)
    bar.running_now(0)
    return ran
