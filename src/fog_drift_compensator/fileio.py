"""Atomic output files: nothing half-written is ever left under the final name."""

from __future__ import annotations

import os
import tempfile
from pathlib import Path

from fog_drift_compensator.errors import ConfigError


def atomic_write_text(path, text: str, what: str = 'output') -> Path:
    """Write ``text`` to ``path`` through a temp file in the same directory + os.replace.

    The file gets the usual mode (0666 & ~umask; mkstemp would leave 0600). A missing
    directory raises ConfigError naming ``what``; on any failure the temp file is removed.
    """
    path = Path(path)
    directory = path.parent if str(path.parent) else Path('.')
    if not directory.is_dir():
        raise ConfigError(f'{what} directory {directory} does not exist')
    fd, tmp = tempfile.mkstemp(prefix='.' + path.name, suffix='.tmp', dir=directory)
    try:
        with os.fdopen(fd, 'w') as fh:
            fh.write(text)
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise
    return path
