"""durian.Analyzer: a plug-in is its analysis; the base does the rest."""

import json
import shutil
import subprocess
import sys

import numpy as np
import pytest

import durian
from conftest import REPO, sim_args

STRESS_STATS = REPO / "analyzers" / "examples" / "python" / "stress_stats.py"


def stress_stats(*args):
    return subprocess.run([sys.executable, str(STRESS_STATS), *args], capture_output=True, text=True)


def test_stress_stats_mean_equals_rheologys(run_dir, tmp_path):
    done = stress_stats("--log", str(run_dir / "frames.mcap"), "--out", str(tmp_path),
                        "--param", "from=0.2", "--no-publish")
    assert done.returncode == 0, done.stderr
    summary = json.loads((tmp_path / "stress_stats.json").read_text())
    rheology = json.loads((run_dir / "rheology.json").read_text())
    # The same samples summed in the same order: equal to the last bit.
    assert summary["sigma_xy"]["mean"] == rheology["sigma_xy"]["mean"]
    assert summary["complete"] is True and summary["analyzer"] == "stress_stats"
    assert summary["run_id"] == rheology["run_id"]
    assert summary["window"] == [0.2, None]  # to = inf, which JSON has not
    assert summary["mu"]["mean"] == pytest.approx(summary["sigma_xy"]["mean"] / summary["pressure"]["mean"])
    assert "window" in summary["units"]
    # Its results log reads back like a Rust analyzer's.
    shutil.copy(run_dir / "frames.mcap", tmp_path / "frames.mcap")
    results = durian.open(tmp_path).results("stress_stats")
    assert results["steady/sigma_xy"].value == summary["sigma_xy"]["mean"]
    assert results.stamps["stress_stats/steady/sigma_xy"][3] is True


def test_durian_reads_a_python_analyzers_log_as_complete(durian_bin, run_dir, tmp_path):
    assert stress_stats("--log", str(run_dir / "frames.mcap"), "--out", str(tmp_path),
                        "--no-publish").returncode == 0
    inspected = subprocess.run([durian_bin, "inspect", "--json", str(tmp_path / "stress_stats.mcap")],
                               capture_output=True, text=True, check=True)
    assert '"complete"' in inspected.stdout and "/durian/results/stress_stats" in inspected.stdout
    info = json.loads(inspected.stdout)
    assert info["complete"] is True, info


def test_stress_stats_live_equals_its_replay(durian_bin, tmp_path, run_id):
    out = tmp_path / "run"
    sim = subprocess.Popen(sim_args(durian_bin, out, strain=0.3, seed=6,
                                    extra=["--run-id", run_id, "--publish", "--wait-observables", "1"]))
    live = stress_stats("--live", run_id, "--out", str(tmp_path / "live"), "--param", "from=0.1")
    assert sim.wait(timeout=60) == 0
    assert live.returncode == 0, live.stderr
    replay = stress_stats("--log", str(out / "frames.mcap"), "--out", str(tmp_path / "replay"),
                          "--param", "from=0.1", "--no-publish")
    assert replay.returncode == 0, replay.stderr
    a = (tmp_path / "live" / "stress_stats.json").read_text()
    b = (tmp_path / "replay" / "stress_stats.json").read_text()
    assert a == b


def test_bad_parameters_are_refused_by_name(run_dir, tmp_path):
    done = stress_stats("--log", str(run_dir / "frames.mcap"), "--out", str(tmp_path), "--param", "form=0.2")
    assert done.returncode == 2 and "unknown parameter 'form'" in done.stderr and "from, to" in done.stderr
    done = stress_stats("--log", str(run_dir / "frames.mcap"), "--out", str(tmp_path), "--param", "from=early")
    assert done.returncode == 2 and "from = 'early'" in done.stderr
    done = stress_stats("--live", "x")
    assert done.returncode == 2 and "--live needs --out" in done.stderr
    assert not (tmp_path / "stress_stats.json").exists()


