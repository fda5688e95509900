"""The study: Optuna TPE over SPACE.yaml, trials scored by replaying the tuning bags.

Storage: a journal file next to ``--out`` by default (``optuna.storages.JournalStorage`` with
``JournalFileBackend``: several processes may share it), or any SQLAlchemy URL
(``postgresql://...``, ``sqlite:///...``) so machines share one study. The loop is Optuna's
ask-and-tell: trials are asked here, their bags replayed wherever ``fleet.executor`` runs
work (local processes or a Dask cluster), and told back, so the storage is only touched by
this process. A killed run leaves RUNNING trials in a journal; resuming (same ``--study``)
marks them failed and re-queues their parameters, then runs the remaining trials.
"""

from __future__ import annotations

import math
import os
import sys
import textwrap
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from fog_drift_compensator.errors import BagReadError, ConfigError, FogDriftError

DEFAULT_STUDY = 'fogdc-tune'
#: Age (s) after which the journal's lock file counts as left by a killed process; the
#: journal appends are tiny, so a live writer never holds it this long.
LOCK_GRACE_S = 5
#: Note of a trial left RUNNING by a killed run (re-queued; not counted in --trials).
KILLED = 'run killed; parameters queued again'
#: Relative difference below which two scores count as the same: a replay whose output a
#: parameter does not change still differs in the last bits of its mean (~1e-15).
SAME_RTOL = 1e-9


@dataclass
class TuneOptions:
    """What ``fogdc tune`` was asked (see ``commands/tune.py``)."""

    bags: list[str]
    space: str
    out: str
    holdout: list[str] = field(default_factory=list)
    trials: int = 50
    metrics: list[str] = field(default_factory=lambda: ['drift_rms'])
    storage: str | None = None
    study: str = DEFAULT_STUDY
    jobs: int = 1
    scheduler: str | None = None
    params: str | None = None
    report: str | None = None
    seed: int | None = None


def _log(msg: str) -> None:
    sys.stderr.write(msg + '\n')
    sys.stderr.flush()


def base_values(path: str | None) -> dict[str, Any]:
    """The ``ros__parameters`` of a node parameter file as written (checked by
    ``replay.load_params``); ``{}`` without a file."""
    if path is None:
        return {}
    from fog_drift_compensator.node_params import NODE_NAME
    from fog_drift_compensator.replay import load_params
    from fog_drift_compensator.tune.space import read_yaml

    data = read_yaml(path, 'parameter file')  # a YAML fault in one line, before load_params
    pf = load_params(path)
    if pf.unknown:
        raise ConfigError(f'{path}: unknown parameter(s) {", ".join(pf.unknown)}')
    merged: dict = {}
    for key in ('/**', NODE_NAME, '/' + NODE_NAME):
        merged.update((data.get(key) or {}).get('ros__parameters') or {})
    return merged


def _typed(name: str, v: Any) -> Any:
    """A value with the parameter table's type (a double stays a float in YAML)."""
    from fog_drift_compensator.node_params import all_specs

    spec = all_specs().get(name)
    if spec is None:
        return v
    if spec.type == 'double' and not isinstance(v, bool) and isinstance(v, (int, float)):
        return float(v)
    if spec.type == 'integer':
        return int(v)
    if spec.type == 'string_array' and isinstance(v, str):
        return [s.strip() for s in v.split(',') if s.strip()]
    if isinstance(v, tuple):
        return list(v)
    if isinstance(v, np.generic):
        return v.item()
    return v


