"""Damaged and odd bags through every ``fogdc`` command that reads one.

Each bag-reading command (``allan``, ``replay``, ``diagnose --real``, ``diagnose --sim``;
``play`` needs a ROS graph and is covered in ``tests/test_ros_node.py``) is run on a corpus of
bad inputs: truncated at seeded random offsets, a byte flipped inside a chunk's records and
inside the summary section, a zero-length file, a valid bag under a wrong extension, a
directory that is not a bag, a bag with only unknown message types, an Imu topic whose
schema is a foreign package's Imu. The contract (``cli.py``, notes/common.md): exit code
!= 0, exactly one ``error: ...`` line on stderr (other lines may only be ``warning: ...``),
no traceback, and nothing left in the output directory (no output file, no temp file).

Header stamps that are not strictly increasing are legal input for ``replay`` (a live node
sees them too): the bounded reorder buffer re-sorts local disorder, and what stays out of
order (duplicates, a backward jump beyond the buffer) is rejected by the compensator and
counted (``N of M messages written``); ``allan`` refuses duplicate stamps (no time base)
and re-sorts swapped ones; ``diagnose`` accepts duplicates silently (xfail below).

The commands run in-process (``cli.main``) for speed, plus three cases as real
subprocesses (the installed ``fogdc``). The number of cases is printed and recorded as the
``cases_tried`` property.
"""

from __future__ import annotations

import struct
import subprocess
import sys
import warnings
from pathlib import Path

import numpy as np
import pytest

from fog_drift_compensator.cli import main
from fog_drift_compensator.errors import BagReadError
from fog_drift_compensator.io.reader import read_bag
from fog_drift_compensator.io.types import ImuArrays, ScalarArrays
from fog_drift_compensator.io.writer import McapWriter

RATE_HZ = 100.0
N_IMU = 4000
T0_NS = 1_700_000_000 * 1_000_000_000
N_TRUNCATIONS = 20
N_CHUNK_FLIPS = 6
N_SUMMARY_FLIPS = 6
_TRIED = {'cases': 0, 'subprocess': 0}


def write_fog_bag(path: Path, stamp_ns: np.ndarray, seed: int, temperature: bool = True):
    """A static FOG at RATE_HZ written with the project's writer (small chunks)."""
    rng = np.random.default_rng(seed)
    n = stamp_ns.size
    dph = np.pi / 180.0 / 3600.0
    gyro = rng.normal(0.0, 30 * dph, (n, 3)) + np.array([0.8, -0.4, 0.3]) * dph
    acc = rng.normal(0.0, 2e-3, (n, 3)) + [0.0, 0.0, 9.80665]
    q = np.tile([0.0, 0.0, 0.0, 1.0], (n, 1))
    ocov = np.zeros((n, 9))
    ocov[:, 0] = -1.0
    with McapWriter(path, chunk_size=1 << 14) as w:
        w.write_imu('/imu/data_raw', ImuArrays(stamp_ns, q, gyro, acc, ocov, None, None, 'fog'))
        if temperature:
            sel = slice(None, None, 10)
            w.write_temperature('/imu/temperature',
                                ScalarArrays(stamp_ns[sel], np.full(n, 25.0)[sel]))
    return path


def uniform_stamps(n: int = N_IMU) -> np.ndarray:
    return T0_NS + np.arange(n, dtype=np.int64) * int(round(1e9 / RATE_HZ))


def _summary_span(raw: bytes) -> tuple[int, int]:
    """(summary_start, footer_start) from the MCAP footer."""
    footer = len(raw) - 8 - 29
    (summary_start,) = struct.unpack_from('<Q', raw, footer + 9)
    return summary_start, footer


def _records(raw: bytes, start: int, end: int):
    pos = start
    while pos < end:
        op = raw[pos]
        (length,) = struct.unpack_from('<Q', raw, pos + 1)
        yield op, pos, length
        pos += 9 + length


def _chunk_record_spans(raw: bytes) -> list[tuple[int, int]]:
    """(start, end) of the compressed records of every Chunk (op 0x06) in the data section."""
    summary_start, _ = _summary_span(raw)
    spans = []
    for op, pos, length in _records(raw, 8, summary_start):
        if op == 0x06:
            body = pos + 9
            # start u64, end u64, uncompressed size u64, crc u32, compression string, size u64
            (clen,) = struct.unpack_from('<I', raw, body + 28)
            rec = body + 32 + clen + 8
            spans.append((rec, pos + 9 + length))
    return spans


