"""Concurrent calls from Python threads: same results as sequential calls, and the GIL is released
while posevote works."""
import threading
import time
from concurrent.futures import ThreadPoolExecutor

import numpy as np

import posevote
from conftest import make_votes


def test_concurrent_votes_match_sequential():
    inputs = [make_votes(num_points=1000, noise=0.003, seed=s) for s in range(8)]
    keys = ["voter/wvwv", "voter/ransac", "voter/meanshift"]
    expected = {(k, i): posevote.vote(k, *inp[1:]).positions for k in keys for i, inp in enumerate(inputs)}
    jobs = [(k, i) for k in keys for i in range(len(inputs))] * 3
    with ThreadPoolExecutor(max_workers=4) as pool:
        got = list(pool.map(lambda job: (job, posevote.vote(job[0], *inputs[job[1]][1:]).positions), jobs))
    for job, positions in got:
        np.testing.assert_array_equal(positions, expected[job])


def test_concurrent_pipeline_runs_match_sequential(oracle_pipeline, synthetic_objects):
    frames = [posevote.render_synthetic_frame(synthetic_objects, s, width=160, height=120) for s in range(4)]

    def run(f):
        return [(p.obj_id, p.R, p.t) for p in oracle_pipeline.run(
            f["rgb"], f["depth"], f["K"], synthetic_objects, label_map=f["label_map"],
            ground_truth=f["ground_truth"], frame_id=f["frame_id"])]
    expected = [run(f) for f in frames]
    with ThreadPoolExecutor(max_workers=4) as pool:
        got = list(pool.map(run, frames * 3))
    for i, poses in enumerate(got):
        for (obj, R, t), (obj_e, R_e, t_e) in zip(poses, expected[i % 4]):
            assert obj == obj_e
            np.testing.assert_array_equal(R, R_e)
            np.testing.assert_array_equal(t, t_e)


def test_the_gil_is_released_while_voting():
    _, points, offsets, _ = make_votes(num_points=2000, seed=1)
    ticks = []
    done = threading.Event()

    def counter():
        while not done.is_set():
            ticks.append(time.perf_counter())
            time.sleep(0.001)
    thread = threading.Thread(target=counter)
    start = time.perf_counter()
    thread.start()
    posevote.vote("voter/meanshift", points, offsets, threads=1)  # tens of ms of C++
    end = time.perf_counter()
    done.set()
    thread.join()
    during = [t for t in ticks if start < t < end]
    # With the GIL held the counter could not tick during the vote.
    assert end - start > 0.01 and len(during) >= 3
