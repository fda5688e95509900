"""``fogdc tune``: choose node parameters on bags with an Optuna study; write best.yaml."""

from __future__ import annotations

import argparse

DESCRIPTION = """\
Search node parameters (names of the node's parameter table, ranges in SPACE.yaml, e.g.
config/tune/space.yaml) with Optuna TPE (multi-objective with several --metric: the
Pareto front is in the report), each trial replaying the tuning bags as `fogdc replay`
does and scoring the mean over bags. Every sampled set is checked against the table's
constraints first (a refused set is a pruned trial). Before the first trial every bag is
opened (its Imu topic found), the output locations are created and checked writable, and
the base values (--params, else the defaults) are scored on the tuning bags; OUT gets the
best trial only if it beats them, else the base values, with a warning.

Metrics (lower is better): with truth topics (/truth/drift, /truth/angular_velocity):
drift_rms (deg/h), heading_end and heading_rms (deg); without truth: rest_rate (corrected
rate at the onset of rest phases after the first third of the bag, deg/h) and allan_100s
(corrected Allan deviation at 100 s, deg/h). What each rewards and how it can be fooled:
docs/tune.md.

The study persists (default: a journal file OUT.journal next to --out; --storage URL for
any SQLAlchemy database shared by machines): run again with the same --study to resume a
killed run. Trials and the bags of a trial run in --jobs local processes or on a Dask
cluster (--scheduler tcp://host:8786). --holdout bags are never used for the choice; with
--holdout or --report, defaults vs tuned are printed per bag for both sets. Progress on
stderr; Ctrl-C stops after the running trials and still writes the best so far.

OUT is a node parameter file (fog_drift_compensator: ros__parameters:) with the tuned keys
and the --params values, for `fog-drift-node --ros-args --params-file OUT` and
`fogdc replay --params OUT`."""


def add_parser(subparsers) -> argparse.ArgumentParser:
    p = subparsers.add_parser('tune', help='tune node parameters on bags (Optuna), best.yaml',
                              description=DESCRIPTION,
                              formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument('bags', nargs='+', metavar='BAG_OR_DIR', help='tuning bags or directories')
    p.add_argument('--space', required=True, metavar='SPACE.yaml', help='search space')
    p.add_argument('--out', required=True, metavar='BEST.yaml', help='node parameter file out')
    p.add_argument('--holdout', nargs='+', default=[], metavar='BAG_OR_DIR',
                   help='bags never used for the choice (scored with defaults and tuned)')
    p.add_argument('--trials', type=int, default=50, help='trials of the study (default 50)')
    p.add_argument('--metric', action='append', dest='metrics', metavar='M',
                   help='drift_rms (default), heading_end, heading_rms, rest_rate, '
                        'allan_100s; repeat for a multi-objective study')
    p.add_argument('--storage', metavar='URL',
                   help='SQLAlchemy URL (postgresql://..., sqlite:///...) or a journal file '
                        'path (default: OUT.journal)')
    p.add_argument('--study', default='fogdc-tune', metavar='NAME',
                   help='study name; an existing one is resumed (default fogdc-tune)')
    p.add_argument('--jobs', type=int, default=1, help='local worker processes (default 1)')
    p.add_argument('--scheduler', metavar='ADDRESS',
                   help='Dask distributed scheduler (tcp://host:8786) instead of --jobs')
    p.add_argument('--params', metavar='BASE.yaml', help='base node parameter file')
    p.add_argument('--report', metavar='DIR', help='write the report (tables, PNGs, index.md)')
    p.add_argument('--seed', type=int, default=None, help='sampler seed')
    p.set_defaults(func=run)
    return p


def run(args: argparse.Namespace) -> int:
    from fog_drift_compensator.fileio import refuse_overwriting_inputs
    from fog_drift_compensator.tune.study import TuneOptions, run_tune

    refuse_overwriting_inputs({'--out': args.out},
                              [*args.bags, *args.holdout, args.space, args.params])
    return run_tune(TuneOptions(
        bags=args.bags, space=args.space, out=args.out, holdout=args.holdout,
        trials=args.trials, metrics=args.metrics or ['drift_rms'], storage=args.storage,
        study=args.study, jobs=args.jobs, scheduler=args.scheduler, params=args.params,
        report=args.report, seed=args.seed))