class FrameCount(durian.Analyzer):
    """A frame analyzer for the tests: mean square non-affine velocity."""

    name = "frame_count"
    defaults = {"from": 0.0}

    def start(self, run):
        self.v2 = []

    def frame(self, f, out):
        if f.strain >= self.params["from"]:
            self.v2.append(float(np.mean(f.vx**2 + f.vy**2)))
            out.point("v2", f.strain, self.v2[-1], x_label="strain", y_label="<v^2>")

    def report(self, out):
        out.scalar("frames", len(self.v2))
        out.curve("v2_curve", np.arange(len(self.v2)), self.v2)

    def summary(self):
        return {"frames": len(self.v2), "mean_v2": float(np.mean(self.v2)) if self.v2 else float("nan")}


def test_reports_come_every_report_strain_of_frames_and_at_the_end(run_dir, tmp_path):
    code = FrameCount({"from": 0.1}).run(log=run_dir / "frames.mcap", out=tmp_path, publish=False,
                                         report_strain=0.1)
    assert code == 0
    summary = json.loads((tmp_path / "frame_count.json").read_text())
    assert summary["frames"] == 501 and summary["complete"] is True
    shutil.copy(run_dir / "frames.mcap", tmp_path / "frames.mcap")
    log = durian.open(tmp_path)
    results = log.results("frame_count")
    scalars = [m for m in _results(log, "frame_count") if m.path == "frame_count/frames"]
    # Strain 0.6 with a report every 0.1: six periodic reports and the final one.
    assert len(scalars) == 7 and scalars[-1].final and not scalars[0].final
    assert results["frames"].value == 501
    assert len(results["v2"].x) == 501
    np.testing.assert_array_equal(results["v2_curve"].y, results["v2"].y)


def _results(log, name):
    from durian.log import Log, TOPIC_RESULTS

    sub = Log(log.path.parent / f"{name}.mcap")
    return [m for _, _, m, _ in sub._messages({TOPIC_RESULTS + name})]


def test_a_truncated_log_gives_an_incomplete_summary_with_a_note(run_dir, tmp_path):
    data = (run_dir / "frames.mcap").read_bytes()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[: len(data) // 2])
    with pytest.warns(durian.TruncatedLogWarning):
        code = FrameCount().run(log=cut, out=tmp_path, publish=False)
    assert code == 0
    summary = json.loads((tmp_path / "frame_count.json").read_text())
    assert summary["complete"] is False and "truncated" in summary["note"]
    assert 0 < summary["frames"] < 601


def test_a_python_analyzers_window_follows_the_run_as_durians_do(run_dir, tmp_path):
    # The run goes to strain 0.6: left out, `from` is a third into it, 0.2,
    # the window rheology was given explicitly, so the two agree to the bit.
    done = stress_stats("--log", str(run_dir / "frames.mcap"), "--out", str(tmp_path), "--no-publish")
    assert done.returncode == 0, done.stderr
    summary = json.loads((tmp_path / "stress_stats.json").read_text())
    rheology = json.loads((run_dir / "rheology.json").read_text())
    assert summary["window"] == [0.2, None]
    assert summary["sigma_xy"]["mean"] == rheology["sigma_xy"]["mean"]
    # A start the run never reaches is refused before anything is read.
    refused = stress_stats("--log", str(run_dir / "frames.mcap"), "--out", str(tmp_path / "late"),
                           "--param", "from=0.7", "--no-publish")
    assert refused.returncode == 1
    assert "from = 0.7: the run ends at strain 0.6" in refused.stderr, refused.stderr
    assert not (tmp_path / "late" / "stress_stats.json").exists()


def test_an_end_before_the_start_the_run_gives_is_refused():
    # As durian's own analyzers do: on a run to 0.6 the start left out is
    # 0.2, so `to = 0.1` alone is an empty window; with `from` given it is
    # the caller's window.
    class Window(durian.Analyzer):
        name = "window"
        defaults = {"from": 0.5, "to": 1.5}

    class Run:
        initial_strain, target_strain = 0.0, 0.6

    with pytest.raises(ValueError, match="to = 0.1: the window's start follows the run, from = 0.2"):
        Window({"to": 0.1}).fit_to_run(Run())
    given = Window({"from": 0.05, "to": 0.1})
    given.fit_to_run(Run())
    assert (given.params["from"], given.params["to"]) == (0.05, 0.1)
    late = Window({"to": 0.4})
    late.fit_to_run(Run())
    assert (late.params["from"], late.params["to"]) == (0.2, 0.4)
