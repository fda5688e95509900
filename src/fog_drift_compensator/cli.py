"""``fogdc``: the command-line front end.

Each subcommand lives in ``fog_drift_compensator.commands.<name>`` and exposes
``add_parser(subparsers)`` (which registers its argparse sub-parser and sets ``func``) and a
``run(args) -> int``; optionally ``STARTUP_IMPORTS``, the heavy modules its ``run`` imports
(imported by :func:`main` with the garbage collector paused, :func:`_startup_imports`).
Errors cross this boundary once: a ``FogDriftError`` (or bad usage) becomes a one-line
``error: ...`` on stderr and a non-zero exit code, never a traceback.
"""

from __future__ import annotations

import argparse
import gc
import importlib
import signal
import sys
import threading
import warnings

from fog_drift_compensator import __version__
from fog_drift_compensator.errors import FogDriftError

#: Subcommands in the order ``--help`` lists them.
COMMANDS = ('demo', 'simulate', 'allan', 'replay', 'convert', 'play', 'diagnose', 'tune')

EXIT_ERROR = 1
EXIT_USAGE = 2


class _Parser(argparse.ArgumentParser):
    """ArgumentParser whose usage errors print one ``error: ...`` line (exit code 2)."""

    def error(self, message: str):  # noqa: D102 - argparse API
        self.print_usage(sys.stderr)
        sys.stderr.write(f'error: {message}\n')
        raise SystemExit(EXIT_USAGE)


def build_parser(only: str | None = None) -> argparse.ArgumentParser:
    """The ``fogdc`` parser with every subcommand, or with ``only`` that one (its module is
    the only one imported: a subcommand's imports cost up to 0.2 s of start-up)."""
    parser = _Parser(
        prog='fogdc',
        description=(
            'Fiber-optic gyroscope drift compensator: simulate FOG recordings, analyse their '
            'noise (Allan deviation), replay bags through the online compensator, convert '
            'recordings and diagnose simulation/recording mismatches. Rates on the wire are '
            'rad/s (REP 103); reports use the FOG convention deg/h.'
        ),
    )
    parser.add_argument('--version', action='version', version=f'%(prog)s {__version__}')
    sub = parser.add_subparsers(dest='command', metavar='COMMAND', parser_class=_Parser)
    for name in (only,) if only in COMMANDS else COMMANDS:
        module_name = f'fog_drift_compensator.commands.{name}'
        try:
            module = importlib.import_module(module_name)
        except ModuleNotFoundError as err:
            if err.name != module_name:
                raise
            continue  # subcommand not part of this build
        module.add_parser(sub)
    return parser


def _show_warning(message, category, filename, lineno, file=None, line=None):
    """Warnings reach the user as one ``warning: ...`` line, never as file:line + source."""
    text = ' '.join(str(message).split())
    (file or sys.stderr).write(f'warning: {text}\n')


def _startup_imports(func) -> None:
    """Import the command's ``STARTUP_IMPORTS`` with the garbage collector paused, then
    freeze what they created out of later collections (``gc.freeze``).

    numpy, numba and the package allocate a few million objects on import; the collector
    traversed the growing heap again and again meanwhile: 0.04-0.06 s of the 0.4-0.45 s
    import of ``fog_drift_compensator.replay`` on the development machine (2026-12-20, five
    runs each). What the imports leave as cyclic garbage is frozen with the rest and stays
    until exit: 101 objects for ``fog_drift_compensator.replay`` (``gc.collect()`` after
    the import with the collector off). Import errors are raised by the command's own
    import as before (here only ``ImportError`` is swallowed, so that the command reports
    it in its own words).
    """
    module = sys.modules.get(getattr(func, '__module__', ''))
    names = [n for n in getattr(module, 'STARTUP_IMPORTS', ()) if n not in sys.modules]
    if not names:  # nothing to import (a second call in one process): nothing to freeze
        return
    was_enabled = gc.isenabled()
    gc.disable()
    try:
        for name in names:
            try:
                importlib.import_module(name)
            except ImportError:
                break
    finally:
        gc.freeze()
        if was_enabled:
            gc.enable()


class Terminated(KeyboardInterrupt):
    """SIGTERM (``timeout``, systemd, ``docker stop``, batch schedulers), raised in the main
    thread like Ctrl-C's KeyboardInterrupt, so that every temp file of an atomic output is
    removed on the way out as it is for Ctrl-C."""


def _on_sigterm(signum, frame) -> None:
    raise Terminated()


def main(argv: list[str] | None = None) -> int:
    warnings.showwarning = _show_warning
    argv = sys.argv[1:] if argv is None else list(argv)
    parser = build_parser(argv[0] if argv else None)
    args = parser.parse_args(argv)
    if not getattr(args, 'func', None):
        parser.print_help(sys.stderr)
        return EXIT_USAGE
    main_thread = threading.current_thread() is threading.main_thread()
    previous = signal.signal(signal.SIGTERM, _on_sigterm) if main_thread else None
    try:
        _startup_imports(args.func)
        return int(args.func(args) or 0)
    except FogDriftError as err:
        sys.stderr.write(f'error: {err}\n')
        return EXIT_ERROR
    except Terminated:
        sys.stderr.write('error: terminated (SIGTERM)\n')
        return 128 + signal.SIGTERM
    except KeyboardInterrupt:
        sys.stderr.write('error: interrupted\n')
        return 130
    except (OSError, MemoryError) as err:
        sys.stderr.write(f'error: {err}\n')
        return EXIT_ERROR
    finally:
        if previous is not None:
            signal.signal(signal.SIGTERM, previous)


def run() -> None:
    """The ``fogdc`` console entry point: :func:`main`, then exit with every object alive
    at that point frozen out of the garbage collector (``gc.freeze``).

    The interpreter's shutdown otherwise runs full collections over every object of numpy,
    numba and llvmlite while it clears the modules: 0.2 s of each ``fogdc`` command on the
    development machine (0.03 s frozen; measured on ``fogdc replay bags/sim_static.mcap``).
    Nothing else changes: the outputs are written and closed before :func:`main` returns,
    and the exit handlers, flushes and module teardown run as usual; only garbage in
    reference cycles at exit is left to the operating system. ``tests/test_cli.py`` runs
    the entry point.
    """
    rc = main()
    gc.freeze()
    sys.exit(rc)


if __name__ == '__main__':
    run()
