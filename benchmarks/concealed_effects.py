"""Concealed-effects proof suite of ``fogdc diagnose`` (issue 6); prints JSON.

Each case is a sim/real pair generated with the simulator of ``fogdc simulate``
(``sim.simulate_config``, seeds fixed; real seed 101, sim seed 202 so each side has its own
noise realisation of the same scenario). The real recording has one or two effects that
the sim config leaves out, made hard to see (far below the per-sample noise, only at long
tau, only during motion, only in one line, or confounded). Per case: the top finding, the
parameter error, the runtime; summary: right-effect-first rate, parameters within +-25 %
(+-35 % for correlation times), clean nulls. Speed: the runtime of each diagnosis is also
given as a ratio to the simulation of the same pair (baseline measured in the same run).

    .venv/bin/python benchmarks/concealed_effects.py [--quick] [--cases a,b] [--out F.json]
        [--bags DIR]

``--bags DIR`` also writes the pair of one case as MCAP bags and runs the full CLI
(``fogdc diagnose --real --sim --json``) on it.
"""

from __future__ import annotations

import argparse
import copy
import json
import os
import platform
import sys
import time

import numpy as np

from fog_drift_compensator.diagnose.bags import pair_from_sim_outputs
from fog_drift_compensator.diagnose.engine import diagnose
from fog_drift_compensator.sim import simulate_config, validate_config

REAL_SEED, SIM_SEED = 101, 202

BASE_EFFECTS = {
    'constant_bias': {'bias_dph': 0.3},
    'angle_random_walk': {'arw_deg_rt_h': 0.01},
    'earth_rate': {'latitude_deg': 45.0},
}

STATIC = {'type': 'static', 'yaw_deg': 30.0}
RAMPS = {'type': 'ramps', 'start_degC': 20.0, 'repeat': True, 'segments': [
    {'rate_degC_per_min': 0.0, 'duration_s': 300.0},
    {'rate_degC_per_min': 0.5, 'duration_s': 900.0},
    {'rate_degC_per_min': 0.0, 'duration_s': 300.0},
    {'rate_degC_per_min': -0.5, 'duration_s': 900.0}]}
SINE_T = {'type': 'sinusoid', 'mean_degC': 25.0, 'amplitude_degC': 6.0, 'period_s': 1500.0}
TABLE = {'type': 'rate_table', 'axis': 'z', 'yaw_deg': 0.0, 'profile': 'steps',
         'ramp_s': 2.0, 'repeat': True, 'steps': [
             {'rate_dps': 0.0, 'duration_s': 60.0}, {'rate_dps': 30.0, 'duration_s': 30.0},
             {'rate_dps': 0.0, 'duration_s': 60.0}, {'rate_dps': -30.0, 'duration_s': 30.0},
             {'rate_dps': 0.0, 'duration_s': 60.0}, {'rate_dps': 90.0, 'duration_s': 20.0},
             {'rate_dps': 0.0, 'duration_s': 60.0}, {'rate_dps': -90.0, 'duration_s': 20.0}]}
HEADINGS = {'type': 'multi_position', 'transition_s': 10.0, 'repeat': True, 'positions': [
    {'yaw_deg': 0.0, 'dwell_s': 440.0}, {'yaw_deg': 90.0, 'dwell_s': 440.0},
    {'yaw_deg': 180.0, 'dwell_s': 440.0}, {'yaw_deg': 270.0, 'dwell_s': 440.0}]}


def _cfg(scenario, effects, temperature=None, duration_s=3600.0, rate_hz=100.0):
    return {'rate_hz': rate_hz, 'duration_s': duration_s, 'scenario': scenario,
            'temperature': temperature or {'type': 'constant', 'value_degC': 25.0},
            'effects': {'all': copy.deepcopy(effects)}}


def _with(effects, **extra):
    out = copy.deepcopy(effects)
    out.update(copy.deepcopy(extra))
    return out


def _on_z(cfg, **extra):
    cfg = copy.deepcopy(cfg)
    cfg['effects']['z'] = copy.deepcopy(extra)
    return cfg


