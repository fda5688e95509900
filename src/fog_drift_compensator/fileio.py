"""Atomic output files and strict JSON: nothing half-written is ever left under the final name.

Every file the project writes goes through :func:`atomic_path` (a temp file in the same
directory, ``os.replace`` onto the final name on success, the temp removed on failure, the
usual mode 0666 & ~umask) — directly, or through :func:`atomic_write_text`,
:func:`atomic_write_bytes` and :func:`write_json`. JSON is strict (RFC 8259: no NaN or
Infinity): :func:`to_json_safe` maps non-finite numbers to ``null`` and numpy scalars and
arrays to Python numbers and lists.
"""

from __future__ import annotations

import json
import math
import os
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import numpy as np

from fog_drift_compensator.errors import ConfigError, FogDriftError

__all__ = [
    'atomic_path',
    'atomic_write_bytes',
    'atomic_write_text',
    'check_writable',
    'read_yaml',
    'refuse_overwriting_inputs',
    'to_json_safe',
    'to_plain',
    'umask_mode',
    'write_json',
    'yaml_problem',
]


def umask_mode() -> int:
    """Mode of a normal new file: 0666 & ~umask (``mkstemp`` alone would leave 0600)."""
    umask = os.umask(0)
    os.umask(umask)
    return 0o666 & ~umask


@contextmanager
def atomic_path(path: str | os.PathLike[str], what: str = 'output',
                error: type[FogDriftError] = ConfigError) -> Iterator[Path]:
    """Yield a temp path beside ``path``; on a clean exit it replaces ``path`` atomically.

    The temp file exists (empty) when the block starts; the block writes it by name (e.g.
    ``fig.savefig(tmp)``, ``open(tmp, 'wb')``). On success it gets mode 0666 & ~umask and
    is moved onto ``path`` with ``os.replace``; on any exception it is removed and the
    exception propagates. A missing directory or a failing ``mkstemp`` / ``os.replace``
    raises ``error`` (a :class:`FogDriftError` subclass) naming ``what``.
    """
    path = Path(path)
    directory = path.parent if str(path.parent) else Path('.')
    if not directory.is_dir():
        raise error(f'{what} directory {directory} does not exist')
    try:
        fd, name = tempfile.mkstemp(prefix='.' + path.name + '.', suffix='.tmp', dir=directory)
    except OSError as err:
        raise error(f'cannot write {what} {str(path)!r}: {err.strerror}') from err
    os.close(fd)
    tmp = Path(name)
    try:
        yield tmp
        os.chmod(tmp, umask_mode())
        try:
            os.replace(tmp, path)
        except OSError as err:
            raise error(f'cannot write {what} {str(path)!r}: {err.strerror}') from err
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


def check_writable(outputs: dict[str, str | os.PathLike[str] | None],
                   dirs: dict[str, str | os.PathLike[str] | None] | None = None) -> None:
    """Raise ConfigError when one of the outputs could not be written, before any work.

    ``outputs`` maps an option name (for the message) to a file path, ``dirs`` to an output
    directory the command creates (``--report DIR``); None: not given. A file must not be a
    directory, and its directory must exist and take a new file; an output directory must
    take a new file, or its nearest existing parent must (a temp file is made and removed
    there). A command with several outputs then fails before it writes the first, not
    after a long run or with the others left behind.
    """
    def probe(option: str, shown: Path, directory: Path) -> None:
        try:
            fd, name = tempfile.mkstemp(prefix='.fogdc.', suffix='.tmp', dir=directory)
        except OSError as err:
            raise ConfigError(f'cannot write {option} {str(shown)!r}: {err.strerror}') from err
        os.close(fd)
        os.unlink(name)

    for option, out in outputs.items():
        if out is None:
            continue
        path = Path(out)
        if path.is_dir():
            raise ConfigError(f'{option} {str(path)!r} is a directory, not a file')
        directory = path.parent if str(path.parent) else Path('.')
        if not directory.is_dir():
            raise ConfigError(f'{option} directory {directory} does not exist')
        probe(option, path, directory)
    for option, out in (dirs or {}).items():
        if out is None:
            continue
        path = Path(out)
        if path.exists() and not path.is_dir():
            raise ConfigError(f'{option} {str(path)!r} exists and is not a directory')
        existing = path
        while not existing.exists() and existing != existing.parent:
            existing = existing.parent
        if not existing.is_dir():
            raise ConfigError(f'{option} {str(path)!r}: {existing} is not a directory')
        probe(option, path, existing)