def node_yaml(values: dict[str, Any], header: str = '') -> str:
    """A node parameter file: ``fog_drift_compensator: ros__parameters: {values}``, after
    ``header`` as comment lines (wrapped at 88 columns)."""
    import yaml

    from fog_drift_compensator.node_params import NODE_NAME

    class Quoted(str):
        pass

    class Dumper(yaml.SafeDumper):
        pass

    # every string value quoted: rcl's parser reads a bare y, n, on or off as a bool (an
    # axes list [y] was refused by the node: "Sequence should be of same type")
    Dumper.add_representer(Quoted, lambda d, v: d.represent_scalar(
        'tag:yaml.org,2002:str', v, style="'"))

    def quoted(v: Any) -> Any:
        if isinstance(v, str):
            return Quoted(v)
        if isinstance(v, (list, tuple)):
            return [quoted(x) for x in v]
        return v

    body = {NODE_NAME: {'ros__parameters': {k: quoted(_typed(k, v))
                                            for k, v in values.items()}}}
    text = yaml.dump(body, Dumper=Dumper, default_flow_style=False, sort_keys=False)
    lines = [w for line in header.splitlines()
             for w in textwrap.wrap(line, 86, break_long_words=False, break_on_hyphens=False)]
    return ''.join(f'# {line}\n' for line in lines) + text


def journal_path(opts: TuneOptions) -> Path | None:
    """The study's journal file (``--storage PATH``, default ``OUT.journal``); None with a
    database URL."""
    if opts.storage and '://' in opts.storage:
        return None
    return Path(opts.storage) if opts.storage else Path(str(opts.out) + '.journal')


def open_storage(opts: TuneOptions):
    """Optuna storage of the study: SQLAlchemy URL, or a journal file (default next to out)."""
    import optuna
    from optuna.storages import JournalStorage
    from optuna.storages.journal import JournalFileBackend, JournalFileSymlinkLock

    if opts.storage and '://' in opts.storage:
        try:
            return optuna.storages.RDBStorage(opts.storage)
        except Exception as err:  # noqa: BLE001 - sqlalchemy / driver errors alike
            raise ConfigError(f'--storage {opts.storage}: {err}') from err
    path = journal_path(opts)
    assert path is not None
    path.parent.mkdir(parents=True, exist_ok=True)
    # a killed writer leaves its lock file: taken over after LOCK_GRACE_S (Optuna: 30 s)
    lock = JournalFileSymlinkLock(str(path), grace_period=LOCK_GRACE_S)
    return JournalStorage(JournalFileBackend(str(path), lock_obj=lock))


def trial_values(per_bag: list[dict[str, float]], metrics: list[str]) -> list[float]:
    """Mean over bags of every metric (NaN bags ignored; all NaN -> NaN)."""
    out = []
    for m in metrics:
        v = np.array([b[m] for b in per_bag], dtype=float)
        out.append(float(np.nanmean(v)) if np.any(np.isfinite(v)) else float('nan'))
    return out


def _finished(study) -> int:
    from optuna.trial import TrialState

    return sum(t.state in (TrialState.COMPLETE, TrialState.PRUNED, TrialState.FAIL)
               and t.user_attrs.get('why') != KILLED
               for t in study.get_trials(deepcopy=False))


def _requeue_stale(study, storage) -> int:
    """RUNNING trials of a killed run: mark them failed, queue their parameters again."""
    from optuna.trial import TrialState

    stale = [t for t in study.get_trials(deepcopy=False) if t.state == TrialState.RUNNING]
    for t in stale:
        storage.set_trial_user_attr(t._trial_id, 'why', KILLED)
        storage.set_trial_state_values(t._trial_id, TrialState.FAIL)
        study.enqueue_trial(t.params, user_attrs={'requeued_from': t.number})
    return len(stale)


def choose_best(study, metrics: list[str]):
    """The chosen trial: the best one; with several metrics the Pareto-front trial with the
    lowest first metric."""
    from optuna.trial import TrialState

    done = [t for t in study.get_trials(deepcopy=False) if t.state == TrialState.COMPLETE]
    if not done:
        return None
    if len(metrics) == 1:
        return min(done, key=lambda t: t.values[0])
    return min(study.best_trials, key=lambda t: t.values[0])


