"""The colcon workspace ``ros_ws/`` builds and its installed entry point runs the node."""

from __future__ import annotations

import ast
import shutil
import signal
import subprocess
import sys
import time
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest

pytestmark = pytest.mark.ros

ROOT = Path(__file__).resolve().parents[1]
PKG = 'fog_drift_compensator_ros'
SRC = ROOT / 'ros_ws' / 'src' / PKG
COLCON = Path(sys.executable).with_name('colcon')
EXE = 'fog_drift_compensator_node'


@pytest.fixture(scope='module')
def install(tmp_path_factory):
    if not COLCON.exists() and shutil.which('colcon') is None:
        pytest.skip('colcon is not installed (pip install colcon-common-extensions)')
    base = tmp_path_factory.mktemp('colcon')
    # a copy of the workspace alone, as an integrator puts the package into a workspace of
    # their own (a symlink into the repository's config/ broke that build)
    shutil.copytree(ROOT / 'ros_ws' / 'src', base / 'ws' / 'src', symlinks=True)
    colcon = str(COLCON if COLCON.exists() else shutil.which('colcon'))
    proc = subprocess.run(
        [
            colcon,
            '--log-base',
            str(base / 'log'),
            'build',
            '--base-paths',
            str(base / 'ws'),
            '--build-base',
            str(base / 'build'),
            '--install-base',
            str(base / 'install'),
        ],
        cwd=base,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert proc.returncode == 0, proc.stdout + proc.stderr
    return base / 'install'


def _sourced(install: Path, command: str) -> list[str]:
    return ['bash', '-c', f'source {install}/local_setup.bash && {command}']


def test_package_xml_declares_the_runtime_dependencies():
    root = ET.parse(SRC / 'package.xml').getroot()
    assert root.get('format') == '3'
    assert root.findtext('name') == PKG
    deps = {e.text for e in root.findall('exec_depend')}
    for dep in (
        'rclpy',
        'sensor_msgs',
        'geometry_msgs',
        'nav_msgs',
        'std_msgs',
        'std_srvs',
        'diagnostic_msgs',
        'rcl_interfaces',
    ):
        assert dep in deps
    assert root.find('export/build_type').text == 'ament_python'


def test_launch_file_is_minimal_and_names_the_installed_executable():
    text = (SRC / 'launch' / 'fog_drift_compensator.launch.py').read_text()
    tree = ast.parse(text)  # the launch package is not installed here: check its shape only
    funcs = [n.name for n in tree.body if isinstance(n, ast.FunctionDef)]
    assert funcs == ['generate_launch_description']
    assert "'params_file'" in text and f"executable='{EXE}'" in text
    # the colcon executable runs the entry point of fog-drift-node (pyproject.toml)
    import tomllib

    root = Path(__file__).resolve().parents[1]
    entry = tomllib.loads((root / 'pyproject.toml').read_text())['project']['scripts']
    assert f"'{EXE} = {entry['fog-drift-node']}'" in (SRC / 'setup.py').read_text()


def test_packaged_config_is_the_shipped_one():
    """The package carries its own copy of config/fog_drift_compensator.yaml (a file, not a
    link, so the package builds outside this repository); the two must not drift apart."""
    packaged = SRC / 'config' / 'fog_drift_compensator.yaml'
    assert not packaged.is_symlink()
    assert packaged.read_bytes() == (ROOT / 'config' / 'fog_drift_compensator.yaml').read_bytes()


def test_colcon_build_installs_package_files(install):
    share = install / PKG / 'share' / PKG
    assert (install / PKG / 'share' / 'ament_index' / 'resource_index' / 'packages' / PKG).exists()
    assert (share / 'package.xml').exists()
    assert (share / 'launch' / 'fog_drift_compensator.launch.py').exists()
    installed_cfg = share / 'config' / 'fog_drift_compensator.yaml'
    shipped = ROOT / 'config' / 'fog_drift_compensator.yaml'
    assert installed_cfg.read_text() == shipped.read_text()
    assert (install / PKG / 'lib' / PKG / EXE).exists()
    assert (install / PKG / 'lib' / PKG / 'fog_drift_compensator_lifecycle_node').exists()


def test_installed_entry_point_runs(install, ros_env, tmp_path):
    exe = install / PKG / 'lib' / PKG / EXE
    out = subprocess.run(
        _sourced(install, f'{exe} --list-parameters'),
        env=ros_env,
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert out.returncode == 0, out.stderr
    from fog_drift_compensator.ros.params import parameter_table_markdown

    assert out.stdout == parameter_table_markdown()

    cfg = install / PKG / 'share' / PKG / 'config' / 'fog_drift_compensator.yaml'
    log = tmp_path / 'node.log'
    with open(log, 'w') as f:
        proc = subprocess.Popen(
            _sourced(install, f'exec {exe} --ros-args --params-file {cfg}'),
            env=ros_env,
            stdout=f,
            stderr=subprocess.STDOUT,
            start_new_session=True,
        )
        try:
            deadline = time.monotonic() + 30.0
            while 'compensating' not in log.read_text():
                assert proc.poll() is None, log.read_text()
                assert time.monotonic() < deadline, log.read_text()
                time.sleep(0.1)
            proc.send_signal(signal.SIGINT)
            assert proc.wait(timeout=20) == 0, log.read_text()
        finally:
            if proc.poll() is None:
                proc.kill()
                proc.wait()
    assert 'Traceback' not in log.read_text()
