"""The Compensator's inputs (``fog_drift_compensator.inputs``): time base, held side inputs,
orientation rule; the batch calls (replay) and the streaming ones (the node) agree."""

from __future__ import annotations

import math

import numpy as np
from numpy.testing import assert_allclose, assert_array_equal

from fog_drift_compensator import inputs
from fog_drift_compensator.inputs import HeldInput, TimeBase, hold_last, stamps_s

S = 1_000_000_000  # ns per s


# ---------------------------------------------------------------- time base
def test_timebase_classifies_steps_and_rebases_a_loop():
    tb = TimeBase(jump_threshold_s=1.0, gap_factor=5.0, confirm=5)
    t = list(10.0 + np.arange(200) * 0.01)
    mapped = [tb.update(x) for x in t]
    assert all(e is None for _, e in mapped)
    assert_allclose(tb.nominal_rate_hz, 100.0, rtol=1e-6)
    assert tb.update(t[-1]) == (t[-1], inputs.EVENT_DUPLICATE)
    assert tb.update(t[-1] - 0.005)[1] == inputs.EVENT_BACKWARDS
    # bag loop: back to the first stamp -> mapped time continues one step after the last
    t_core, event = tb.update(10.0)
    assert event == inputs.EVENT_JUMP_BACKWARDS
    assert tb.epoch == 1
    assert_allclose(t_core, t[-1] + 0.01, rtol=0, atol=1e-9)
    t_core2, event = tb.update(10.01)
    assert event is None and t_core2 > t_core
    assert tb.update(10.21)[1] == inputs.EVENT_GAP  # 20 steps > 5 nominal steps
    events = [tb.update(10.21 + 0.02 * k)[1] for k in range(1, 8)]  # 50 Hz now
    assert events.count(inputs.EVENT_RATE_CHANGE) == 1
    assert_allclose(tb.nominal_rate_hz, 50.0, rtol=1e-6)
    assert tb.update(math.nan)[1] == inputs.EVENT_NON_FINITE_STAMP


def test_timebase_mapping_is_strictly_increasing_over_many_loops(rng):
    tb = TimeBase(jump_threshold_s=0.5)
    loop = np.cumsum(rng.uniform(0.004, 0.006, 300))
    mapped = [tb.update(float(x))[0] for _ in range(4) for x in loop]
    assert np.all(np.diff(mapped) > 0)
    assert tb.epoch == 3


def test_timebase_batch_equals_one_by_one_whatever_the_split(rng):
    """The node's batches and replay's chunks: same times, events and epochs."""
    t = np.concatenate([
        10.0 + np.cumsum(rng.uniform(0.004, 0.006, 400)),
        [12.0, 12.0, 11.999],  # duplicate, backwards
        13.0 + np.cumsum(np.full(300, 0.01)),  # gap, then a rate change
        5.0 + np.cumsum(np.full(200, 0.01)),  # clock reset
    ])
    one = TimeBase(1.0, 5.0, confirm=5)
    ref = [one.update(float(x)) for x in t]
    whole = TimeBase(1.0, 5.0, confirm=5)
    t_w, code_w, ep_w = whole.map(t)
    assert_array_equal(t_w, [r[0] for r in ref])
    assert [inputs.EVENTS[c - 1] if c else None for c in code_w] == [r[1] for r in ref]
    assert ep_w[-1] == 1 and np.all(np.diff(ep_w) >= 0)
    split = TimeBase(1.0, 5.0, confirm=5)
    cuts = np.sort(rng.choice(np.arange(1, t.size), 40, replace=False))
    parts = [split.map(p) for p in np.split(t, cuts)]
    assert_array_equal(np.concatenate([p[0] for p in parts]), t_w)
    assert_array_equal(np.concatenate([p[1] for p in parts]), code_w)
    assert_array_equal(np.concatenate([p[2] for p in parts]), ep_w)


def test_stamps_s_is_the_nodes_sec_plus_nanosec():
    ns = np.array([0, 1, 999_999_999, 1_700_000_123 * S + 456_789], dtype=np.int64)
    assert [float(x) for x in stamps_s(ns)] == [inputs.stamp_s(*divmod(int(v), S)) for v in ns]