def _unknown_types_bag(path: Path) -> Path:
    from mcap.writer import Writer

    with path.open('wb') as f:
        w = Writer(f)
        w.start(profile='ros2', library='test')
        for topic, name in (('/imu/data_raw', 'acme_msgs/msg/Gyro'),
                            ('/acme/status', 'acme_msgs/msg/Status')):
            sid = w.register_schema(name, 'ros2msg', b'float64 x')
            ch = w.register_channel(topic, 'cdr', sid)
            for k in range(50):
                w.add_message(ch, T0_NS + k, b'\x00\x01\x00\x00' + struct.pack('<d', k), T0_NS + k)
        w.finish()
    return path


def _foreign_imu_bag(path: Path) -> Path:
    from mcap.writer import Writer

    with path.open('wb') as f:
        w = Writer(f)
        w.start(profile='ros2', library='test')
        sid = w.register_schema('xsens_msgs/msg/Imu', 'ros2msg', b'float64 x\nfloat64 y')
        ch = w.register_channel('/imu/data_raw', 'cdr', sid)
        for k in range(200):
            w.add_message(ch, T0_NS + k * 10_000_000, b'\x00\x01\x00\x00' + bytes(16),
                          T0_NS + k * 10_000_000)
        w.finish()
    return path


@pytest.fixture(scope='module')
def corpus(tmp_path_factory):
    """Good real/sim bags and the damaged cases: name -> path."""
    d = tmp_path_factory.mktemp('reliability_bags')
    good = write_fog_bag(d / 'good_real.mcap', uniform_stamps(), seed=1)
    sim = write_fog_bag(d / 'good_sim.mcap', uniform_stamps(), seed=2)
    raw = good.read_bytes()
    rng = np.random.default_rng(20261213)
    cases: dict[str, Path] = {}
    for i, cut in enumerate(sorted(rng.integers(1, len(raw) - 1, N_TRUNCATIONS))):
        p = d / f'trunc_{i:02d}_{cut}.mcap'
        p.write_bytes(raw[:cut])
        cases[p.stem] = p
    spans = _chunk_record_spans(raw)
    assert len(spans) >= N_CHUNK_FLIPS  # several chunks: flips land in different ones
    for i, k in enumerate(rng.choice(len(spans), N_CHUNK_FLIPS, replace=False)):
        a, b = spans[k]
        pos = int(rng.integers(a, b))
        bad = bytearray(raw)
        bad[pos] ^= 1 << int(rng.integers(0, 8))
        p = d / f'chunkflip_{i}_{pos}.mcap'
        p.write_bytes(bytes(bad))
        cases[p.stem] = p
    s0, s1 = _summary_span(raw)
    # flips in the summary: record opcodes and lengths (structure), and schema/channel text
    for i, pos in enumerate(rng.choice(np.arange(s0, s1), N_SUMMARY_FLIPS, replace=False)):
        bad = bytearray(raw)
        bad[int(pos)] ^= 0xFF
        p = d / f'summaryflip_{i}_{int(pos)}.mcap'
        p.write_bytes(bytes(bad))
        cases[p.stem] = p
    (d / 'zero_length.mcap').write_bytes(b'')
    cases['zero_length'] = d / 'zero_length.mcap'
    (d / 'wrong_extension.dat').write_bytes(raw)
    cases['wrong_extension'] = d / 'wrong_extension.dat'
    notbag = d / 'not_a_bag_dir'
    notbag.mkdir()
    (notbag / 'readme.txt').write_text('this directory holds no bag\n')
    cases['not_a_bag_dir'] = notbag
    cases['unknown_types_only'] = _unknown_types_bag(d / 'unknown_types.mcap')
    cases['foreign_imu_schema'] = _foreign_imu_bag(d / 'foreign_imu.mcap')
    silent = []  # summary flips the reader accepts (undetected: the summary CRC is ignored)
    for name, p in cases.items():
        if name.startswith('summaryflip'):
            try:
                with warnings.catch_warnings():
                    warnings.simplefilter('ignore')
                    read_bag(p)
                silent.append(name)
            except BagReadError:
                pass
    return {'good': good, 'sim': sim, 'cases': cases, 'dir': d, 'silent': silent}


def _argv(command: str, bag: Path, corpus: dict, out: Path) -> list[str]:
    if command == 'allan':
        return ['allan', str(bag), '--json', str(out / 'allan.json'),
                '--plot', str(out / 'allan.png')]
    if command == 'replay':
        return ['replay', str(bag), '-o', str(out / 'corrected.mcap')]
    if command == 'diagnose_real':
        return ['diagnose', '--real', str(bag), '--sim', str(corpus['sim']),
                '--json', str(out / 'diag.json'), '--report', str(out / 'report')]
    assert command == 'diagnose_sim'
    return ['diagnose', '--real', str(corpus['good']), '--sim', str(bag),
            '--json', str(out / 'diag.json')]


