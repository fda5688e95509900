"""Fleets of bags (issue 12): replay, allan and diagnose --real over several bags or a
directory, one output per bag under --out-dir, a summary table, a bad bag's error row."""

from __future__ import annotations

import csv
import json
import shutil

import pytest

from fog_drift_compensator import fleet
from fog_drift_compensator.cli import main
from fog_drift_compensator.errors import ConfigError


@pytest.fixture(scope='module')
def fleet_dir(tmp_path_factory):
    from fog_drift_compensator.commands.demo import simulate_recording, write_fog_bag

    d = tmp_path_factory.mktemp('fleet')
    bags = d / 'bags'
    bags.mkdir()
    for seed in (1, 2):
        write_fog_bag(bags / f'sim{seed}.mcap', simulate_recording('thermal_ramp', 60.0,
                                                                   100.0, seed))
    (bags / 'broken.mcap').write_bytes(b'not a bag at all')
    (bags / 'notes.txt').write_text('ignored: not a bag')
    write_fog_bag(d / 'other.mcap', simulate_recording('thermal_ramp', 60.0, 100.0, 3))
    return d


def _summary(out):
    with open(out / 'summary.csv') as f:
        return {r['bag'].rsplit('/', 1)[-1]: r for r in csv.DictReader(f)}


def test_expand_bags(fleet_dir, tmp_path):
    got = fleet.expand_bags([str(fleet_dir / 'bags'), str(fleet_dir / 'other.mcap')])
    assert [p.rsplit('/', 1)[-1] for p in got] == ['broken.mcap', 'sim1.mcap', 'sim2.mcap',
                                                   'other.mcap']
    rb = tmp_path / 'rosbag2'
    rb.mkdir()
    (rb / 'metadata.yaml').write_text('x')
    assert fleet.expand_bags([str(rb)]) == [str(rb)]  # a rosbag2 directory is one bag
    assert not fleet.is_fleet([str(rb)], None)
    assert fleet.is_fleet([str(fleet_dir / 'bags')], None)
    with pytest.raises(ConfigError, match='no such bag'):
        fleet.expand_bags([str(tmp_path / 'missing.mcap')])
    with pytest.raises(ConfigError, match='given twice'):
        fleet.expand_bags([str(fleet_dir / 'other.mcap')] * 2)
    assert fleet.out_name('a/x.mcap', ['a/x.mcap', 'b/x.mcap']) == 'x_0'


@pytest.mark.parametrize('jobs', ['1', '2'])
def test_replay_fleet_bad_bag_row_and_exit_1(fleet_dir, tmp_path, capsys, jobs):
    out = tmp_path / 'out'
    rc = main(['replay', str(fleet_dir / 'bags'), str(fleet_dir / 'other.mcap'),
               '--out-dir', str(out), '--jobs', jobs])
    cap = capsys.readouterr()
    assert rc == 1
    rows = _summary(out)
    assert set(rows) == {'broken.mcap', 'sim1.mcap', 'sim2.mcap', 'other.mcap'}
    assert rows['broken.mcap']['status'].startswith('error: ')
    for name in ('sim1', 'sim2', 'other'):
        r = rows[f'{name}.mcap']
        assert r['status'] == 'ok'
        assert int(r['messages_out']) == 6000
        assert float(r['drift_rms_corrected_dph']) < float(r['drift_rms_raw_dph'])
        assert (out / f'{name}.mcap').stat().st_size > 0
        assert json.loads((out / name / 'report.json').read_text())['messages_in'] == 6000
    md = (out / 'summary.md').read_text()
    assert md.count('\n') == 2 + 4 and '| error: ' in md
    assert '3 of 4 bags ok' in cap.out and 'bag 4 of 4' in cap.err


def test_fleet_needs_out_dir_and_refuses_single_outputs(fleet_dir, tmp_path, capsys):
    assert main(['replay', str(fleet_dir / 'bags')]) == 1
    assert 'give --out-dir' in capsys.readouterr().err
    assert main(['replay', str(fleet_dir / 'bags'), '--out-dir', str(tmp_path),
                 '-o', str(tmp_path / 'x.mcap')]) == 1
    assert '--output names one output' in capsys.readouterr().err