# ---------------------------------------------------------------- held inputs
def test_held_value_only_looks_back():
    """A value stamped after the sample is not used for it; the timeout is an age."""
    h = HeldInput(1, timeout_s=0.5)
    h.extend(np.array([10, 20], dtype=np.int64) * S // 10, [1.0, 2.0])  # 1.0 s, 2.0 s
    q = np.array([0.9, 1.0, 1.5, 1.51, 1.99, 2.0, 2.5, 2.6]) * S
    out = h.lookup(q.astype(np.int64), 0)[:, 0]
    assert_array_equal(out[1:3], [1.0, 1.0])
    assert np.isnan(out[0])  # before the first value (the next one is in the future)
    assert np.all(np.isnan(out[3:5]))  # stale; the value at 2.0 s is not used early
    assert_array_equal(out[5:7], [2.0, 2.0])
    assert np.isnan(out[7])


def test_held_equal_stamps_take_the_last_and_arrival_order_is_free():
    st = np.array([1, 3, 2, 3, 4], dtype=np.int64) * S
    v = np.array([1.0, 3.0, 2.0, 3.5, 4.0])
    q = np.array([1, 2, 3, 4, 5], dtype=np.int64) * S
    out = hold_last(q, st, v, 10.0)
    assert_array_equal(out, [1.0, 2.0, 3.5, 4.0, 4.0])


def test_held_clock_epochs_match_the_imu_epochs():
    """Values before a reset serve only the samples before it; values after it (even when
    they arrive before the Imu stream jumps) only the samples after it."""
    h = HeldInput(1, timeout_s=1.0, jump_threshold_s=1.0)
    h.extend(np.array([100, 101, 102], dtype=np.int64) * S, [1.0, 2.0, 3.0])
    h.extend(np.array([100, 101], dtype=np.int64) * S, [10.0, 20.0])  # clock reset
    q = np.array([101, 101], dtype=np.int64) * S + S // 2
    assert_array_equal(h.lookup(q, [0, 1])[:, 0], [2.0, 20.0])
    assert h.lookup(q[:1], 2)[0, 0] == 20.0  # no epoch 2 of its own: its newest serves
    assert np.isnan(h.lookup(q[:1] - 10 * S, 1)[0, 0])  # before the epoch's first value


def test_held_streaming_with_prune_equals_batch(rng):
    """The node adds values one by one and prunes; replay adds them all at once."""
    st = np.concatenate([np.arange(0, 60) * S // 10, np.arange(0, 40) * S // 10])  # a loop
    v = rng.normal(size=(st.size, 3))
    batch = HeldInput(3, 0.25, 1.0)
    batch.extend(st, v)
    q = np.concatenate([np.arange(0, 600) * S // 100, np.arange(0, 400) * S // 100])
    ep = np.repeat([0, 1], [600, 400])
    want = batch.lookup(q, ep)
    stream = HeldInput(3, 0.25, 1.0)
    got = np.empty_like(want)
    j = 0
    for k in range(0, q.size, 7):  # batches of Imu samples, values up to 0.3 s ahead
        sl = slice(k, k + 7)
        while j < st.size and (st[j] <= q[sl][-1] + 3 * S // 10 or ep[k] > 0 and j < 60):
            stream.add(int(st[j]), v[j], int(ep[k]))
            j += 1
        stream.lookup(q[sl], ep[sl], out=got[sl])
        e = int(ep[sl][-1])
        stream.prune(int(q[sl][ep[sl] == e].max()), e)  # as the node: in the last epoch
    assert_array_equal(got, want)
    assert len(stream) < 10  # pruned


def test_held_without_own_clock_uses_the_given_epoch():
    h = HeldInput(1, timeout_s=0.5, own_clock=False)
    h.add(5 * S, 1.0, epoch=0)
    h.add(2 * S, 0.0, epoch=1)  # stamped in the new clock by the caller
    assert h.lookup([5 * S + 1], 0)[0, 0] == 1.0
    assert h.lookup([2 * S + 1], 1)[0, 0] == 0.0


# ---------------------------------------------------------------- orientation
def test_orientation_rows_is_the_scalar_rule():
    q = np.array([[0, 0, 0.6, 0.8], [0, 0, 0, 0], [math.nan, 0, 0, 1], [0, 0, 0, 1],
                  [0, 0, 0, 3.0]])
    cov0 = np.array([0.0, 0.0, 0.0, -1.0, 0.0])
    ok = [inputs.orientation_ok(*row, c) for row, c in zip(q, cov0, strict=True)]
    assert ok == [True, False, False, False, False]
    m = [0.0, 0.0, 0.0, 1.0]
    rows = inputs.orientation_rows(q, cov0, m)
    assert_array_equal(rows[0], q[0])
    assert_array_equal(rows[1:], np.tile(m, (4, 1)))
    nan_rows = inputs.orientation_rows(q, cov0, None)
    assert np.all(np.isnan(nan_rows[1:])) and np.all(nan_rows[0] == q[0])
    assert inputs.orientation_rows(q[1:], cov0[1:], None) is None


def test_imu_clock_stamps_after_the_last_imu_logged_before():
    clock = inputs.ImuClock()
    has, _, _ = clock.stamp([5])
    assert not has.any()  # before any Imu sample: dropped (the node ignores it too)
    clock.advance([10, 20, 30], [100, 200, 300], [0, 0, 1])
    has, st, ep = clock.stamp([9, 10, 25, 30, 99])
    assert_array_equal(has, [False, True, True, True, True])
    assert_array_equal(st[1:], [101, 201, 301, 301])  # 1 ns after: serves the next samples
    assert_array_equal(ep[1:], [0, 0, 1, 1])
    clock.advance([40], [400], 1)
    has, st, ep = clock.stamp([35, 40])
    assert has.all() and list(st) == [301, 401] and list(ep) == [1, 1]


def test_held_input_silent_across_a_reset_serves_the_new_epoch():
    """A side input that saw no reset (it resumed with later stamps) is not lost."""
    h = HeldInput(1, timeout_s=1.0, jump_threshold_s=1.0)
    h.add(10 * S, 1.0, 0)  # then silent while the Imu clock jumps 10 -> 5 s (epoch 1)
    assert np.isnan(h.lookup([5 * S], 1)[0, 0])  # the old value is "in the future"
    h.add(12 * S, 2.0, 1)  # resumes at 12 s: later than 10 s, so no reset of its own
    out = h.lookup(np.array([11, 12, 12] , dtype=np.int64) * S + S // 2, 1)[:, 0]
    assert np.isnan(out[0]) and out[1] == 2.0
    h.prune(12 * S + S // 2, 1)
    assert h.lookup([12 * S + S // 2], 1)[0, 0] == 2.0


def test_arrival_times_as_stamps_strictly_increase():
    """Receive times used as stamps: the callback's message timed after those queued
    behind it, or a burst within the float resolution of a stamp in seconds, were refused
    as duplicate or earlier stamps (11 of 7 500 samples lost at 400 Hz); now each is moved
    just after the one before, and the compensator sees every stamp later. A clock set
    back by more than the tolerance is left to the time base."""
    from fog_drift_compensator.inputs import (
        ARRIVAL_MIN_STEP_NS,
        ARRIVAL_REORDER_TOLERANCE_NS,
        increasing_arrivals,
        stamps_s,
    )

    t0 = 1_766_000_000 * 10**9
    recv = [t0, t0 + 2_500_000, t0 + 2_500_100, t0 + 2_400_000, t0 + 5_000_000]
    last = increasing_arrivals(recv, -1)
    assert recv[:2] == [t0, t0 + 2_500_000]
    assert recv[2] == recv[1] + ARRIVAL_MIN_STEP_NS and recv[3] == recv[2] + ARRIVAL_MIN_STEP_NS
    assert recv[4] == t0 + 5_000_000 and last == recv[4]
    assert np.all(np.diff(stamps_s(np.array(recv))) > 0)  # later also as float seconds
    nxt = [last - 1_000_000]  # the next batch's callback message, timed before the last
    assert increasing_arrivals(nxt, last) == last + ARRIVAL_MIN_STEP_NS
    back = [last - 2 * ARRIVAL_REORDER_TOLERANCE_NS]  # the clock set back: left as it is
    assert increasing_arrivals(back, last) == last - 2 * ARRIVAL_REORDER_TOLERANCE_NS