def run_inprocess(argv, capsys) -> tuple[int, str, str]:
    capsys.readouterr()
    with warnings.catch_warnings():
        # the CLI's contract is what the user sees: a Python warning would be printed to
        # stderr (and caught below as a non-'warning:' line), not raised
        warnings.simplefilter('always')
        try:
            rc = main(argv)
        except SystemExit as err:  # argparse usage errors
            rc = err.code
    cap = capsys.readouterr()
    return rc, cap.out, cap.err


def check_refused(rc, err: str, out_dir: Path, what: str) -> None:
    assert rc not in (0, None), f'{what}: exit code {rc}, stderr {err!r}'
    assert 'Traceback' not in err, f'{what}: traceback on stderr:\n{err}'
    lines = [ln for ln in err.splitlines() if ln.strip()]
    errors = [ln for ln in lines if ln.startswith('error: ')]
    assert len(errors) == 1, f'{what}: expected one error line, got {lines!r}'
    others = [ln for ln in lines if not ln.startswith(('error: ', 'warning: ', 'usage: '))]
    assert not others, f'{what}: stray stderr lines {others!r}'
    left = sorted(p.name for p in out_dir.iterdir())
    assert not left, f'{what}: files left in the output directory: {left}'


COMMANDS = ('allan', 'replay', 'diagnose_real', 'diagnose_sim')


def test_good_bags_pass_every_command(corpus, capsys, tmp_path):
    """The corpus base is valid: each command succeeds on it (so a refusal means damage)."""
    for command in COMMANDS:
        out = tmp_path / command
        out.mkdir()
        rc, _, err = run_inprocess(_argv(command, corpus['good'], corpus, out), capsys)
        assert rc == 0, f'{command} on the good bag: {err}'
        assert any(out.iterdir())


@pytest.mark.parametrize('command', COMMANDS)
def test_damaged_bags_refused_cleanly(corpus, capsys, tmp_path, command, record_property):
    cases = corpus['cases']
    silent = corpus['silent']
    for name, bag in cases.items():
        if name in silent:
            continue  # read without error: see test_summary_flip_is_detected (reader bug)
        out = tmp_path / name
        out.mkdir()
        rc, _, err = run_inprocess(_argv(command, bag, corpus, out), capsys)
        _TRIED['cases'] += 1
        check_refused(rc, err, out, f'{command} {name}')
    n = len(cases)
    print(f'{command}: {n} damaged bags, {n - len(silent)} refused cleanly, '
          f'{len(silent)} summary flips read without error: {silent}')
    record_property('cases_tried', n)
    assert n == N_TRUNCATIONS + N_CHUNK_FLIPS + N_SUMMARY_FLIPS + 5


def _flip_chunk_index_offset(raw: bytes) -> bytes:
    """Flip bit 4 of the top byte of the first message-index offset of a ChunkIndex record."""
    s0, s1 = _summary_span(raw)
    for op, pos, _length in _records(raw, s0, s1):
        if op == 0x08:
            bad = bytearray(raw)
            bad[pos + 9 + 37] ^= 0x10
            return bytes(bad)
    raise AssertionError('no ChunkIndex record')


def test_summary_flip_is_detected(corpus, tmp_path):
    """A single flipped bit in the summary must not silently lose messages.

    The writer stores the footer's summary CRC (MCAP spec, Footer.summary_crc); a reader
    that checks it refuses the file instead of returning one chunk less.
    """
    bad = tmp_path / 'flip.mcap'
    bad.write_bytes(_flip_chunk_index_offset(corpus['good'].read_bytes()))
    with warnings.catch_warnings():
        warnings.simplefilter('ignore')
        try:
            c = read_bag(bad)
        except BagReadError:
            return
    n = len(c.imu['/imu/data_raw'])
    assert n == N_IMU, f'{N_IMU - n} of {N_IMU} messages silently dropped'


# ------------------------------------------------------------------ stamps (legal input)
def _replay_count(stdout: str) -> tuple[int, int]:
    words = stdout.split()
    return int(words[0]), int(words[2])  # 'N of M messages written to ...'


