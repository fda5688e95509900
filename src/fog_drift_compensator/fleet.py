"""Map one single-bag function over many bags: local processes or a Dask cluster.

``executor(jobs, scheduler)`` gives an object with ``submit(fn, *args) -> future`` (futures
with ``done()`` / ``result()``): in-process for ``jobs == 1``, a process pool of ``jobs``
workers (spawned; they ignore SIGINT so Ctrl-C lets running work finish), or a
``distributed.Client`` connected to ``scheduler`` (``tcp://host:8786``). ``map_bags`` runs
a function over bags and turns an exception into that bag's ``error: ...`` row;
``write_summary`` writes the one table (CSV and Markdown) with a row per bag.
"""

from __future__ import annotations

import csv
import io
import os
import signal
import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from fog_drift_compensator.errors import ConfigError

__all__ = ['FleetRow', 'executor', 'expand_bags', 'map_bags', 'wait_any', 'write_summary']

BAG_SUFFIXES = ('.mcap', '.bag', '.db3', '.mat')


def expand_bags(paths: Iterable[str], suffixes: tuple = BAG_SUFFIXES,
                must_exist: bool = True) -> list[str]:
    """Bags named or found in directories (sorted; a rosbag2 directory is one bag).

    A directory with ``metadata.yaml`` is a rosbag2 bag; any other directory contributes
    its files ending in ``suffixes`` and its rosbag2 sub-directories (one level). A missing
    path is an error, or (``must_exist=False``) kept for the command to report in its row.
    """
    out: list[str] = []
    for p in map(Path, paths):
        if p.is_dir() and not (p / 'metadata.yaml').exists():
            found = sorted(str(c) for c in p.iterdir()
                           if (c.is_file() and c.suffix in suffixes)
                           or (c.is_dir() and (c / 'metadata.yaml').exists()))
            if not found:
                raise ConfigError(f'{str(p)!r}: no bag in this directory')
            out.extend(found)
        elif p.exists() or not must_exist:
            out.append(str(p))
        else:
            raise ConfigError(f'{str(p)!r}: no such bag or directory')
    dup = {b for b in out if out.count(b) > 1}
    if dup:
        raise ConfigError(f'bag given twice: {", ".join(sorted(dup))}')
    return out


class _Done:
    """A finished in-process 'future'."""

    def __init__(self, fn, args):
        try:
            self._value, self._err = fn(*args), None
        except Exception as err:  # noqa: BLE001 - handed back through result()
            self._value, self._err = None, err

    def done(self) -> bool:
        return True

    def result(self):
        if self._err is not None:
            raise self._err
        return self._value


class _InProcess:
    def submit(self, fn, *args):
        return _Done(fn, args)

    def close(self) -> None:
        pass


def _ignore_sigint() -> None:
    signal.signal(signal.SIGINT, signal.SIG_IGN)


class _Pool:
    def __init__(self, jobs: int):
        import multiprocessing as mp
        from concurrent.futures import ProcessPoolExecutor

        self._ex = ProcessPoolExecutor(jobs, mp_context=mp.get_context('spawn'),
                                       initializer=_ignore_sigint)

    def submit(self, fn, *args):
        return self._ex.submit(fn, *args)

    def close(self) -> None:
        self._ex.shutdown(wait=True, cancel_futures=True)


class _Dask:
    def __init__(self, address: str):
        try:
            from distributed import Client
        except ImportError as err:
            raise ConfigError("--scheduler needs Dask: pip install 'dask[distributed]'") from err
        try:
            self._client = Client(address, timeout=30)
        except OSError as err:
            raise ConfigError(f'cannot reach the Dask scheduler {address}: {err}') from err

    def submit(self, fn, *args):
        return self._client.submit(fn, *args, pure=False)

    def close(self) -> None:
        self._client.close()


def executor(jobs: int = 1, scheduler: str | None = None):
    """Where work runs: Dask at ``scheduler``, else ``jobs`` local processes (1: here)."""
    if scheduler:
        return _Dask(scheduler)
    if jobs < 1:
        raise ConfigError(f'--jobs must be >= 1, got {jobs}')
    return _InProcess() if jobs == 1 else _Pool(jobs)


def wait_any(futures: Iterable[Any], poll_s: float = 0.05) -> list[Any]:
    """Block until at least one future is done; return the done ones."""
    futures = list(futures)
    while True:
        done = [f for f in futures if f.done()]
        if done or not futures:
            return done
        time.sleep(poll_s)