def test_single_bag_unchanged(fleet_dir, tmp_path, capsys):
    assert main(['allan', str(fleet_dir / 'other.mcap')]) == 2
    assert 'required: --json' in capsys.readouterr().err
    js = tmp_path / 'a.json'
    assert main(['allan', str(fleet_dir / 'other.mcap'), '--json', str(js)]) == 0
    assert 'z' in json.loads(js.read_text())['axes']
    assert not (tmp_path / 'summary.csv').exists()


def test_allan_fleet(fleet_dir, tmp_path):
    out = tmp_path / 'allan'
    rc = main(['allan', str(fleet_dir / 'bags'), '--out-dir', str(out), '--jobs', '2'])
    assert rc == 1
    rows = _summary(out)
    assert rows['broken.mcap']['status'].startswith('error:')
    assert rows['sim1.mcap']['status'] == 'ok'
    assert any(k.startswith('z_') and rows['sim1.mcap'][k] for k in rows['sim1.mcap'])
    assert (out / 'sim1.json').exists() and (out / 'sim1.png').stat().st_size > 1000


def test_diagnose_fleet(fleet_dir, tmp_path):
    out = tmp_path / 'diag'
    bags = tmp_path / 'real'
    bags.mkdir()
    for n in ('sim1.mcap', 'sim2.mcap'):
        shutil.copy(fleet_dir / 'bags' / n, bags / n)
    rc = main(['diagnose', '--real', str(bags), str(tmp_path / 'missing.mcap'), '--sim',
               str(fleet_dir / 'other.mcap'), '--axes', 'z', '--out-dir', str(out)])
    assert rc == 1
    rows = _summary(out)
    assert rows['missing.mcap']['status'] == 'error: no such file: ' + str(
        tmp_path / 'missing.mcap')
    for n in ('sim1', 'sim2'):
        assert rows[f'{n}.mcap']['verdict'] in ('consistent', 'mismatch')
        assert (out / f'{n}.json').exists() and (out / n / 'report.md').exists()


def test_replay_fleet_through_a_dask_local_cluster(fleet_dir, tmp_path):
    distributed = pytest.importorskip('distributed')
    out = tmp_path / 'dask'
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  host='127.0.0.1', dashboard_address='127.0.0.1:0') as cluster:
        rc = main(['replay', str(fleet_dir / 'bags'), '--out-dir', str(out),
                   '--scheduler', cluster.scheduler_address])
    assert rc == 1  # broken.mcap
    rows = _summary(out)
    assert rows['broken.mcap']['status'].startswith('error:')
    assert rows['sim1.mcap']['status'] == rows['sim2.mcap']['status'] == 'ok'
    assert (out / 'sim2.mcap').stat().st_size > 0


def test_summary_columns_keep_their_order_whichever_bag_comes_first():
    """The warnings column is the last one also when the first bag has no truth columns
    (it came before the drift columns then)."""
    from fog_drift_compensator.fleet import FleetRow, summary_text

    bare = FleetRow('a.mcap', values={'messages_in': 10, 'warnings': 'w1'})
    truth = FleetRow('b.mcap', values={'messages_in': 20, 'drift_rms_raw_dph': 1.5,
                                       'warnings': ''})
    for rows in ([bare, truth], [truth, bare]):
        head = summary_text(rows)[0].splitlines()[0].split(',')
        assert head == ['bag', 'status', 'messages_in', 'drift_rms_raw_dph', 'warnings']


def test_replay_fleet_checks_the_parameter_file_before_any_bag(fleet_dir, tmp_path, capsys):
    """A missing or broken --params is one error before any bag (it was one error row per
    bag, with the out-dir and summaries written)."""
    out = tmp_path / 'out'
    rc = main(['replay', str(fleet_dir / 'bags' / 'sim1.mcap'), str(fleet_dir / 'other.mcap'),
               '--out-dir', str(out), '--params', str(tmp_path / 'missing.yaml')])
    err = capsys.readouterr().err
    assert rc == 1 and err.startswith('error: cannot read parameter file'), err
    assert len(err.splitlines()) == 1
    assert not out.exists()