def same_score(a: float, b: float) -> bool:
    """True when two scores differ by no more than numerical noise (``SAME_RTOL``)."""
    return abs(a - b) <= SAME_RTOL * max(abs(a), abs(b))


def _about(bag: str, err: BaseException) -> str:
    """The error text naming ``bag`` once (the readers' messages start with the path)."""
    text = ' '.join(str(err).split()) or type(err).__name__
    return text if text.startswith(bag) else f'{bag}: {text}'


def check_bags(bags: list[str], values: dict[str, Any], dims: list) -> None:
    """Open every bag and find its Imu topic before any trial; BagReadError otherwise.

    The topic is ``imu_topic`` of ``values`` (the node's default without one), or each of
    its choices when the space samples it. A file that is not a bag (a CSV, a ``.mat``
    not converted yet), a corrupt bag or a missing or mistyped topic would fail every
    trial the same way.
    """
    from fog_drift_compensator.io.msgtypes import normalize_msgtype
    from fog_drift_compensator.io.reader import list_topics
    from fog_drift_compensator.node_params import bag_topic
    from fog_drift_compensator.replay import NODE_DEFAULTS

    topic = bag_topic(values.get('imu_topic', NODE_DEFAULTS['imu_topic']))
    searched = [d.choices for d in dims if d.name == 'imu_topic' and d.choices]
    wanted = [bag_topic(t) for t in searched[0]] if searched else [topic]
    for bag in bags:
        topics = list_topics(bag)  # BagReadError naming the bag and what it is not
        for t in wanted:
            if t not in topics:
                raise BagReadError(f'{bag}: no Imu topic {t!r} (imu_topic); topics: '
                                   + (', '.join(f'{k} ({m})' for k, m in sorted(topics.items()))
                                      or 'none'))
            if normalize_msgtype(topics[t]) != 'sensor_msgs/msg/Imu':
                raise BagReadError(f'{bag}: imu_topic {t!r} is {topics[t]}, not '
                                   'sensor_msgs/msg/Imu')


def _make_dirs(d: Path, what: str, made: list[Path]) -> None:
    """Create ``d`` and its missing parents; each directory created is appended to ``made``."""
    missing = []
    p = d
    while not p.exists() and p != p.parent:
        missing.append(p)
        p = p.parent
    if not p.is_dir():
        raise ConfigError(f'cannot write {what}: {str(p)!r} is not a directory')
    for m in reversed(missing):
        try:
            m.mkdir()
        except OSError as err:
            raise ConfigError(f'cannot write {what}: {err.strerror} (creating {str(m)!r})'
                              ) from err
        made.append(m)


def prepare_outputs(opts: TuneOptions) -> list[Path]:
    """Create the directories of ``--out`` and of the journal and check that ``--out``, the
    journal and ``--report`` can be written (``fileio.check_writable``), before any trial;
    return the directories created.

    An existing ``--out`` or journal must also open for appending (an immutable file
    would refuse the final rename). ConfigError names the option, the path and the
    reason; the directories created until then are removed again.
    """
    from fog_drift_compensator.fileio import check_writable

    files: dict[str, str | os.PathLike[str] | None] = {'--out': Path(opts.out)}
    journal = journal_path(opts)
    if journal is not None:
        files['--storage' if opts.storage else 'the journal of --out'] = journal
    made: list[Path] = []
    try:
        for option, path in files.items():
            _make_dirs(Path(path).parent, f'{option} {str(path)!r}', made)
        check_writable(files, {'--report': opts.report})
        for option, path in files.items():
            if os.path.exists(path):
                try:  # opened, not written
                    with open(path, 'ab'):
                        pass
                except OSError as err:
                    raise ConfigError(f'cannot write {option} {str(path)!r}: '
                                      f'{err.strerror}') from err
    except BaseException:
        remove_dirs(made)
        raise
    return made


def remove_dirs(made: list[Path]) -> None:
    """Remove the directories ``prepare_outputs`` created, deepest first, if still empty."""
    for d in reversed(made):
        try:
            d.rmdir()
        except OSError:
            pass  # something was written there: kept


