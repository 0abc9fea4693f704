"""Independent tasks run in this process, in a local process pool, or as Ray tasks on a cluster.

:func:`run_tasks` is the one fan-out of the sweeps (``swarm-env reproduce``'s claims and runs,
``swarm-env evaluate``'s episodes). Every task is a module-level function of picklable arguments
whose result depends on them alone (each run is seeded), so the results, returned in task order,
are the same wherever the tasks ran.

Ray is imported inside :func:`run_tasks` only when a Ray address is given: ``import baselines``
never loads it, and it is needed only with the ``ray`` extra. On a cluster every node needs this
package installed in the same environment (the workers import the task functions by name).
"""

from __future__ import annotations

import sys
import time
from collections.abc import Callable, Sequence
from typing import Any, TextIO, TypeVar

R = TypeVar("R")

LOCAL_RAY = "local"
"""``--ray-address local``: start a new Ray instance on this machine (``ray.init(address="local")``,
which, unlike a bare ``ray.init()``, never joins a cluster that ``RAY_ADDRESS`` or ``ray start``
point to)."""
RAY_INSTALL_HINT = 'pip install "torch==2.13.0" -e ".[train,ray]"'


class Progress:
    """A tqdm bar when tqdm is importable, else one line per finished task on ``stream``.

    Args:
        total: tasks to come.
        enabled: ``False`` prints nothing.
        stream: where progress goes (stderr by default, keeping stdout for results).
        desc: the bar's label.
    """

    def __init__(
        self,
        total: int,
        *,
        enabled: bool = True,
        stream: TextIO | None = None,
        desc: str = "reproduce",
    ) -> None:
        self.total = total
        self.done = 0
        self.enabled = enabled
        self.stream = sys.stderr if stream is None else stream
        self._start = time.perf_counter()
        self._bar: Any = None
        if enabled:
            try:
                from tqdm import tqdm
            except ImportError:
                self._bar = None
            else:
                self._bar = tqdm(total=total, desc=desc, unit="task", file=self.stream)

    def advance(self, label: str) -> None:
        """Mark one task (``label``) finished."""
        self.done += 1
        if not self.enabled:
            return
        if self._bar is not None:
            self._bar.set_postfix_str(label, refresh=False)
            self._bar.update()
            return
        elapsed = time.perf_counter() - self._start
        print(f"[{self.done}/{self.total}] {label} ({elapsed:.0f} s)", file=self.stream, flush=True)

    def close(self) -> None:
        """Close the bar, if one is drawn."""
        if self._bar is not None:
            self._bar.close()


def _call(job: tuple[Callable[..., R], tuple[Any, ...]]) -> R:
    fn, args = job
    return fn(*args)


def run_tasks(
    fn: Callable[..., R],
    tasks: Sequence[tuple[Any, ...]],
    *,
    workers: int = 1,
    ray_address: str | None = None,
    on_done: Callable[[int, R], None] | None = None,
) -> list[R]:
    """``[fn(*task) for task in tasks]``, computed here, in a process pool or on Ray.

    Args:
        fn: a module-level function (workers import it by name).
        tasks: the argument tuples, one per task.
        workers: processes of the local pool when ``ray_address`` is None (1: this process).
        ray_address: ``auto`` or ``HOST:PORT`` to join a Ray cluster, :data:`LOCAL_RAY` to start
            Ray here; an already initialised Ray is used as it is. Each task is one Ray task.
        on_done: called with (task index, result) as each task finishes, in finishing order.

    Returns:
        The results in task order.
    """
    if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
        raise ValueError(f"workers must be an int >= 1, got {workers!r}")
    results: list[Any] = [None] * len(tasks)

    def finish(index: int, result: Any) -> None:
        results[index] = result
        if on_done is not None:
            on_done(index, result)

    if ray_address is not None:
        _run_on_ray(fn, tasks, ray_address, finish)
    elif workers == 1 or len(tasks) <= 1:
        for k, task in enumerate(tasks):
            finish(k, fn(*task))
    else:
        with process_context().Pool(min(workers, len(tasks))) as pool:
            for k, result in enumerate(pool.imap(_call, [(fn, t) for t in tasks])):
                finish(k, result)
    return results


def process_context() -> Any:
    """The multiprocessing context of a local pool: ``forkserver`` once torch is loaded, else
    the platform's default.

    A child forked from a process whose torch has started its OpenMP thread pool (loading a
    checkpoint does) hangs at its first parallel torch op, e.g. the weight initialisation of the
    next policy it builds; a forkserver's children fork from a clean server process instead.
    Without torch, forking is safe and the cheapest start.
    """
    import multiprocessing
    import sys

    return multiprocessing.get_context("forkserver" if "torch" in sys.modules else None)


def connect_ray(address: str) -> Any:
    """The ``ray`` module, initialised on ``address`` (see :func:`run_tasks`).

    Raises:
        ValueError: Ray is not installed (with the install command).
    """
    try:
        import ray
    except ImportError as err:
        raise ValueError(
            f"--ray-address needs Ray, which is not installed: {RAY_INSTALL_HINT}"
        ) from err
    if not ray.is_initialized():
        if address == LOCAL_RAY:
            ray.init(address=LOCAL_RAY, include_dashboard=False, log_to_driver=False)
        else:
            ray.init(address=address, log_to_driver=False)
    return ray


def _run_on_ray(
    fn: Callable[..., Any],
    tasks: Sequence[tuple[Any, ...]],
    address: str,
    finish: Callable[[int, Any], None],
) -> None:
    ray = connect_ray(address)
    remote = ray.remote(num_cpus=1)(fn)
    pending = {remote.remote(*task): k for k, task in enumerate(tasks)}
    while pending:
        ready, _ = ray.wait(list(pending), num_returns=1)
        for ref in ready:
            finish(pending.pop(ref), ray.get(ref))