def refuse_overwriting_inputs(outputs: dict[str, str | os.PathLike[str] | None],
                              inputs: list[str | os.PathLike[str] | None]) -> None:
    """Raise ConfigError when an output would replace one of the command's inputs.

    ``outputs`` maps an option name (for the message) to its path (None: not given);
    ``inputs`` are the files and directories (a rosbag2 directory) the command reads. An
    output that is an input file (the same file by any name: a relative path, a symlink, a
    hard link) or an existing file inside an input directory is refused before anything
    is read: the atomic rename at the end would otherwise put the result in place of the
    recording.
    """
    ins = [Path(p) for p in inputs if p is not None and os.path.exists(p)]
    for option, out in outputs.items():
        if out is None or not os.path.exists(out):
            continue
        o = Path(out)
        for src in ins:
            inside = src.is_dir() and o.resolve().is_relative_to(src.resolve())
            if inside or os.path.samefile(o, src):
                what = f'a file of the input {src}' if inside else f'the input {src}'
                raise ConfigError(f'{option} {str(o)!r} is {what}; writing it would '
                                  'replace that input: choose another output path')


def atomic_write_bytes(path: str | os.PathLike[str], data: bytes, what: str = 'output') -> Path:
    """Write ``data`` to ``path`` atomically (:func:`atomic_path`); return the path."""
    with atomic_path(path, what) as tmp:
        tmp.write_bytes(data)
    return Path(path)


def atomic_write_text(path: str | os.PathLike[str], text: str, what: str = 'output') -> Path:
    """Write ``text`` (UTF-8) to ``path`` atomically (:func:`atomic_path`); return the path.

    A missing directory raises ConfigError naming ``what``; on any failure the temp file is
    removed.
    """
    return atomic_write_bytes(path, text.encode('utf-8'), what)


def to_plain(obj: Any, nonfinite_as_none: bool = False) -> Any:
    """``obj`` as plain Python: numpy scalars become ``int`` / ``float`` / ``bool``; numpy
    arrays, tuples and lists become lists; dict keys become ``str``; with
    ``nonfinite_as_none`` NaN and ±inf become None. Other values are returned unchanged.

    Plain data is what YAML (``yaml.safe_dump``; NaN stays ``.nan``) and JSON need.
    """
    if isinstance(obj, bool | np.bool_):
        return bool(obj)
    if isinstance(obj, float | np.floating):
        v = float(obj)
        return None if nonfinite_as_none and not math.isfinite(v) else v
    if isinstance(obj, int | np.integer):
        return int(obj)
    if isinstance(obj, dict):
        return {str(k): to_plain(v, nonfinite_as_none) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [to_plain(v, nonfinite_as_none) for v in obj]
    if isinstance(obj, np.ndarray):
        return to_plain(obj.tolist(), nonfinite_as_none)
    if isinstance(obj, np.generic):
        return to_plain(obj.item(), nonfinite_as_none)
    return obj


def to_json_safe(obj: Any) -> Any:
    """``obj`` with every value strict-JSON serialisable (RFC 8259: no NaN / Infinity).

    :func:`to_plain` with non-finite floats (NaN, ±inf) as None.
    """
    return to_plain(obj, nonfinite_as_none=True)


def write_json(path: str | os.PathLike[str], obj: Any, indent: int | None = 1,
               what: str = 'output') -> Path:
    """Write ``to_json_safe(obj)`` as strict JSON (plus a final newline) atomically."""
    text = json.dumps(to_json_safe(obj), indent=indent, allow_nan=False) + '\n'
    return atomic_write_text(path, text, what)


def yaml_problem(err: Exception) -> str:
    """One line for a YAML parser error: ``invalid YAML at line L, column C: <problem>``
    (1-based, the parser's context appended in parentheses), instead of the parser's
    multi-line text with its caret block."""
    mark = getattr(err, 'problem_mark', None)
    problem = getattr(err, 'problem', None) or ' '.join(str(err).split())
    where = f' at line {mark.line + 1}, column {mark.column + 1}' if mark is not None else ''
    out = f'invalid YAML{where}: {problem}'
    context, cmark = getattr(err, 'context', None), getattr(err, 'context_mark', None)
    if context:
        at = (f' at line {cmark.line + 1}, column {cmark.column + 1}'
              if cmark is not None and cmark != mark else '')
        out += f' ({context}{at})'
    return out


def read_yaml(path: str | os.PathLike[str], what: str) -> Any:
    """A YAML file loaded with ``yaml.safe_load``; ConfigError naming ``what`` and the path
    in one line when it cannot be read, is not UTF-8 or is not valid YAML."""
    import yaml

    p = Path(path)
    try:
        text = p.read_text(encoding='utf-8')
    except OSError as err:
        raise ConfigError(f'cannot read {what} {str(p)!r}: {err.strerror}') from err
    except UnicodeDecodeError as err:
        raise ConfigError(f'{what} {str(p)!r} is not UTF-8 text (byte {err.start})') from err
    try:
        return yaml.safe_load(text)
    except yaml.YAMLError as err:
        raise ConfigError(f'{what} {str(p)!r}: {yaml_problem(err)}') from err