def score_base(ex, bags: list[str], values: dict[str, Any], metrics: list[str],
               warned: set[str]) -> list[float]:
    """The base values' score on the tuning bags (mean over bags, as a trial's), scored
    before the study; the replay warnings of each bag are printed here, once.

    A bag that cannot be replayed with them stops the run (FogDriftError naming it): it
    would fail every trial the same way.
    """
    from fog_drift_compensator import fleet
    from fog_drift_compensator.tune.metrics import evaluate_bag_with_warnings

    futs = {ex.submit(evaluate_bag_with_warnings, bag, values, metrics): bag for bag in bags}
    per_bag: dict[str, dict[str, float]] = {}
    while futs:
        for f in fleet.wait_any(futs):
            bag = futs.pop(f)
            try:
                scores, warns = f.result()
            except ConfigError as err:
                raise ConfigError(_about(bag, err)) from err
            except Exception as err:  # noqa: BLE001 - a replay fault of this bag
                raise FogDriftError(_about(bag, err)) from err
            per_bag[bag] = scores
            warned.add(bag)
            for w in warns:
                _log(f'warning: {Path(bag).name}: {w}')
    return trial_values([per_bag[b] for b in bags], metrics)


def defaults_of(dims: list) -> dict[str, Any]:
    """The parameter table's default of every searched parameter (an unset one left out)."""
    from fog_drift_compensator.node_params import all_specs

    specs = all_specs()
    return {d.name: specs[d.name].default for d in dims if specs[d.name].default is not None}


def _scores(metrics: list[str], values) -> str:
    return ', '.join(f'{m} {v:.4g}' for m, v in zip(metrics, values, strict=True))


def _discard(study, storage, journal: Path | None, journal_new: bool) -> None:
    """A study this run created and in which no trial completed: nothing worth resuming, and
    left behind it would be resumed (or refuse other metrics) next time. The journal file
    this run created is removed; a study in an existing journal or a database is deleted."""
    import optuna
    from optuna.trial import TrialState

    if any(t.state == TrialState.COMPLETE for t in study.get_trials(deepcopy=False)):
        return
    if journal is not None and journal_new:
        journal.unlink(missing_ok=True)
        return
    try:
        optuna.delete_study(study_name=study.study_name, storage=storage)
    except Exception:  # noqa: BLE001 - already failing; the first error is the one to say
        pass


def run_tune(opts: TuneOptions) -> int:
    """Run (or resume) the study, write ``opts.out`` (and the report); exit code.

    Before any trial: the space, the bags (:func:`check_bags`) and the outputs
    (:func:`prepare_outputs`) are checked, and the base values (``--params``, else the
    defaults) are scored on the tuning bags (:func:`score_base`). ``opts.out`` gets the
    chosen trial's values only if they score better than the base values (beyond
    ``SAME_RTOL``); otherwise it holds the base values, with a ``warning:`` line and the
    header comment saying so. A failed run leaves no output, no journal and no directory
    of its own behind.
    """
    from fog_drift_compensator import fleet
    from fog_drift_compensator.tune.metrics import check_metrics
    from fog_drift_compensator.tune.space import check_values, load_space

    metrics = check_metrics(opts.metrics)
    dims = load_space(opts.space)
    bags = fleet.expand_bags(opts.bags)
    holdout = fleet.expand_bags(opts.holdout) if opts.holdout else []
    both = set(bags) & set(holdout)
    if both:
        raise ConfigError(f'bag in both the tuning set and --holdout: {", ".join(sorted(both))}')
    if opts.trials < 1:
        raise ConfigError(f'--trials must be >= 1, got {opts.trials}')
    if not str(opts.out).endswith(('.yaml', '.yml')):
        raise ConfigError(f'--out must be a .yaml file, got {opts.out!r}')
    base = base_values(opts.params)
    check_values(base)
    check_bags(bags + holdout, base, dims)
    journal = journal_path(opts)
    journal_new = journal is not None and not journal.exists()
    made = prepare_outputs(opts)
    track: dict[str, Any] = {'study': None, 'storage': None, 'done0': 0, 'written': False}
    try:
        return _run_study(opts, metrics, dims, bags, holdout, base, track)
    except BaseException:
        if track['study'] is not None and track['done0'] == 0 and not track['written']:
            _discard(track['study'], track['storage'], journal, journal_new)
        if not track['written']:
            remove_dirs(made)
        raise


