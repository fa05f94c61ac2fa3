"""The GIL released while the engine computes, and no memory kept from call to call."""

import threading
import time

import numpy as np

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


def test_two_threads_run_two_models_at_once():
    pairs = [textured_pair(height=96, width=224, shift=s, seed=s) for s in (3, 6)]
    models = [gastereo.Model(device="cpu", threads=1) for _ in pairs]
    alone = [m.infer(*p) for m, p in zip(models, pairs)]  # the first call builds the graph
    results, spans = [None, None], [None, None]
    start = threading.Barrier(2)

    def work(i):
        start.wait()
        began = time.perf_counter()
        results[i] = models[i].infer(*pairs[i])
        spans[i] = (began, time.perf_counter())

    threads = [threading.Thread(target=work, args=(i,)) for i in range(2)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert all(np.array_equal(a, b) for a, b in zip(alone, results))
    # Started together, the calls overlap: each began before the other returned, which a call
    # holding the GIL throughout would not allow. (No speed ratio: that is the benchmarks' job.)
    (a0, a1), (b0, b1) = spans
    assert a0 < b1 and b0 < a1, f"the calls ran one after the other: {spans}"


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