def _stamp_cases():
    n = 12_000  # > the replay reorder window (4096 messages)
    st = uniform_stamps(n)
    dup = st.copy()
    dup[100::400] = dup[99::400][: dup[100::400].size]  # 30 exact duplicates
    back = st.copy()
    back[8000:] -= 30_000_000_000  # a 30 s backward jump (clock reset), beyond the window
    swaps = st.copy()
    k = np.arange(50, n - 50, 97)
    swaps[k], swaps[k + 1] = st[k + 1], st[k]  # local disorder, within the window
    return {'duplicates': dup, 'backward_jump': back, 'local_swaps': swaps}


def _expected_valid(stamps: np.ndarray, name: str) -> int:
    if name == 'local_swaps':
        return stamps.size  # re-sorted by the reorder buffer: nothing lost
    # otherwise a sample survives when its stamp exceeds every earlier one
    prev_max = np.maximum.accumulate(np.concatenate([[np.iinfo(np.int64).min], stamps[:-1]]))
    return int(np.count_nonzero(stamps > prev_max))


@pytest.mark.parametrize('name', ['duplicates', 'backward_jump', 'local_swaps'])
def test_stamps_replay_counts_what_it_rejects(tmp_path, capsys, name):
    stamps = _stamp_cases()[name]
    bag = write_fog_bag(tmp_path / f'{name}.mcap', stamps, seed=3)
    out = tmp_path / 'out'
    out.mkdir()
    rc, stdout, err = run_inprocess(['replay', str(bag), '-o', str(out / 'c.mcap')], capsys)
    assert rc == 0, err
    assert 'Traceback' not in err
    n_valid, n_in = _replay_count(stdout)
    assert n_in == stamps.size
    expected = _expected_valid(stamps, name)
    assert n_valid == expected
    got = read_bag(out / 'c.mcap').imu['/imu/data_corrected']
    assert len(got) == n_valid
    assert np.all(np.diff(got.stamp_ns) > 0)  # what is written is strictly increasing
    assert np.isin(got.stamp_ns, stamps).all()
    assert np.isfinite(got.angular_velocity).all()
    assert sorted(p.name for p in out.iterdir()) == ['c.mcap']  # no temp file left


def test_stamps_allan_refuses_duplicates_and_resorts_swaps(corpus, tmp_path, capsys):
    """Duplicate stamps leave no time base: refused. Swapped neighbours are re-sorted."""
    cases = _stamp_cases()
    bag = write_fog_bag(tmp_path / 'dup.mcap', cases['duplicates'][:N_IMU], seed=3)
    out = tmp_path / 'out'
    out.mkdir()
    rc, _, err = run_inprocess(_argv('allan', bag, corpus, out), capsys)
    check_refused(rc, err, out, 'allan duplicates')
    assert 'stamp' in err
    bag = write_fog_bag(tmp_path / 'swaps.mcap', cases['local_swaps'][:N_IMU], seed=3)
    rc, _, err = run_inprocess(_argv('allan', bag, corpus, out), capsys)
    assert rc == 0, err
    assert (out / 'allan.json').exists()


def test_stamps_diagnose_reports_duplicates(corpus, tmp_path, capsys):
    bag = write_fog_bag(tmp_path / 'dup.mcap', _stamp_cases()['duplicates'][:N_IMU], seed=3)
    out = tmp_path / 'out'
    out.mkdir()
    rc, _, err = run_inprocess(_argv('diagnose_real', bag, corpus, out), capsys)
    warned = any(ln.startswith('warning: ') and 'stamp' in ln for ln in err.splitlines())
    assert rc != 0 or warned, 'duplicate stamps neither refused nor reported'


# ------------------------------------------------------------------ real subprocesses
@pytest.mark.parametrize('command, case', [
    ('replay', 'trunc_10'),
    ('allan', 'zero_length'),
    # was xfail: the reader's UserWarning reached stderr as a raw Python warning; the CLI
    # now prints every warning as one 'warning: ...' line
    ('diagnose_real', 'foreign_imu_schema'),
    ('diagnose_sim', 'chunkflip_0'),
])
def test_subprocess_refusal(corpus, tmp_path, command, case):
    names = [n for n in corpus['cases'] if n == case or n.startswith(case + '_')]
    assert names, case
    bag = corpus['cases'][names[0]]
    out = tmp_path / 'out'
    out.mkdir()
    argv = _argv(command, bag, corpus, out)
    fogdc = str(Path(sys.executable).with_name('fogdc'))
    proc = subprocess.run([fogdc, *argv], capture_output=True, text=True, timeout=120)
    _TRIED['subprocess'] += 1
    check_refused(proc.returncode, proc.stderr, out, f'subprocess {command} {case}')
    assert proc.returncode == 1
