"""``fogdc diagnose``: locate and name what a simulation leaves out of a real recording."""

from __future__ import annotations

from pathlib import Path

from fog_drift_compensator.errors import ConfigError
from fog_drift_compensator.fileio import check_writable, refuse_overwriting_inputs, write_json
from fog_drift_compensator.frames import AXES

HELP = 'compare a real recording with its simulation and name the missing physics'
#: Heavy modules ``run`` imports (``cli`` imports them first with the collector paused).
STARTUP_IMPORTS = ('fog_drift_compensator.diagnose.engine',
                   'fog_drift_compensator.diagnose.bags')

DESCRIPTION = (
    'Compare a real recording with a simulation of the same scenario: deterministic residual, '
    'Allan deviation with confidence intervals, PSD lines, changepoints and the channel the '
    'residual follows; name the missing effects of the physics catalog (PHYSICS.md ids) by '
    'GLS with a coloured-noise model and held-out selection; write the corrected model and '
    'show the fit before and after on held-out data. Verdict "consistent" when nothing is '
    'missing.'
)


def add_parser(subparsers) -> None:
    p = subparsers.add_parser('diagnose', help=HELP, description=DESCRIPTION)
    p.add_argument('--real', required=True, nargs='+', metavar='REAL_BAG',
                   help='the real recording; several bags or a directory with --out-dir '
                        '(DIR/NAME.json, DIR/NAME/report.md, summary table)')
    src = p.add_mutually_exclusive_group(required=True)
    src.add_argument('--sim', metavar='SIM_BAG', help='a simulated recording of the scenario')
    src.add_argument('--sim-config', metavar='MODEL.yaml',
                     help='a fogdc simulate config, simulated on the real time base')
    p.add_argument('--gyro-axes', '--axes', dest='axes', default='auto', metavar='auto|x,y,z',
                   help='axes to diagnose: auto (default: the axes of the real recording '
                        'whose rate is not constant and not all NaN over the first 10 s) or '
                        'a list such as z or x,y; constant, NaN or dead axes are left out '
                        'with a note')
    p.add_argument('--json', metavar='OUT.json', help='result (JSON; one bag: required)')
    p.add_argument('--report', metavar='DIR', help='write DIR/report.md with PNG plots')
    p.add_argument('--model-out', metavar='MODEL.yaml',
                   help='write the sim config with the found terms added')
    p.add_argument('--imu-topic', default=None, help='sensor_msgs/Imu topic (default: auto)')
    p.add_argument('--seed', type=int, default=0, help='seed of the simulations (default 0)')
    p.add_argument('--min-relative', type=float, default=0.05, metavar='FRACTION',
                   help='noise terms changing the sim\'s Allan deviation by less than this '
                        '(at every tau) are listed as negligible, not as findings '
                        '(default 0.05)')
    p.add_argument('--min-relative-det', type=float, default=0.02, metavar='FRACTION',
                   help='deterministic terms whose RMS is below this fraction of the block '
                        'residual\'s RMS (spectral lines: of the full-rate residual\'s RMS, '
                        'at half this value) are negligible (default 0.02)')
    from fog_drift_compensator.fleet import add_fleet_arguments

    add_fleet_arguments(p)
    p.set_defaults(func=run)


def _fleet_outputs(out_dir, name: str) -> dict:
    return {'json': str(out_dir / f'{name}.json'), 'report': str(out_dir / name),
            'model_out': None}


def _fleet_summary(out_dir, name: str) -> dict:
    import json

    res = json.loads((out_dir / f'{name}.json').read_text())
    return {'verdict': res['verdict'], 'findings': len(res['findings']),
            'not_identifiable': len(res['not_identifiable']),
            'negligible': len(res['negligible']),
            'effects': ' '.join(f'{f["axis"]}:{f["effect"]}' for f in res['findings'])}


def _axes(text: str) -> str | tuple[str, ...]:
    if text.strip().lower() == 'auto':
        return 'auto'
    axes = tuple(a.strip() for a in text.split(',') if a.strip())
    if not axes or any(a not in AXES for a in axes) or len(set(axes)) != len(axes):
        raise ConfigError(f'--gyro-axes must be auto or a comma list of distinct x, y, z; '
                          f'got {text!r}')
    return axes


def run(args) -> int:
    from fog_drift_compensator import fleet

    return fleet.dispatch(args, 'diagnose', 'real', _fleet_outputs, _fleet_summary,
                          refuse=('json', 'report', 'model_out'), required=('json',),
                          run_one=_run_one)


def _run_one(args) -> int:
    from fog_drift_compensator.diagnose import bags
    from fog_drift_compensator.diagnose.engine import DiagnoseOptions, diagnose
    from fog_drift_compensator.diagnose.model import resimulate, write_model_out

    axes = _axes(args.axes)
    for path in [args.real] + ([args.sim] if args.sim else [args.sim_config]):
        if not Path(path).exists():
            raise ConfigError(f'no such file: {path}')
    outputs = {'--json': args.json, '--model-out': args.model_out}
    refuse_overwriting_inputs(outputs, [args.real, args.sim, args.sim_config])
    check_writable(outputs, {'--report': args.report})
    ctx = None
    if args.sim:
        pair = bags.pair_from_bags(args.real, args.sim, imu_topic=args.imu_topic)
    else:
        pair = bags.pair_from_config(args.real, args.sim_config, imu_topic=args.imu_topic,
                                     seed=args.seed)
        # the re-simulation runs on the context of the simulation (the true rate without
        # Earth rate: the model adds it; a true rate from the measured one would be wrong)
        ctx = pair.sim_context
    for name in ('min_relative', 'min_relative_det'):
        v = getattr(args, name)
        if not 0.0 <= v < 1e3:
            raise ConfigError(f'--{name.replace("_", "-")} must be >= 0, got {v}')
    opts = DiagnoseOptions(min_relative_noise=args.min_relative,
                           min_relative_det=args.min_relative_det,
                           min_relative_line=0.5 * args.min_relative_det)
    result, per_axis = diagnose(pair, axes, opts)
    if args.model_out:
        raw = [f for a in per_axis.values() for f in a.findings]
        write_model_out(args.model_out, pair, raw)
        result['model_out'] = str(args.model_out)
        if ctx is not None and raw:
            result['resimulation'] = resimulate(pair, per_axis, ctx, seed=args.seed + 1)
    if args.report:
        from fog_drift_compensator.report.diagnose import write_report

        page = write_report(args.report, result, per_axis, pair)
        result['report'] = str(page)
    write_json(args.json, result, what='--json')
    n = len(result['findings'])
    print(f'verdict: {result["verdict"]} ({n} finding{"s" if n != 1 else ""}, '
          f'{len(result["not_identifiable"])} not identifiable, '
          f'{len(result["negligible"])} negligible) -> {args.json}')
    for note in result.get('skipped_axes', {}).values():
        print(f'  note: {note}')
    for f in result['findings']:
        par = ', '.join(f'{k}={v:.4g}' if isinstance(v, float) else f'{k}={v}'
                        for k, v in f['parameters'].items())
        print(f'  {f["axis"]}: {f["effect"]} ({par})')
    for d in result['not_identifiable']:
        print(f'  {d["axis"]}: not identifiable: {", ".join(d["effects"])}')
    for f in result['negligible']:
        print(f'  {f["axis"]}: negligible: {f["effect"]} '
              f'({100 * f["size"]["relative"]:+.1f} %, {f["size"]["basis"]})')
    return 0