def cases() -> dict:
    """name -> (sim config, real config, expectation)."""
    base = BASE_EFFECTS
    gm_base = _with(base, gauss_markov={'sigma_dph': 0.05, 'tau_s': 300.0})
    out = {}
    sim = _cfg(STATIC, base, RAMPS)
    out['shupe_during_ramps'] = (sim, _on_z(sim, thermal_gradient_bias={
        'coef_dph_per_degC_per_min': 0.3}), {
        'effect': 'thermal_gradient_bias', 'axis': 'z',
        'params': {'coef_dph_per_degC_per_min': (0.3, 0.25)}})
    sim = _cfg(STATIC, gm_base, SINE_T)
    out['temperature_bias_with_gm_confounder'] = (sim, _on_z(sim, temperature_bias={
        'coef_dph_per_degC': 0.05}), {
        'effect': 'temperature_bias', 'axis': 'z',
        'params': {'coef_dph_per_degC': (0.05, 0.25)}})
    sim = _cfg(HEADINGS, {k: v for k, v in base.items() if k != 'earth_rate'})
    out['earth_rate_turntable'] = (sim, _cfg(HEADINGS, base), {
        'effect': 'earth_rate', 'axis': 'x', 'params': {'latitude_deg': (45.0, 0.25)}})
    sim = _cfg(STATIC, {k: v for k, v in base.items() if k != 'earth_rate'})
    out['earth_rate_single_orientation'] = (sim, _cfg(STATIC, base), {
        'not_identifiable': ['constant_bias', 'earth_rate']})
    sim = _cfg(STATIC, base, duration_s=12 * 3600.0, rate_hz=10.0)
    # RRW K = sqrt(3) N: crosses the ARW line at tau = 1 h
    out['rrw_above_1h'] = (sim, _on_z(sim, rate_random_walk={
        'rrw_dph_rt_h': float(np.sqrt(3.0) * 0.01)}), {
        'effect': 'rate_random_walk', 'axis': 'z', 'params': {'rrw_dph_rt_h': (0.0173, 0.25)}})
    sim = _cfg(STATIC, base)
    sigma = 60 * 0.01 * np.sqrt(100.0)  # per-sample ARW noise, deg/h
    out['sinusoid_10x_below_noise'] = (sim, _on_z(sim, sinusoidal={
        'amplitude_dph': float(sigma / 10), 'frequency_hz': 0.37}), {
        'effect': 'sinusoidal', 'axis': 'z',
        'params': {'amplitude_dph': (float(sigma / 10), 0.25), 'frequency_hz': (0.37, 0.25)}})
    sim = _cfg(TABLE, base)
    out['scale_factor_only_in_motion'] = (sim, _on_z(sim, scale_factor={'sf_ppm': 150.0}), {
        'effect': 'scale_factor', 'axis': 'z', 'params': {'sf_ppm': (150.0, 0.25)}})
    sim = _cfg(STATIC, base, duration_s=1800.0)
    out['quantization'] = (sim, _on_z(sim, quantization={'q_urad': 0.3}), {
        'effect': 'quantization', 'axis': 'z', 'params': {'q_urad': (0.3, 0.25)}})
    sim = _cfg(STATIC, base)
    out['gauss_markov'] = (sim, _on_z(sim, gauss_markov={'sigma_dph': 0.25, 'tau_s': 120.0}), {
        'effect': 'gauss_markov', 'axis': 'z',
        'params': {'sigma_dph': (0.25, 0.25), 'tau_s': (120.0, 0.35)}})
    sim = _cfg(STATIC, base)
    out['warmup_transient'] = (sim, _on_z(sim, warmup_transient={
        'amplitude_dph': 0.8, 'tau_s': 300.0}), {
        'effect': 'warmup_transient', 'axis': 'z',
        'params': {'amplitude_dph': (0.8, 0.25), 'tau_s': (300.0, 0.35)}})
    sim = _cfg(STATIC, base)
    out['wrong_arw'] = (sim, _on_z(sim, angle_random_walk={'arw_deg_rt_h': 0.012}), {
        'effect': 'angle_random_walk', 'axis': 'z', 'params': {'arw_deg_rt_h': (0.012, 0.25)}})
    sim = _cfg(TABLE, base, RAMPS)
    out['two_at_once_sf_and_shupe'] = (sim, _on_z(
        sim, scale_factor={'sf_ppm': 150.0},
        thermal_gradient_bias={'coef_dph_per_degC_per_min': 0.3}), {
        'effects': ['scale_factor', 'thermal_gradient_bias'], 'axis': 'z',
        'params': {'sf_ppm': (150.0, 0.25), 'coef_dph_per_degC_per_min': (0.3, 0.25)}})
    # null pairs: the sim config is the real one (own noise realisations)
    full = _with(base, bias_instability={'bi_dph': 0.02},
                 gauss_markov={'sigma_dph': 0.05, 'tau_s': 300.0},
                 temperature_bias={'coef_dph_per_degC': 0.02},
                 thermal_gradient_bias={'coef_dph_per_degC_per_min': 0.1})
    sim = _cfg(STATIC, full, RAMPS)
    out['null_static_thermal'] = (sim, sim, {'null': True})
    sim = _cfg(TABLE, _with(base, scale_factor={'sf_ppm': 200.0},
                            bias_instability={'bi_dph': 0.02}))
    out['null_rate_table'] = (sim, sim, {'null': True})
    sim = _cfg(HEADINGS, _with(base, rate_random_walk={'rrw_dph_rt_h': 0.005}))
    out['null_headings_rrw'] = (sim, sim, {'null': True})
    return out