@dataclass
class FleetRow:
    """One bag's outcome: ``values`` (column -> value) or ``error``."""

    bag: str
    values: dict = field(default_factory=dict)
    error: str | None = None


def _error_text(err: BaseException) -> str:
    return ' '.join(str(err).split()) or type(err).__name__


def map_bags(fn: Callable[..., dict], bags: list[str], *args, jobs: int = 1,
             scheduler: str | None = None,
             on_row: Callable[[FleetRow], None] | None = None) -> list[FleetRow]:
    """``fn(bag, *args) -> {column: value}`` over every bag, in parallel; rows in bag order.

    An exception in one bag becomes its row's ``error`` (the others go on).
    """
    ex = executor(jobs, scheduler)
    rows: dict[str, FleetRow] = {}
    try:
        pending = {ex.submit(fn, b, *args): b for b in bags}
        while pending:
            for f in wait_any(pending):
                b = pending.pop(f)
                try:
                    row = FleetRow(b, dict(f.result() or {}))
                except Exception as err:  # noqa: BLE001 - one bad bag, the others go on
                    row = FleetRow(b, error=_error_text(err))
                rows[b] = row
                if on_row is not None:
                    on_row(row)
    finally:
        ex.close()
    return [rows[b] for b in bags]


def _fmt(v: Any) -> str:
    if isinstance(v, float):
        return f'{v:.4g}'
    if isinstance(v, (list, tuple)):
        return ' '.join(_fmt(x) for x in v)
    return '' if v is None else str(v)


def summary_text(rows: list[FleetRow]) -> tuple[str, str]:
    """(CSV, Markdown) of the rows: bag, status, every value column, the warnings last
    (whichever bag comes first: a bag without truth has fewer columns)."""
    cols: list[str] = []
    for r in rows:
        cols.extend(c for c in r.values if c not in cols)
    cols = [c for c in cols if c != 'warnings'] + (['warnings'] if 'warnings' in cols else [])
    head = ['bag', 'status', *cols]
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator='\n')
    w.writerow(head)
    md = ['| ' + ' | '.join(head) + ' |', '|' + '---|' * len(head)]
    for r in rows:
        cells = [r.bag, f'error: {r.error}' if r.error else 'ok',
                 *(_fmt(r.values.get(c)) for c in cols)]
        w.writerow(cells)
        md.append('| ' + ' | '.join(c.replace('|', '\\|') for c in cells) + ' |')
    return buf.getvalue(), '\n'.join(md) + '\n'


def write_summary(rows: list[FleetRow], out_dir: str | os.PathLike[str],
                  stem: str = 'summary') -> tuple[Path, Path]:
    """Write ``<stem>.csv`` and ``<stem>.md`` (atomically) into ``out_dir``."""
    from fog_drift_compensator.fileio import atomic_write_text

    d = Path(out_dir)
    d.mkdir(parents=True, exist_ok=True)
    c, m = summary_text(rows)
    return (atomic_write_text(d / f'{stem}.csv', c, 'summary'),
            atomic_write_text(d / f'{stem}.md', m, 'summary'))


def out_name(bag: str, bags: list[str]) -> str:
    """A per-bag output name: the bag's stem, made unique among ``bags``."""
    stems = [Path(b.rstrip('/')).stem for b in bags]
    s = Path(bag.rstrip('/')).stem
    return s if stems.count(s) == 1 else f'{s}_{bags.index(bag)}'


# ------------------------------------------------------------------ commands over bags
def add_fleet_arguments(p) -> None:
    """``--out-dir``, ``--jobs``, ``--scheduler`` of a command that takes many bags."""
    p.add_argument('--out-dir', metavar='DIR',
                   help='several bags or a directory: one output per bag here and '
                        'summary.csv / summary.md with a row per bag')
    p.add_argument('--jobs', type=int, default=1,
                   help='bags processed in parallel by local processes (default 1)')
    p.add_argument('--scheduler', metavar='ADDRESS',
                   help='Dask distributed scheduler (tcp://host:8786) instead of --jobs')


def is_fleet(paths: list[str], out_dir: str | None) -> bool:
    """Many-bag mode: ``--out-dir`` given, several paths, or a directory of bags."""
    if out_dir is not None or len(paths) != 1:
        return True
    p = Path(paths[0])
    return p.is_dir() and not (p / 'metadata.yaml').exists()


