"""durian.open: frames, observables and results of a real log."""

import json
import math
import shutil
import subprocess

import numpy as np
import pytest

import durian


def test_frames_are_the_runs_particles_at_every_frame_strain(run_dir):
    log = durian.open(run_dir)
    run = log.run
    frames = list(log.frames())
    # Frames every 1e-3 of strain from 0 to the target, both ends included.
    assert len(frames) == round(run.target_strain / run.frame_strain) + 1
    steps = np.array([f.step for f in frames])
    assert (np.diff(steps) == run.frame_interval).all()
    for f in (frames[0], frames[-1]):
        assert f.n == run.n
        assert f.x.dtype == np.float64 and f.x.shape == (run.n,)
        np.testing.assert_array_equal(f.radius, run.radii)
        # Positions are wrapped into the sheared cell: |s1|, |s2| <= 1/2.
        s2 = f.y / f.ly
        s1 = (f.x - s2 * f.tilt) / f.lx
        assert np.abs(s1).max() <= 0.5 + 1e-12 and np.abs(s2).max() <= 0.5 + 1e-12
    assert frames[-1].strain == pytest.approx(run.target_strain)
    # uy is the whole displacement along y: its change is the wrapped change of y.
    dy = frames[-1].y - frames[0].y
    du = frames[-1].uy - frames[0].uy
    wrapped = dy - np.round((dy - du) / run.ly) * run.ly
    np.testing.assert_allclose(wrapped, du, atol=1e-9)


def test_a_frame_carries_the_observables_of_its_step(run_dir):
    log = durian.open(run_dir)
    obs = log.observables()
    assert obs.dtype.names[:3] == ("step", "time", "strain")
    assert len(obs) == log.run.target_strain / log.run.frame_strain * log.run.frame_interval + 1
    by_step = {int(s): i for i, s in enumerate(obs["step"])}
    for f in log.frames():
        row = obs[by_step[f.step]]
        for name in ("time", "strain", "tilt", "sigma_xx", "sigma_xy", "sigma_yy", "energy", "dissipation"):
            assert row[name] == getattr(f, name), name
    df = log.observables(dataframe=True)
    assert list(df.columns) == list(obs.dtype.names)
    np.testing.assert_array_equal(df["sigma_xy"].to_numpy(), obs["sigma_xy"])


def test_a_strain_window_gives_exactly_the_frames_inside_it(run_dir):
    log = durian.open(run_dir)
    every = list(log.frames())
    for a, b in [(0.1, 0.2), (0.2345, 0.2345), (0.0, 0.6), (0.55, 9.0)]:
        window = list(log.frames(strain=(a, b)))
        inside = [f for f in every if a <= f.strain <= b]
        assert window == inside, (a, b)
    assert len(list(log.frames(strain=(0.1, 0.2)))) == 101
    obs = log.observables(strain=(0.1, 0.2))
    assert obs["strain"].min() >= 0.1 and obs["strain"].max() <= 0.2
    with pytest.raises(ValueError, match="empty window"):
        list(log.frames(strain=(0.3, 0.2)))


def test_the_run_info_and_the_end(run_dir):
    log = durian.open(run_dir / "frames.mcap")
    assert log.run.n == 300 and log.run.drag == "mean" and log.run.shear_rate == 1e-2
    assert log.metadata["run_id"] == log.run.run_id
    assert log.end.reason == "completed" and log.end.strain == pytest.approx(0.6)
    items = list(log.items())
    assert isinstance(items[-1], durian.End)
    assert {type(i) for i in items} == {durian.Observables, durian.Frame, durian.End}
    assert log.complete and log.truncation is None


def test_a_truncated_log_is_read_up_to_the_cut_with_a_warning(run_dir, tmp_path):
    full = list(durian.open(run_dir).frames())
    data = (run_dir / "frames.mcap").read_bytes()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[: len(data) * 6 // 10])
    with pytest.warns(durian.TruncatedLogWarning, match="truncated or damaged after byte"):
        log = durian.open(cut)
        frames = list(log.frames())
    assert 0 < len(frames) < len(full)
    assert frames == full[: len(frames)]
    assert not log.complete and "last complete chunk" in log.truncation
    with pytest.warns(durian.TruncatedLogWarning):
        assert log.end is None


def test_bad_input_raises_an_error_that_says_what_is_wrong(tmp_path, run_dir):
    with pytest.raises(FileNotFoundError, match="nowhere.mcap"):
        durian.open(tmp_path / "nowhere.mcap")
    empty = tmp_path / "empty.mcap"
    empty.write_bytes(b"")
    with pytest.raises(durian.LogError, match="empty, not an MCAP log"):
        durian.open(empty)
    text = tmp_path / "notes.mcap"
    text.write_text("sigma_xy = 0.0123\n")
    with pytest.raises(durian.LogError, match="not an MCAP file"):
        durian.open(text)
    # An MCAP file of someone else's messages.
    from mcap.writer import Writer

    foreign = tmp_path / "foreign.mcap"
    with foreign.open("wb") as f:
        w = Writer(f)
        w.start()
        schema = w.register_schema("Pose", "jsonschema", b"{}")
        channel = w.register_channel("/robot/pose", "json", schema)
        w.add_message(channel, 0, b"{}", 0)
        w.finish()
    with pytest.raises(durian.NotADurianLog, match="'/robot/pose'.*'Pose'.*durian.v1"):
        durian.open(foreign)
    with pytest.raises(FileNotFoundError, match="durian analyze diffusion --log"):
        durian.open(run_dir).results("diffusion")


def test_an_analyzers_results_as_arrays_equal_its_summary(run_dir):
    results = durian.open(run_dir).results("rheology")
    summary = json.loads((run_dir / "rheology.json").read_text())
    assert results.summary == summary
    steady = results["steady/sigma_xy"]
    assert isinstance(steady, durian.Scalar)
    assert steady.value == summary["sigma_xy"]["mean"]
    assert steady.error == summary["sigma_xy"]["error"]
    assert results.stamps["rheology/steady/sigma_xy"][3] is True  # final
    series = results["sigma_xy"]
    assert isinstance(series, durian.Series) and series.x_label == "strain"
    assert len(series.x) == len(series.y) and (np.diff(series.x) > 0).all()
    assert results["rheology/sigma_xy"] == series
    with pytest.raises(KeyError, match="the paths are"):
        results["no/such/path"]


def test_maps_come_back_as_2d_arrays_on_their_grid(durian_bin, run_dir, tmp_path):
    out = tmp_path / "vf"
    subprocess.run([durian_bin, "analyze", "velocity_field", "--log", str(run_dir / "frames.mcap"),
                    "--out", str(out), "--param", "from=0.2", "--no-publish"], check=True, capture_output=True)
    shutil.copy(run_dir / "frames.mcap", out / "frames.mcap")
    results = durian.open(out).results("velocity_field")
    fields = [p for p in results if isinstance(results[p], durian.Field)]
    assert fields
    field = results[fields[0]]
    assert field.values.shape == (field.ny, field.nx)
    x, y = field.coordinates()
    assert x.shape == field.values.shape
    assert x[0, 1] - x[0, 0] == pytest.approx(field.e1_x)
    assert math.isfinite(field.values.sum())