def _param_error(finding, params):
    errs = {}
    for name, (true, tol) in params.items():
        if finding is None or name not in finding['parameters']:
            continue
        got = finding['parameters'][name]
        errs[name] = {'true': true, 'found': got, 'rel_error': abs(got - true) / abs(true),
                      'tolerance': tol}
        iv = (finding.get('intervals_95') or {}).get(name)
        if iv is not None:  # the diagnosis' own 95 % interval: does it hold the truth?
            errs[name]['interval_95'] = list(iv)
            errs[name]['in_interval_95'] = ((iv[0] is None or iv[0] <= true)
                                            and (iv[1] is None or true <= iv[1]))
        if name in finding.get('parameters_not_identifiable', []):
            # the diagnosis says the record does not bound this parameter: kept as a miss
            # of the tolerance, with whether the truth lies in the interval it states
            lo, hi = (finding.get('intervals_95') or {}).get(name, (None, None))
            errs[name]['stated_not_identifiable'] = True
            errs[name]['interval_95'] = [lo, hi]
            errs[name]['truth_in_interval'] = ((lo is None or lo <= true)
                                               and (hi is None or true <= hi))
    return errs


def score_case(result: dict, expect: dict) -> dict:
    findings = result['findings']
    top = findings[0] if findings else None
    rec = {'verdict': result['verdict'],
           'top_finding': None if top is None else {
               'axis': top['axis'], 'effect': top['effect'], 'parameters': top['parameters']},
           'n_findings': len(findings),
           'findings': [(f['axis'], f['effect']) for f in findings],
           'not_identifiable': [(d['axis'], d['effects']) for d in result['not_identifiable']]}
    if expect.get('null'):
        rec['right_first'] = None
        rec['null_clean'] = not findings and not result['not_identifiable']
        return rec
    if 'not_identifiable' in expect:
        want = sorted(expect['not_identifiable'])
        ok = any(sorted(d['effects']) == want for d in result['not_identifiable'])
        rec['right_first'] = bool(ok and not findings)
        rec['params_ok'] = None
        return rec
    wanted = expect.get('effects') or [expect['effect']]
    got = [f['effect'] for f in findings[: len(wanted)]]
    rec['right_first'] = sorted(got) == sorted(wanted)
    # a missed effect whose true magnitude lies below the detection limit the diagnosis
    # states for this record (result['detection_limits']): still a miss, counted apart
    limits = {(d['axis'], d['effect']): d['parameters']
              for d in result.get('detection_limits', [])}
    below = [eff for eff in wanted if eff not in got and any(
        name in limits.get((expect.get('axis'), eff), {})
        and true < limits[(expect.get('axis'), eff)][name]
        for name, (true, _) in expect.get('params', {}).items())]
    if below:
        rec['below_stated_detection_limit'] = below
    errs = {}
    for eff in wanted:
        f = next((f for f in findings if f['effect'] == eff), None)
        errs.update(_param_error(f, expect['params']))
    rec['param_errors'] = errs
    rec['params_ok'] = bool(errs) and all(e['rel_error'] <= e['tolerance']
                                          for e in errs.values()) and len(errs) == len(
        expect['params'])
    # within tolerance, or stated not identifiable with the truth in the stated interval
    rec['params_ok_or_bounded'] = bool(errs) and len(errs) == len(expect['params']) and all(
        e['rel_error'] <= e['tolerance'] or e.get('truth_in_interval', False)
        for e in errs.values())
    return rec


def run_case(name, sim_cfg, real_cfg):
    t0 = time.perf_counter()
    sim_v = validate_config(sim_cfg)
    ctx_r, out_r = simulate_config(real_cfg, seed=REAL_SEED)
    ctx_s, out_s = simulate_config(sim_cfg, seed=SIM_SEED)
    t_sim = time.perf_counter() - t0
    pair = pair_from_sim_outputs(ctx_r, out_r, out_s, ctx_s, sim_model=sim_v['effects'])
    t1 = time.perf_counter()
    result, _ = diagnose(pair)
    t_diag = time.perf_counter() - t1
    return result, t_sim, t_diag, len(pair)


