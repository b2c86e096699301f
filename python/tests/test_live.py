"""durian.live: a running simulation over the bus, item for item as its log."""

import os
import signal
import subprocess
import time

import pytest

import durian
from conftest import sim_args


def test_live_items_equal_the_logs_bit_for_bit(durian_bin, tmp_path, run_id):
    out = tmp_path / "run"
    sim = subprocess.Popen(sim_args(durian_bin, out, strain=0.2, seed=4,
                                    extra=["--run-id", run_id, "--publish", "--wait-subscribers", "1"]))
    try:
        with durian.live(run_id, wait=30) as run:
            assert run.run.run_id == run_id and run.run.n == 300
            items = list(run)
    finally:
        assert sim.wait(timeout=60) == 0
    logged = list(durian.open(out).items())
    assert len(items) == len(logged)
    for a, b in zip(items, logged):
        assert a == b
    assert isinstance(items[-1], durian.End) and items[-1].reason == "completed"
    assert not any(isinstance(i, durian.Gap) for i in items)


def test_a_killed_simulator_is_reported_after_what_it_sent(durian_bin, tmp_path, run_id):
    # Long enough that it is still shearing when it is killed.
    sim = subprocess.Popen(sim_args(durian_bin, tmp_path / "run", strain=50.0, seed=5,
                                    extra=["--run-id", run_id, "--publish", "--wait-subscribers", "1"]))
    frames = 0
    try:
        with pytest.raises(durian.PublisherGone, match=f"publisher of run '{run_id}' vanished"):
            for item in durian.live(run_id, wait=30):
                if isinstance(item, durian.Frame):
                    frames += 1
                    if frames == 20:
                        os.kill(sim.pid, signal.SIGKILL)
    finally:
        sim.kill()
        sim.wait()
    assert frames >= 20


def test_no_such_run_is_an_error_naming_it(durian_bin):
    t = time.monotonic()
    with pytest.raises(durian.LiveError, match="no run 'nobody-runs-this' appeared on the bus within 0.5 s"):
        durian.live("nobody-runs-this", wait=0.5)
    assert time.monotonic() - t < 10


def test_a_reader_far_behind_a_finished_publisher_still_gets_the_end(durian_bin, tmp_path, run_id):
    # A replay is done while its slow reader still has a full buffer of
    # frames to work through; the publisher stays until the reader has
    # taken the end. (With a publisher that left 200 ms after its end
    # record, this reader got every frame, then "vanished".)
    out = tmp_path / "run"
    subprocess.run(sim_args(durian_bin, out, strain=0.013, seed=6), check=True)
    play = subprocess.Popen([durian_bin, "bus", "play", "--run-id", run_id, "--wait-subscribers", "1",
                             str(out / "frames.mcap")], stderr=subprocess.DEVNULL)
    items = []
    try:
        for item in durian.live(run_id, wait=30):
            if isinstance(item, durian.Frame):
                time.sleep(0.4)
            items.append(item)
    finally:
        assert play.wait(timeout=60) == 0
    assert isinstance(items[-1], durian.End)
    assert items == list(durian.open(out).items())