def _run_study(opts: TuneOptions, metrics: list[str], dims: list, bags: list[str],
               holdout: list[str], base: dict[str, Any], track: dict[str, Any]) -> int:
    """The body of :func:`run_tune` once its inputs and outputs are checked; ``track``
    tells the caller what to clean up on a failure (the study, whether ``--out`` was
    written)."""
    import optuna
    from optuna.trial import TrialState

    from fog_drift_compensator import fleet
    from fog_drift_compensator.fileio import atomic_write_text
    from fog_drift_compensator.tune.metrics import evaluate_bag_with_warnings
    from fog_drift_compensator.tune.space import check_values, suggest

    base_name = f'the base values (--params {opts.params})' if opts.params else 'the defaults'
    ex = fleet.executor(opts.jobs, opts.scheduler)
    warned: set[str] = set()
    stop = False
    try:
        base_score = score_base(ex, bags, base, metrics, warned)
        _log(f'{base_name} on the tuning bags: {_scores(metrics, base_score)}')
        optuna.logging.set_verbosity(optuna.logging.WARNING)
        storage = open_storage(opts)
        track['storage'] = storage
        sampler = optuna.samplers.TPESampler(
            seed=opts.seed, n_startup_trials=min(10, max(2, opts.trials // 3)))
        directions = ['minimize'] * len(metrics)
        try:
            study = optuna.create_study(storage=storage, study_name=opts.study,
                                        sampler=sampler, directions=directions,
                                        load_if_exists=True)
        except ValueError as err:
            raise ConfigError(f'study {opts.study!r}: {err}') from err
        old = study.user_attrs.get('metrics')
        if old is not None and old != metrics:
            raise ConfigError(f'study {opts.study!r} was run with --metric {" ".join(old)}; '
                              'give the same metrics or another --study name')
        done0 = _finished(study)
        track['study'], track['done0'] = study, done0
        study.set_user_attr('metrics', metrics)
        study.set_user_attr('space', {d.name: [d.low, d.high, d.log, d.choices] for d in dims})
        if not opts.storage or '://' not in opts.storage:
            n = _requeue_stale(study, storage)
            if n:
                _log(f'resuming study {opts.study!r}: {n} interrupted trial(s) queued again')
        if done0:
            _log(f'study {opts.study!r}: {done0} trial(s) already done')
        width = max(1, opts.jobs) if not opts.scheduler else max(2, opts.jobs)
        # trials in flight: enough to keep every worker busy (one more while the last bags
        # of a trial leave workers idle), few enough that TPE sees most results before
        # sampling
        per_trial = math.ceil(width / len(bags)) + (1 if width > 1 else 0)
        running: dict[int, dict] = {}  # trial number -> {trial, values, futures}
        asked = done0
        best_txt = ''

        def finish(rec: dict, state=None, why: str = '') -> None:
            nonlocal best_txt
            trial = rec['trial']
            if state is None:
                per_bag = rec['per_bag']
                errs = [r for r in per_bag if 'error' in r]
                if errs:
                    state, why = TrialState.FAIL, errs[0]['error']
                else:
                    vals = trial_values(per_bag, metrics)
                    if not all(np.isfinite(vals)):
                        state, why = TrialState.FAIL, 'a metric is undefined on every bag'
                    else:
                        trial.set_user_attr('per_bag', {r['bag']: {m: r[m] for m in metrics}
                                                        for r in per_bag})
                        study.tell(trial, vals)
                        rec['values'] = vals
            if state is not None:
                if why:
                    trial.set_user_attr('why', why)
                study.tell(trial, state=state)
            b = choose_best(study, metrics)
            if b is not None:
                best_txt = _scores(metrics, b.values)
            k = _finished(study)
            what = (_scores(metrics, rec['values']) if state is None
                    else f'{state.name.lower()}: {why}')
            _log(f'trial {k} of {opts.trials}: {what}; best so far: {best_txt or "none"}')

        def submit_trial() -> None:
            nonlocal asked
            trial = study.ask()
            asked += 1
            values = dict(base)
            try:
                values.update(suggest(trial, dims))
                check_values(values)
            except ConfigError as err:
                finish({'trial': trial}, TrialState.PRUNED, f'refused: {err}')
                return
            except Exception as err:  # noqa: BLE001 - e.g. a categorical that changed
                finish({'trial': trial}, TrialState.FAIL, str(err))
                return
            rec = {'trial': trial, 'per_bag': [], 'futures': {}}
            running[trial.number] = rec
            for bag in bags:
                rec['futures'][ex.submit(evaluate_bag_with_warnings, bag, values,
                                         metrics)] = bag
            rec['submitted'] = True

        def collect(block: bool) -> None:
            futs = {f: n for n, r in running.items() for f in r['futures']}
            if not futs:
                return
            done = fleet.wait_any(futs) if block else [f for f in futs if f.done()]
            for f in done:
                rec = running[futs[f]]
                bag = rec['futures'].pop(f)
                try:
                    scores, warns = f.result()
                    rec['per_bag'].append({'bag': bag, **scores})
                    if bag not in warned:  # the first replay's warnings, once per bag
                        warned.add(bag)
                        for w in warns:
                            _log(f'warning: {Path(bag).name}: {w}')
                except ConfigError as err:
                    # the same for every trial (a truth metric on a bag without truth, a
                    # bad topic...): stop now rather than fail every trial
                    for r in running.values():
                        r['trial'].set_user_attr('why', str(err))
                        study.tell(r['trial'], state=TrialState.FAIL)
                    running.clear()
                    raise ConfigError(_about(bag, err)) from err
                except Exception as err:  # noqa: BLE001 - a failed bag fails its trial
                    rec['per_bag'].append({'bag': bag, 'error': _about(bag, err)})
                if not rec['futures']:
                    del running[rec['trial'].number]
                    finish(rec)

        try:
            while True:
                try:
                    while not stop and asked < opts.trials and len(running) < per_trial:
                        submit_trial()
                    if not running:
                        break
                    collect(block=True)
                except KeyboardInterrupt:
                    if stop or not running:
                        raise
                    stop = True
                    for n in [n for n, r in running.items() if not r.get('submitted')]:
                        rec = running.pop(n)  # interrupted while its bags were handed out
                        rec['trial'].set_user_attr('why', 'interrupted')
                        study.tell(rec['trial'], state=TrialState.FAIL)
                    _log(f'interrupted: waiting for {len(running)} running trial(s) '
                         '(Ctrl-C again to abandon them)')
        except KeyboardInterrupt:
            _log(f'interrupted: {len(running)} running trial(s) abandoned')
            for rec in running.values():
                rec['trial'].set_user_attr('why', 'interrupted')
                study.tell(rec['trial'], state=TrialState.FAIL)
            running.clear()
            stop = True
    finally:
        ex.close() if not stop else _close_quietly(ex)
    best = choose_best(study, metrics)
    if best is None:
        raise FogDriftError('no trial completed: nothing to write (see the trial messages)')
    tuned = {d.name: _param_value(d, best.params[d.name]) for d in dims}
    done = [t for t in study.get_trials(deepcopy=False) if t.state == TrialState.COMPLETE]
    best_txt = _scores(metrics, best.values)
    # the chosen trial must beat the base values on the first metric (the one that chose it)
    kept = (bool(np.isfinite(base_score[0])) and
            (best.values[0] >= base_score[0] or same_score(best.values[0], base_score[0])))
    if kept:
        chosen = {**defaults_of(dims), **base}
        header = (f'Written by fogdc tune: study {opts.study!r}. No trial beat {base_name} on '
                  f'the tuning bags ({_scores(metrics, base_score)} with {base_name}; best '
                  f'of {len(done)} trials: trial {best.number}, {best_txt}), so this file '
                  f'holds {base_name}, not tuned values.\nNot tuned: {", ".join(tuned)} at '
                  + ('the --params values, else their defaults' if opts.params
                     else 'their defaults')
                  + f'; base: {opts.params or "defaults"}')
    else:
        chosen = {**base, **tuned}
        header = (f'Written by fogdc tune: study {opts.study!r}, trial {best.number}, '
                  + ', '.join(f'{m} {v:.6g}' for m, v in zip(metrics, best.values, strict=True))
                  + f' ({base_name}: '
                  + ', '.join(f'{m} {v:.6g}' for m, v in zip(metrics, base_score, strict=True))
                  + f')\nTuned: {", ".join(tuned)}; base: {opts.params or "defaults"}')
    atomic_write_text(opts.out, node_yaml(chosen, header), 'parameter file')
    track['written'] = True
    if kept:
        _log(f'warning: no trial beat {base_name} on the tuning bags: {opts.out} holds '
             f'{base_name}, not tuned values')
        _log(f'best: trial {best.number} ({best_txt}), not better than {base_name} '
             f'({_scores(metrics, base_score)}): {base_name} -> {opts.out}')
    else:
        _log(f'best: trial {best.number} ({best_txt}) -> {opts.out}')
    if len(done) > 1 and all(same_score(t.values[0], done[0].values[0]) for t in done):
        _log(f'warning: all {len(done)} completed trials scored the same {metrics[0]} '
             f'({done[0].values[0]:.6g}, within numerical noise): the searched parameters '
             'do not change it on these bags')
    if opts.report or holdout:
        from fog_drift_compensator.tune.report import compare, write_report

        rows = compare(bags, holdout, base, {**base, **tuned}, metrics, opts)
        print(_compare_table(rows, metrics))
        if opts.report:
            write_report(opts.report, study, metrics, rows, best, tuned, opts,
                         base_score=base_score, kept=kept, base_name=base_name)
            _log(f'report: {opts.report}/index.md')
    return 130 if stop else 0


def _close_quietly(ex) -> None:
    try:
        ex.close()
    except Exception:  # noqa: BLE001 - already stopping
        pass


def _param_value(dim, v):
    if dim.type == 'string_array':
        return v.split(',')
    return v


def _compare_table(rows: list[dict], metrics: list[str]) -> str:
    from fog_drift_compensator.tune.metrics import METRIC_UNITS

    head = ['set', 'bag'] + [f'{m} {w} ({METRIC_UNITS[m]})' for m in metrics
                             for w in ('default', 'tuned')]
    lines = ['| ' + ' | '.join(head) + ' |', '|' + '---|' * len(head)]
    for r in rows:
        cells = [r['set'], r['bag']]
        for m in metrics:
            for w in ('default', 'tuned'):
                v = r.get(f'{m}_{w}')
                cells.append('' if v is None else f'{v:.4g}')
        if r.get('error'):
            cells.append(f"error: {r['error']}")
        lines.append('| ' + ' | '.join(cells) + ' |')
    return '\n'.join(lines)


def env_jobs() -> int:
    """Default --jobs: 1 (the machine is shared); ``FOGDC_JOBS`` overrides."""
    try:
        return max(1, int(os.environ.get('FOGDC_JOBS', '1')))
    except ValueError:
        return 1