def run_cli_case(directory, name, sim_cfg, real_cfg):
    """Write the pair as bags (fogdc simulate's topics) and run ``fogdc diagnose``."""
    import subprocess
    from pathlib import Path

    from fog_drift_compensator.io.types import ImuArrays, ScalarArrays, Vector3Arrays
    from fog_drift_compensator.io.writer import McapWriter

    d = Path(directory)
    d.mkdir(parents=True, exist_ok=True)
    r2d = np.pi / 180.0 / 3600.0
    paths = {}
    for tag, cfg, seed in (('real', real_cfg, REAL_SEED), ('sim', sim_cfg, SIM_SEED)):
        ctx, out = simulate_config(cfg, seed=seed)
        ns = (1_767_225_600_000_000_000 + np.round(ctx.t_s * 1e9)).astype(np.int64)
        path = d / f'{name}_{tag}.mcap'
        with McapWriter(path) as w:
            w.write_imu('/imu/data_raw', ImuArrays(
                ns, ctx.orientation_xyzw, out.measured_dph * r2d, ctx.accel_g * 9.80665,
                frame_id='imu_link'))
            w.write_temperature('/imu/temperature', ScalarArrays(ns, ctx.temperature_degC))
            w.write_vector3('/truth/angular_velocity', Vector3Arrays(ns, out.true_dph * r2d))
            w.write_vector3('/truth/drift', Vector3Arrays(ns, out.drift_dph * r2d))
        paths[tag] = path
    out_json = d / f'{name}.json'
    t0 = time.perf_counter()
    proc = subprocess.run([sys.executable, '-m', 'fog_drift_compensator.cli', 'diagnose',
                           '--real', str(paths['real']), '--sim', str(paths['sim']),
                           '--json', str(out_json), '--report', str(d / f'{name}_report')],
                          capture_output=True, text=True)
    dt = time.perf_counter() - t0
    return {'returncode': proc.returncode, 'stdout': proc.stdout.strip().splitlines(),
            'stderr': proc.stderr.strip()[-500:], 'wall_s': dt,
            'result': json.loads(out_json.read_text()) if out_json.exists() else None}


#: Nominal sensor model of the BROAD "simulation": the optical reference rate through an
#: ideal-bias MEMS gyro with datasheet-class white noise (0.3 deg/sqrt(h) per axis).
BROAD_NOMINAL = {'angle_random_walk': {'arw_deg_rt_h': 0.3}}
BROAD_ATTRIBUTION = ('BROAD (Laidig, Caruso, Cereatti, Seel, Data 2021, 6(7), 72), '
                     'CC BY 4.0; data recorded by Kai Brands, converted by Daniel Laidig')


def broad_pair(path, seed=7):
    """(pair, ctx) for one BROAD trial: real = the MEMS gyro, sim = optical rate + nominal.

    The true rate is the body rate of the optical quaternions, omega_k =
    2 log(q_{k-2}^-1 q_{k+2}) / (4 dt) (as ``fogdc convert`` derives it), linearly
    interpolated over lost tracking; orientation, specific force and field are the
    recording's own.
    """
    import scipy.io
    from scipy.spatial.transform import Rotation

    from fog_drift_compensator.physics.context import SimContext
    from fog_drift_compensator.sim import simulate_model

    d = scipy.io.loadmat(path, squeeze_me=True)
    fs = float(d['sampling_rate'])
    n = d['imu_gyr'].shape[0]
    t = np.arange(n) / fs
    q_wxyz = np.asarray(d['opt_quat'], dtype=np.float64)
    ok = np.all(np.isfinite(q_wxyz), axis=1)
    q = np.where(ok[:, None], q_wxyz[:, [1, 2, 3, 0]], [0.0, 0.0, 0.0, 1.0])
    rot = Rotation.from_quat(q)
    w = np.full((n, 3), np.nan)
    rel = (rot[:-4].inv() * rot[4:]).as_rotvec() / (4.0 / fs)
    good = ok[:-4] & ok[4:]
    w[2:-2][good] = rel[good]
    valid = np.all(np.isfinite(w), axis=1)
    for j in range(3):
        w[:, j] = np.interp(t, t[valid], w[valid, j])
    r2d = 180.0 / np.pi * 3600.0
    truth = w * r2d
    ctx = SimContext(t_s=t, true_rate_dph=truth, orientation_xyzw=q,
                     temperature_degC=np.full(n, 25.0),
                     accel_g=np.asarray(d['imu_acc']) / 9.80665,
                     mag_gauss=np.asarray(d['imu_mag']) * 0.01)
    model = {a: copy.deepcopy(BROAD_NOMINAL) for a in 'xyz'}
    rng = np.random.default_rng(seed)
    ref = simulate_model({a: {} for a in 'xyz'}, ctx, rng).measured_dph
    full = simulate_model(model, ctx, rng).measured_dph
    real = np.asarray(d['imu_gyr']) * r2d
    from fog_drift_compensator.diagnose.pair import DiagnosisPair

    pair = DiagnosisPair(t_s=t, real_dph=real, ref_dph=ref, true_rate_dph=truth,
                         real_error_dph=real - truth, sim_error_dph=full - truth,
                         orientation_xyzw=q, temperature_degC=ctx.temperature_degC,
                         accel_g=ctx.accel_g, mag_gauss=ctx.mag_gauss, sim_model=model,
                         ref_noise_factor=1, notes=[BROAD_ATTRIBUTION])
    return pair, ctx


