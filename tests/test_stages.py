"""slam/stages.py: threaded stages give the inline loop's items in order; failures, Ctrl-C and a live drop policy."""
import itertools
import threading
import time

import pytest

from slam.stages import Stage, StageChain


def stages():
    seen = []

    def running_sum(x):  # stateful, as a multi-frame denoiser is: the order it sees the items in matters
        seen.append(x)
        time.sleep(0.002 * (x % 3))
        return sum(seen)

    def odd_only(x):
        time.sleep(0.001 * (x % 2))
        return x if x % 2 else None

    return [Stage("sum", running_sum), Stage("odd", odd_only)]


def test_threaded_stages_give_the_inline_items_in_order_and_time_each_stage():
    inline = list(StageChain(range(40), stages(), threaded=False))
    with StageChain(range(40), stages(), capacity=2) as chain:
        threaded = list(chain)
    assert threaded == inline and len(inline) == 20
    assert len(chain.times["source"].work_ms) == 41  # the last one found the end
    assert len(chain.times["sum"].work_ms) == 40 and len(chain.times["odd"].work_ms) == 40
    assert len(chain.times["sum"].wait_ms) == 40 and chain.dropped == 0


def test_a_slow_consumer_offline_waits_and_drops_nothing():
    with StageChain(range(30), [Stage("id", lambda x: x)], capacity=1) as chain:
        got = []
        for x in chain:
            time.sleep(0.005)
            got.append(x)
    assert got == list(range(30)) and chain.dropped == 0


def test_a_live_chain_drops_the_oldest_when_the_consumer_is_behind():
    def camera():
        for i in range(60):
            time.sleep(0.002)
            yield i

    with StageChain(camera(), [Stage("id", lambda x: x)], capacity=1, drop_oldest=True) as chain:
        got = []
        for x in chain:
            time.sleep(0.02)
            got.append(x)
    assert chain.dropped > 20 and len(got) + chain.dropped == 60
    assert got == sorted(got) and got[-1] == 59  # the newest, in order, up to the last one


@pytest.mark.parametrize("where", ["source", "stage"])
def test_a_failure_reaches_the_consumer_as_itself_and_every_thread_stops(where):
    def source():
        for i in itertools.count():
            if where == "source" and i == 5:
                raise ValueError("bad frame 5")
            yield i

    def work(x):
        if where == "stage" and x == 5:
            raise ValueError("bad frame 5")
        return x

    chain = StageChain(source(), [Stage("a", work), Stage("b", lambda x: x)])
    got = []
    with pytest.raises(ValueError, match="bad frame 5"):
        with chain:
            for x in chain:
                got.append(x)
    assert got == [0, 1, 2, 3, 4]
    assert not any(t.name.startswith("stage-") and t.is_alive() for t in threading.enumerate())


def test_ctrl_c_in_the_loop_stops_an_endless_source_at_once():
    chain = StageChain(itertools.count(), [Stage("slow", lambda x: time.sleep(0.01) or x)])
    t0 = time.perf_counter()
    with pytest.raises(KeyboardInterrupt):
        with chain:
            for x in chain:
                if x == 3:
                    raise KeyboardInterrupt
    assert time.perf_counter() - t0 < 2.0
    assert not any(t.name.startswith("stage-") and t.is_alive() for t in threading.enumerate())


def test_a_long_run_keeps_each_items_timings_in_a_few_bytes():
    """Every item's work and wait times are kept for the report's medians, so a 10-minute run at 30 Hz keeps
    ~18,000 of each per stage: packed doubles, not a list's 32 bytes a float."""
    import tracemalloc

    n = 20000
    tracemalloc.start()
    before = tracemalloc.get_traced_memory()[0]
    with StageChain(range(n), [Stage("id", lambda x: x)], threaded=False) as chain:
        for _ in chain:
            pass
    grown = tracemalloc.get_traced_memory()[0] - before
    tracemalloc.stop()
    samples = len(chain.times["source"].work_ms) + len(chain.times["id"].work_ms)
    assert samples == 2 * n + 1
    assert grown / samples < 12  # 8 bytes a sample and the array's slack; a list of floats would cost 32
