"""Running a campaign's trials: in this process (``workers = 0``), on a local Dask cluster bound
to 127.0.0.1 (``workers = K``: K processes, one thread each), or on an existing Dask cluster
(``scheduler = "tcp://HOST:PORT"``, e.g. ``dask scheduler`` and ``dask worker`` on a lab's
machines). Each finished trial's record is written at once, so the campaign can stop anywhere
and resume; a worker that dies mid-trial has its trial run again by Dask on another worker.
"""

from __future__ import annotations

import logging
import math
import sys
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any, TextIO

from uamkit.campaign.families import FAMILIES, describe, describe_rules
from uamkit.campaign.report import write_report
from uamkit.campaign.spec import CampaignSpec
from uamkit.campaign.stats import summarize
from uamkit.campaign.store import CampaignStore
from uamkit.campaign.trial import run_trial
from uamkit.errors import UamkitError
from uamkit.io import provenance, write_json_atomic

Progress = Callable[[int, int, int], None]  # (done, total, successes)


@dataclass(frozen=True)
class CampaignResult:
    """What a finished campaign wrote and found."""

    out: Path
    summary: dict[str, Any]
    ran: int  # trials run by this call (the rest were done before)
    wall_s: float


def _worker_setup() -> None:  # pragma: no cover - runs in the workers
    import os

    os.environ.setdefault("MUJOCO_GL", "egl")


def warm_up() -> bool:
    """Import the planner and the simulator (and their compiled kernels) on a worker."""
    _worker_setup()
    import uamkit.pipeline
    import uamkit.sim.run  # noqa: F401

    return True


@contextmanager
def dask_client(workers: int, scheduler: str | None) -> Iterator[Any]:
    """A Dask client: of an existing scheduler, or of a local cluster on 127.0.0.1."""
    from distributed import Client, LocalCluster

    if scheduler is not None:
        try:
            client = Client(scheduler, timeout=30)
        except OSError as exc:
            raise UamkitError(f"--scheduler {scheduler}: cannot connect ({exc})") from None
        try:
            yield client
        finally:
            client.close()
        return
    cluster = LocalCluster(
        n_workers=workers,
        threads_per_worker=1,
        processes=True,
        host="127.0.0.1",
        dashboard_address=None,
        silence_logs=logging.ERROR,
    )
    client = Client(cluster)
    try:
        yield client
    finally:
        client.close()
        cluster.close()


def _serial(spec: CampaignSpec, todo: list[int]) -> Iterator[dict[str, Any]]:
    for t in todo:
        yield run_trial(spec.doc, t)


def _distributed(client: Any, spec: CampaignSpec, todo: list[int]) -> Iterator[dict[str, Any]]:
    from distributed import as_completed

    client.run(warm_up)
    futures = [
        client.submit(
            run_trial, spec.doc, t, key=f"uamkit-trial-{spec.fingerprint}-{t}", pure=False
        )
        for t in todo
    ]
    try:
        for fut in as_completed(futures):
            yield fut.result()
    finally:
        for fut in futures:
            fut.cancel()


def run_campaign(
    spec: CampaignSpec,
    out: str | Path,
    *,
    workers: int = 2,
    scheduler: str | None = None,
    progress: Progress | None = None,
) -> CampaignResult:
    """Run the trials ``out`` does not hold yet, then write the tables, the failures and the
    report from every record."""
    store = CampaignStore(out, spec)
    made_with = provenance()  # as it starts: what the workers load (a commit made meanwhile is not)
    todo = store.missing()
    done = spec.trials - len(todo)
    successes = sum(1 for r in store.rows() if r["success"])
    t0 = time.perf_counter()
    say = progress or (lambda *_: None)
    say(done, spec.trials, successes)
    if todo:
        if workers == 0 and scheduler is None:
            rows = _serial(spec, todo)
            for row in rows:
                store.write(row)
                done, successes = done + 1, successes + bool(row["success"])
                say(done, spec.trials, successes)
        else:
            with dask_client(workers, scheduler) as client:
                for row in _distributed(client, spec, todo):
                    store.write(row)
                    done, successes = done + 1, successes + bool(row["success"])
                    say(done, spec.trials, successes)
    wall = time.perf_counter() - t0
    summary = finish(store, made_with)
    return CampaignResult(store.out, summary, len(todo), wall)