def run_broad(paths, report_dir=None):
    from fog_drift_compensator.diagnose.model import resimulate

    out = {}
    for path in paths:
        name = path.split('/')[-1].rsplit('.', 1)[0]
        pair, ctx = broad_pair(path)
        t0 = time.perf_counter()
        result, per_axis = diagnose(pair)
        dt = time.perf_counter() - t0
        resim = resimulate(pair, per_axis, ctx, seed=8) if result['findings'] else None
        if report_dir:
            from pathlib import Path

            from fog_drift_compensator.report.diagnose import write_report

            result['resimulation'] = resim
            write_report(Path(report_dir) / name, result, per_axis, pair,
                         title=f'fogdc diagnose on BROAD {name}')
        out[name] = {
            'samples': len(pair), 'rate_hz': pair.rate_hz, 'runtime_s': dt,
            'verdict': result['verdict'],
            'findings': [{'axis': f['axis'], 'effect': f['effect'],
                          'parameters': f['parameters'],
                          'evidence': {k: f['evidence'][k] for k in ('statistic', 'value',
                                                                     'p_value')},
                          'improvement': f['improvement']} for f in result['findings']],
            'not_identifiable': result['not_identifiable'],
            'held_out_block_residual_rms_dph': {
                a: result['compare'][a]['held_out_block_residual_rms_dph'] for a in 'xyz'},
            'resimulation': resim,
        }
        print(f'{name}: {len(result["findings"])} findings, {dt:.1f} s', file=sys.stderr)
    return {'attribution': BROAD_ATTRIBUTION, 'nominal_model': BROAD_NOMINAL, 'trials': out}


def write_figures(out: dict, directory) -> list[str]:
    """Summary PNGs of a suite run: parameter errors against tolerance, runtimes."""
    from pathlib import Path

    import matplotlib

    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    d = Path(directory)
    d.mkdir(parents=True, exist_ok=True)
    cases_ = out['cases']
    labels, errs, tols, colors = [], [], [], []
    for name, rec in cases_.items():
        for pname, e in (rec.get('param_errors') or {}).items():
            labels.append(f'{name}\n{pname}')
            errs.append(100 * e['rel_error'])
            tols.append(100 * e['tolerance'])
            colors.append('C2' if e['rel_error'] <= e['tolerance'] else 'C3')
    fig, ax = plt.subplots(figsize=(10, 4.5))
    x = np.arange(len(labels))
    ax.bar(x, errs, color=colors)
    ax.plot(x, tols, 'k_', markersize=18, label='tolerance')
    ax.set_xticks(x, labels, rotation=80, fontsize=6)
    ax.set_ylabel('parameter error [%]')
    ax.set_title('concealed effects: fitted parameter error of the concealed term')
    ax.legend(loc='upper right')
    fig.tight_layout()
    files = [str(d / 'concealed_param_errors.png')]
    fig.savefig(files[0], dpi=100)
    plt.close(fig)
    fig, ax = plt.subplots(figsize=(10, 4))
    names = list(cases_)
    ok = [('C7' if r.get('right_first') is None else ('C2' if r['right_first'] else 'C3'))
          if 'null_clean' not in r else ('C2' if r['null_clean'] else 'C3')
          for r in cases_.values()]
    ax.bar(np.arange(len(names)), [r['runtime_s'] for r in cases_.values()], color=ok)
    ax.set_xticks(np.arange(len(names)), names, rotation=70, fontsize=7)
    ax.set_ylabel('runtime_s [s] (3 axes)')
    ax.set_title('diagnosis runtime per case (green: right effect first / null clean)')
    fig.tight_layout()
    files.append(str(d / 'concealed_runtime.png'))
    fig.savefig(files[1], dpi=100)
    plt.close(fig)
    return files


