"""Bag kinds: tell a bare MCAP file, a rosbag2 directory, a ROS 1 bag and an sqlite3 file apart.

Package-internal (``io.reader`` is the public API).
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

from fog_drift_compensator.errors import BagReadError
from fog_drift_compensator.io.mcap import _MAGIC


@dataclass
class _Bag:
    path: Path
    kind: str  # 'mcap' (bare file), 'rosbag2' (directory), 'ros1', 'db3'
    mcap_files: list[Path] | None = None  # the fast path applies to these, in order


def _classify(path_like: str | os.PathLike[str]) -> _Bag:
    path = Path(path_like)
    if not path.exists():
        raise BagReadError(f'{path}: no such file or directory')
    if path.is_dir():
        meta = path / 'metadata.yaml'
        if not meta.is_file():
            raise BagReadError(
                f'{path}: a directory but not a rosbag2 bag (no metadata.yaml); pass a rosbag2 '
                f'directory, an .mcap file or a ROS 1 .bag file'
            )
        return _Bag(path, 'rosbag2', _rosbag2_mcap_files(path, meta))
    size = path.stat().st_size
    if size == 0:
        raise BagReadError(f'{path}: empty file (0 bytes)')
    suffix = path.suffix.lower()
    with path.open('rb') as f:
        head = f.read(16)
    if suffix == '.mcap' or head.startswith(_MAGIC):
        if not head.startswith(_MAGIC):
            raise BagReadError(f'{path}: not an MCAP file (bad magic bytes)')
        if suffix != '.mcap':
            raise BagReadError(f'{path}: an MCAP file needs the .mcap extension to be read')
        return _Bag(path, 'mcap', [path])
    if suffix == '.bag':
        if not head.startswith(b'#ROSBAG V2.0'):
            raise BagReadError(f'{path}: not a ROS 1 bag (no "#ROSBAG V2.0" header)')
        return _Bag(path, 'ros1')
    if suffix == '.db3':
        if not head.startswith(b'SQLite format 3'):
            raise BagReadError(f'{path}: not an sqlite3 database')
        return _Bag(path, 'db3')
    if path.name == 'metadata.yaml':
        return _classify(path.parent)
    raise BagReadError(
        f'{path}: unrecognised bag format {suffix or "(no extension)"!r}; expected a rosbag2 '
        f'directory (metadata.yaml), an .mcap file or a ROS 1 .bag file'
    )


def _rosbag2_mcap_files(path: Path, meta: Path) -> list[Path] | None:
    """The MCAP files of an uncompressed rosbag2 MCAP bag (None: use rosbags)."""
    import yaml

    try:
        info = yaml.safe_load(meta.read_text())['rosbag2_bagfile_information']
        if info.get('storage_identifier') != 'mcap':
            return None
        mode = str(info.get('compression_mode', '') or '').lower()
        if mode not in ('', 'none'):
            return None
        files = [path / Path(x).name for x in info['relative_file_paths']]
    except Exception as err:
        raise BagReadError(f'{meta}: invalid rosbag2 metadata ({err})') from err
    if missing := [str(x) for x in files if not x.exists()]:
        raise BagReadError(f'{path}: files listed in metadata.yaml are missing: {missing}')
    return files