def dispatch(args, module: str, bag_attr: str,
             outputs: Callable[[Path, str], dict],
             summarise: Callable[[Path, str], dict], *,
             run_one: Callable[[Any], int],
             refuse: tuple[str, ...] = (), required: tuple[str, ...] = ()) -> int:
    """Entry of a command that takes one bag or many (``getattr(args, bag_attr)``).

    Many bags (:func:`is_fleet`): :func:`run_fleet`. One bag: ``args`` gets the single path,
    the options in ``required`` (single-bag outputs, e.g. ``json``) are checked, then
    ``run_one(args)``.
    """
    import sys

    paths = getattr(args, bag_attr)
    if isinstance(paths, list):
        if is_fleet(paths, args.out_dir):
            return run_fleet(args, module, bag_attr, outputs, summarise, refuse=refuse)
        setattr(args, bag_attr, paths[0])
    for opt in required:
        if getattr(args, opt, None) is None:
            sys.stderr.write(f'error: the following arguments are required: '
                             f'--{opt.replace("_", "-")}\n')
            return 2
    return run_one(args)


def run_command(bag: str, module: str, base: dict, overrides: dict) -> dict:
    """Run ``commands.<module>.run`` on one bag (in a worker); its stdout/stderr captured.

    Returns ``{'warnings': ...}``; an error of the command is raised with its message.
    """
    import argparse
    import contextlib
    import importlib
    import warnings

    mod = importlib.import_module(f'fog_drift_compensator.commands.{module}')
    ns = argparse.Namespace(**{**base, **overrides.get(bag, {})})
    out, err = io.StringIO(), io.StringIO()
    with warnings.catch_warnings(record=True) as caught, contextlib.redirect_stdout(out), \
            contextlib.redirect_stderr(err):
        warnings.simplefilter('always')
        rc = mod.run(ns)
    notes = [' '.join(str(w.message).split()) for w in caught]
    notes += [ln[len('warning: '):] for ln in err.getvalue().splitlines()
              if ln.startswith('warning: ')]
    if rc:
        raise RuntimeError(f'exit code {rc}: {err.getvalue().strip()[-300:]}')
    return {'warnings': '; '.join(dict.fromkeys(notes))}


def run_fleet(args, module: str, bag_attr: str,
              outputs: Callable[[Path, str], dict],
              summarise: Callable[[Path, str], dict],
              refuse: tuple[str, ...] = ()) -> int:
    """A single-bag command over every bag of ``getattr(args, bag_attr)``.

    ``outputs(out_dir, name)`` gives the per-bag output options, ``summarise(out_dir,
    name)`` the summary columns read back from them; options in ``refuse`` (single-output
    paths) are refused in this mode. Exit code 1 if any bag failed.
    """
    import sys

    if args.out_dir is None:
        raise ConfigError('several bags: give --out-dir DIR for the per-bag outputs')
    for opt in refuse:
        if getattr(args, opt, None):
            raise ConfigError(f'--{opt.replace("_", "-")} names one output: with several '
                              'bags every output goes under --out-dir')
    bags = expand_bags(getattr(args, bag_attr), must_exist=False)
    out_dir = Path(args.out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    base = {k: v for k, v in vars(args).items()
            if k not in ('func', 'out_dir', 'jobs', 'scheduler') and not callable(v)}
    names = {b: out_name(b, bags) for b in bags}
    overrides = {b: {bag_attr: b, **outputs(out_dir, names[b])} for b in bags}
    done = 0

    def report(row: FleetRow) -> None:
        nonlocal done
        done += 1
        sys.stderr.write(f'bag {done} of {len(bags)}: {row.bag}: '
                         + (f'error: {row.error}' if row.error else 'ok') + '\n')

    rows = map_bags(run_command, bags, module, base, overrides, jobs=args.jobs,
                    scheduler=args.scheduler, on_row=report)
    for r in rows:
        if r.error is None:
            try:
                r.values = {'output': names[r.bag], **summarise(out_dir, names[r.bag]),
                            **r.values}
            except (OSError, ValueError, KeyError) as err:
                r.error = f'cannot read the output back: {err}'
    csv_path, md_path = write_summary(rows, out_dir)
    print(md_path.read_text(), end='')
    bad = sum(r.error is not None for r in rows)
    print(f'{len(rows) - bad} of {len(rows)} bags ok -> {csv_path}, {md_path}')
    return 1 if bad else 0