def _load() -> float:
    return round(os.getloadavg()[0], 2)


def _machine(load_start: float) -> dict:
    """The machine the run measured on: CPUs and the 1-min load average at start and end."""
    return {'python': platform.python_version(), 'cpus': os.cpu_count(),
            'load_average_1min_start': load_start, 'load_average_1min_end': _load()}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--cases', help='comma list of case names (default: all)')
    ap.add_argument('--quick', action='store_true', help='skip the 12 h RRW case')
    ap.add_argument('--out', help='also write the JSON here')
    ap.add_argument('--bags', metavar='DIR', help='run one case through bags + the CLI')
    ap.add_argument('--broad', nargs='+', metavar='MAT',
                    help='instead: diagnose BROAD trials (real gyro vs optical rate + nominal '
                         'model)')
    ap.add_argument('--broad-report', metavar='DIR', help='with --broad: reports per trial')
    ap.add_argument('--figures', metavar='DIR', help='summary PNGs of the suite')
    args = ap.parse_args(argv)
    load_start = _load()
    if args.broad:
        res = run_broad(args.broad, args.broad_report)
        if isinstance(res, dict):
            res['machine'] = _machine(load_start)
        text = json.dumps(res, indent=1, default=float)
        print(text)
        if args.out:
            with open(args.out, 'w') as fh:
                fh.write(text + '\n')
        return 0
    allc = cases()
    names = list(allc) if not args.cases else args.cases.split(',')
    if args.quick:
        names = [n for n in names if n != 'rrw_above_1h']
    per_case = {}
    for name in names:
        sim_cfg, real_cfg, expect = allc[name]
        result, t_sim, t_diag, n = run_case(name, sim_cfg, real_cfg)
        rec = score_case(result, expect)
        rec.update({'runtime_s': t_diag, 'baseline_simulate_pair_s': t_sim,
                    'ratio_to_baseline': t_diag / t_sim, 'samples_per_axis': n})
        per_case[name] = rec
        print(f'{name}: top={rec["top_finding"] and rec["top_finding"]["effect"]} '
              f'right_first={rec.get("right_first")} params_ok={rec.get("params_ok")} '
              f'null_clean={rec.get("null_clean")} {t_diag:.1f} s', file=sys.stderr)
    effect_cases = [r for r in per_case.values() if r.get('right_first') is not None]
    param_cases = [r for r in per_case.values() if r.get('params_ok') is not None]
    nulls = [r for r in per_case.values() if 'null_clean' in r]
    summary = {
        'n_cases': len(per_case),
        'right_effect_first_rate': (sum(r['right_first'] for r in effect_cases)
                                    / max(len(effect_cases), 1)),
        'params_within_tolerance_rate': (sum(r['params_ok'] for r in param_cases)
                                         / max(len(param_cases), 1)),
        'nulls_clean': f'{sum(r["null_clean"] for r in nulls)}/{len(nulls)}',
        'targets': {'right_effect_first_rate': 0.9, 'params_tolerance': '25 % (35 % for '
                    'correlation times)', 'nulls_clean': 'all'},
        'max_runtime_1h_100hz_3axis_s': max(
            (r['runtime_s'] for r in per_case.values() if r['samples_per_axis'] == 360000),
            default=None),
    }
    out = {'benchmark': 'concealed_effects', 'summary': summary, 'cases': per_case,
           'machine': _machine(load_start)}
    if args.bags:
        name = 'two_at_once_sf_and_shupe' if 'two_at_once_sf_and_shupe' in allc else names[0]
        out['cli_case'] = {name: run_cli_case(args.bags, name, *allc[name][:2])}
    if args.figures:
        out['figures'] = write_figures(out, args.figures)
    text = json.dumps(out, indent=1, default=float)
    print(text)
    if args.out:
        with open(args.out, 'w') as fh:
            fh.write(text + '\n')
    return 0


if __name__ == '__main__':
    sys.exit(main())