def finish(store: CampaignStore, made_with: dict[str, Any] | None = None) -> dict[str, Any]:
    """``trials.parquet``, ``failures/``, ``campaign.json`` and ``report.html`` from the records;
    ``made_with``: what ran them (default: :func:`uamkit.io.provenance` now)."""
    spec = store.spec
    rows = store.rows()
    store.write_parquet(rows)
    failures = store.write_failures(rows)
    dropped = store.write_out_of_reach(rows)
    summary = {
        "campaign": spec.name,
        "mode": spec.mode,
        "seed": spec.seed,
        "family": spec.family,
        "fingerprint": spec.fingerprint,
        "made_with": made_with or provenance(),
        **summarize(rows, spec.mode),
        "ranges": describe(FAMILIES[spec.family]) if spec.family else None,
        "rules": describe_rules(FAMILIES[spec.family]) if spec.family else None,
        "vary": [{"path": d.path, "kind": d.kind, "args": list(d.args)} for d in spec.vary],
        "failure_files": [str(p.relative_to(store.out)) for p in failures],
        "out_of_reach_files": [str(p.relative_to(store.out)) for p in dropped],
    }
    write_json_atomic(store.out / "campaign.json", summary)
    write_report(store.out, spec, rows, summary)
    return summary


LINE_EVERY_S = 30.0  # without a terminal: a progress line at most this often


def line_progress(
    stream: TextIO,
    every_s: float = LINE_EVERY_S,
    clock: Callable[[], float] = time.monotonic,
) -> Progress:
    """Progress as plain lines (for a log file, CI or ``nohup``): trials done, success so far,
    elapsed and ETA, at most every ``every_s`` seconds and when the last trial is in."""
    start = clock()
    last = -math.inf
    had: int | None = None  # trials a resumed campaign already had

    def update(done: int, total: int, successes: int) -> None:
        nonlocal last, had
        now = clock()
        if had is None:
            had = done
        if now - last < every_s and done < total:
            return
        last = now
        ran = done - had
        elapsed = now - start
        rate = f"{100 * successes / done:.1f} %" if done else "-"
        eta = (
            f", ETA {_minutes(elapsed / ran * (total - done))}" if ran > 0 and done < total else ""
        )
        print(
            f"trials {done}/{total}, success {rate}, {_minutes(elapsed)} so far{eta}",
            file=stream,
            flush=True,
        )

    return update


def _minutes(seconds: float) -> str:
    m, s = divmod(round(seconds), 60)
    return f"{m} min {s:02d} s" if m else f"{s} s"


def terminal_progress() -> tuple[Progress, Callable[[], None]]:
    """A progress bar (trials done, success so far, ETA) on a terminal; plain lines every
    :data:`LINE_EVERY_S` otherwise (:func:`line_progress`)."""
    if not sys.stderr.isatty():
        return line_progress(sys.stderr), (lambda: None)
    from rich.console import Console
    from rich.progress import (
        BarColumn,
        MofNCompleteColumn,
        Progress,
        TextColumn,
        TimeRemainingColumn,
    )

    bar = Progress(
        TextColumn("trials"),
        BarColumn(),
        MofNCompleteColumn(),
        TextColumn("success {task.fields[rate]}"),
        TextColumn("ETA"),
        TimeRemainingColumn(),
        console=Console(stderr=True),
    )
    task = bar.add_task("trials", total=None, rate="-")
    bar.start()

    def update(done: int, total: int, successes: int) -> None:
        rate = f"{100 * successes / done:.0f} %" if done else "-"
        bar.update(task, completed=done, total=total, rate=rate)

    return update, bar.stop
