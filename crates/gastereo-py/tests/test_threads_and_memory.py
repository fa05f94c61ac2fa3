"""The GIL released while the engine computes, and no memory kept from call to call."""

import os
import threading
import time

import numpy as np
import pytest

import gastereo
from conftest import textured_pair


def test_python_runs_while_the_engine_computes():
    model = gastereo.Model(device="cpu", threads=1)
    pair = textured_pair(height=96, width=224)
    model.infer(*pair)  # the first call builds the graph
    ticks = [0]
    running = threading.Event()
    stop = threading.Event()

    def tick():
        running.set()
        while not stop.is_set():
            ticks[0] += 1

    ticker = threading.Thread(target=tick)
    ticker.start()
    running.wait()
    started = time.perf_counter()
    model.infer(*pair)
    during = ticks[0]
    took = time.perf_counter() - started
    stop.set()
    ticker.join()
    # With the GIL held through the call, the ticker would stand still until it returned.
    assert during > 1000, f"{during} ticks in {took:.2f} s of inference"


@pytest.mark.skipif((os.cpu_count() or 1) < 2, reason="needs two cores")
def test_two_threads_run_two_models_at_once():
    pairs = [textured_pair(height=96, width=224, shift=s, seed=s) for s in (3, 6)]
    models = [gastereo.Model(device="cpu", threads=1) for _ in pairs]
    for m, p in zip(models, pairs):
        m.infer(*p)  # the first call builds the graph
    results = [None, None]

    def work(i):
        results[i] = models[i].infer(*pairs[i])

    def in_turn():
        for i in range(2):
            work(i)

    def together():
        threads = [threading.Thread(target=work, args=(i,)) for i in range(2)]
        for t in threads:
            t.start()
        for t in threads:
            t.join()

    def best_of_three(run):
        times = []
        for _ in range(3):
            started = time.perf_counter()
            run()
            times.append(time.perf_counter() - started)
        return min(times)

    one_after_the_other = best_of_three(in_turn)
    alone = list(results)
    at_once = best_of_three(together)
    assert all(np.array_equal(a, b) for a, b in zip(alone, results))
    # One thread each on two cores: together takes about as long as one of them.
    assert at_once < 0.8 * one_after_the_other, f"{at_once:.2f} s together, {one_after_the_other:.2f} s in turn"


def resident_bytes():
    with open("/proc/self/statm") as f:
        return int(f.read().split()[1]) * 4096


def test_two_hundred_calls_do_not_grow_memory(pair):
    model = gastereo.Model(device="cpu")
    for _ in range(20):
        gastereo.infer(*pair, device="cpu")
        model.infer(*pair)
    before = resident_bytes()
    for _ in range(100):
        gastereo.infer(*pair, device="cpu")
        model.infer(*pair)
    grown = resident_bytes() - before
    assert grown < 16 << 20, f"resident memory grew by {grown / 2**20:.1f} MiB over 200 calls"
