"""Analyzers in Python: subclass `durian.Analyzer`, write only the analysis.

    class StressMean(durian.Analyzer):
        name = "stress_mean"
        frames = False                  # the observables are enough
        defaults = {"from": 0.5}        # parameters: --param from=0.8

        def start(self, run):           # the RunInfo
            self.values = []
        def observables(self, o, out):  # every Observables record
            if o.strain >= self.params["from"]:
                self.values.append(o.sigma_xy)
        def report(self, out):          # every --report-strain, and at the end
            out.scalar("sigma_xy", sum(self.values) / len(self.values))
        def summary(self):              # NAME.json
            return {"sigma_xy": sum(self.values) / len(self.values)}

    if __name__ == "__main__":
        StressMean.main()

`main()` gives it the command line of durian's own analyzers (`--live
RUN_ID` or `--log FILE`, `--out DIR`, `--param KEY=VALUE`, `--config
launch.toml`, `--report-strain`, `--wait`, `--no-publish`), so a launch file
starts it as it starts `durian analyze NAME`. The base does the rest as
the Rust framework does: the results go to the bus (`durian/RUN/results/
NAME`, where the viewer and `durian bus results` see them) and to
`DIR/NAME.mcap`, the summary to `DIR/NAME.json` with the same envelope
(analyzer, run_id, complete, missed, note, units), and the exit status is
0 (read to the end), 1 (failed or the publisher vanished) or 3 (items
missed: partial results).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import signal
import sys
import time
import tomllib
from pathlib import Path

import numpy as np
from mcap.writer import CompressionType, Writer

from . import schema as sch
from .contract import EXIT, SUMMARY
from .items import End, Frame, Gap, Observables
from .live import Live, LiveError
from .log import METADATA_RUN, TOPIC_END, TOPIC_RESULTS, TOPIC_RUN, Log, log_time

EXIT_FAILED = EXIT["failed"]
EXIT_DEGRADED = EXIT["degraded"]

# Keys several summaries share, explained where a summary has them.
SHARED_UNITS = SUMMARY["shared_units"]


class Emitter:
    """Collects an analyzer's results, stamped with where the stream is."""

    def __init__(self, analyzer: str, messages: sch.Messages):
        self.analyzer = analyzer
        self._m = messages
        self.step, self.time, self.strain = 0, 0.0, 0.0
        self.final = False
        self.partial = False
        #: Reports asked for so far, this one included.
        self.reports = 0
        self.results = []

    def is_final(self) -> bool:
        return self.final

    def every(self, n: int) -> bool:
        """Whether this report is the first of every `n` (or the final one;
        n = 0: the final one only): the cadence for bulky results."""
        return self.final or (n > 0 and (self.reports - 1) % n == 0)

    def _push(self, path, kind, value):
        result = self._m[sch.RESULT](
            analyzer=self.analyzer,
            path=f"{self.analyzer}/{path}",
            step=self.step,
            time=self.time,
            strain=self.strain,
            final=self.final,
            partial=self.partial,
        )
        getattr(result, kind).CopyFrom(value)
        self.results.append(result)

    def scalar(self, path, value, error=0.0, label="", unit=""):
        self._push(path, "scalar", self._m[sch.PACKAGE + "Scalar"](
            value=value, error=error, label=label, unit=unit))

    def point(self, path, x, y, x_label="", y_label="", error=0.0):
        self._push(path, "point", self._m[sch.PACKAGE + "SeriesPoint"](
            x=x, y=y, error=error, x_label=x_label, y_label=y_label))

    def curve(self, path, x, y, y_error=(), x_label="", y_label="", log_x=False, log_y=False, label=""):
        self._push(path, "curve", self._m[sch.PACKAGE + "Curve"](
            x=_floats(x), y=_floats(y), y_error=_floats(y_error), x_label=x_label,
            y_label=y_label, log_x=log_x, log_y=log_y, label=label))

    def histogram(self, path, edges, counts, density=False, log_bins=False, samples=0,
                  x_label="", y_label=""):
        self._push(path, "histogram", self._m[sch.PACKAGE + "Histogram"](
            edges=_floats(edges), counts=_floats(counts), density=density, log_bins=log_bins,
            samples=samples, x_label=x_label, y_label=y_label))

    def field(self, path, values, basis="rectangular", origin=(0.0, 0.0), e1=(1.0, 0.0),
              e2=(0.0, 1.0), label="", x_label="", y_label=""):
        """A 2D map: `values[j, i]` is the node at origin + i e1 + j e2."""
        values = np.asarray(values, dtype=float)
        ny, nx = values.shape
        self._push(path, "field", self._m[sch.PACKAGE + "Field2D"](
            nx=nx, ny=ny, values=values.ravel().tolist(), basis=basis,
            origin_x=origin[0], origin_y=origin[1], e1_x=e1[0], e1_y=e1[1], e2_x=e2[0],
            e2_y=e2[1], label=label, x_label=x_label, y_label=y_label))


def _floats(values):
    return [float(v) for v in values]


class Analyzer:
    """The base of a Python analyzer; see the module's documentation."""

    #: The registered name: results under `NAME/...`, files NAME.mcap and NAME.json.
    name: str = ""
    #: Whether it reads frames (False: only the observables are subscribed).
    frames: bool = True
    #: Every parameter with its default (a --param not listed is refused).
    defaults: dict = {}

    def __init__(self, params=None):
        self.params = self.check_params(params or {})
        # The window keys left out follow the run (`fit_to_run`).
        self._given = set(params or {})

    def fit_to_run(self, run):
        """The window keys `from` and `to` left out, set from the run as
        durian's own analyzers set theirs: a run sheared from S0 to S is
        analysed over its last two thirds, S0 + (S - S0)/3 .. S (0.5 .. 1.5
        for the default shear to 1.5). A `to` whose default is infinite
        (the rest of the run) stays so. A `from` at or past the run's end
        is refused (ValueError), and so is a `to` given without `from` at
        or before the start the run gives."""
        s0, s = run.initial_strain, run.target_strain
        if not (math.isfinite(s0) and math.isfinite(s) and s > s0):
            return
        if "from" in self.defaults:
            if "from" not in self._given:
                self.params["from"] = float(f"{s0 + (s - s0) / 3:.11e}")
            elif self.params["from"] >= s:
                raise ValueError(
                    f"from = {self.params['from']}: the run ends at strain {s}, so this window holds no frame; "
                    f"give from below {s}, or leave the window's keys out: it then follows the run "
                    "(its last two thirds)")
        default_to = self.defaults.get("to")
        follows_end = isinstance(default_to, (int, float)) and math.isfinite(default_to)
        if follows_end and "to" not in self._given:
            self.params["to"] = s
        if follows_end and "from" in self.defaults and "from" not in self._given and "to" in self._given:
            start = self.params["from"]
            if self.params["to"] <= start:
                raise ValueError(
                    f"to = {self.params['to']}: the window's start follows the run, from = {start} "
                    "(a third into it), so this window is empty; give from too, or leave the window's "
                    "keys out: it then follows the run (its last two thirds)")

    @classmethod
    def check_params(cls, given: dict) -> dict:
        params = dict(cls.defaults)
        for key, value in given.items():
            if key not in cls.defaults:
                known = ", ".join(sorted(cls.defaults)) or "none"
                raise ValueError(f"{cls.name}: unknown parameter {key!r} (its parameters: {known})")
            default = cls.defaults[key]
            if isinstance(default, bool) or isinstance(value, bool):
                ok = isinstance(value, bool) and isinstance(default, bool)
            elif isinstance(default, (int, float)):
                ok = isinstance(value, (int, float))
                if ok and isinstance(default, float):
                    value = float(value)
            else:
                ok = default is None or isinstance(value, type(default))
            if not ok:
                raise ValueError(f"{cls.name}: {key} = {value!r}: expected a value like {default!r}")
            params[key] = value
        return params

    # --- what a subclass writes --------------------------------------------------

    def start(self, run):
        """The RunInfo, before any item."""

    def observables(self, o: Observables, out: Emitter):
        """One Observables record."""

    def frame(self, f: Frame, out: Emitter):
        """One frame (only if `frames` is True)."""

    def report(self, out: Emitter):
        """Results summarising the stream so far: every `report_strain` of
        strain and once more at the end (`out.is_final()`)."""

    def summary(self) -> dict:
        """The analyzer's own entries of NAME.json."""
        return {}

    def units(self) -> dict:
        """The unit or meaning of the summary's keys."""
        return {}

    # --- the framework -----------------------------------------------------------

    @classmethod
    def main(cls, argv=None):
        """The command line; exits with the analyzer's status."""
        ap = argparse.ArgumentParser(
            prog=cls.name, description=f"The {cls.name} analyzer over a durian run, live or from its log")
        source = ap.add_mutually_exclusive_group(required=True)
        source.add_argument("--log", type=Path, help="read this log (results go next to it unless --out says otherwise)")
        source.add_argument("--live", metavar="RUN_ID", help="subscribe to this live run on the bus")
        ap.add_argument("--out", type=Path, help="output directory for NAME.mcap and NAME.json (needed with --live)")
        ap.add_argument("--param", action="append", default=[], metavar="KEY=VALUE",
                        help="an analyzer parameter (a TOML value), repeatable")
        ap.add_argument("--config", type=Path, help="a launch file: the [[analyzer]] entry with this name gives the parameters")
        ap.add_argument("--report-strain", type=float, default=0.05, metavar="STRAIN",
                        help="strain between periodic reports (default 0.05)")
        ap.add_argument("--wait", type=float, default=60.0, metavar="SECONDS",
                        help="with --live: how long to wait for the run to appear (default 60)")
        ap.add_argument("--no-publish", action="store_true", help="do not publish the results on the bus")
        ap.add_argument("--schema", type=Path, help="with --live: the FileDescriptorSet of `durian schema --out FILE`")
        ap.add_argument("--durian", help="with --live: the durian binary to ask for the schema")
        args = ap.parse_args(argv)
        if not args.report_strain > 0:
            ap.error("--report-strain must be positive")
        try:
            params = cls._params(args)
            analyzer = cls(params)
        except ValueError as e:
            ap.error(str(e))
        if args.live is not None and args.out is None:
            ap.error("--live needs --out DIR")
        code = analyzer.run(
            log=args.log, live=args.live, out=args.out, report_strain=args.report_strain,
            publish=not args.no_publish, wait=args.wait, schema=args.schema, durian=args.durian)
        sys.exit(code)

    @classmethod
    def _params(cls, args) -> dict:
        params = {}
        if args.config is not None:
            try:
                doc = tomllib.loads(args.config.read_text())
            except (OSError, tomllib.TOMLDecodeError) as e:
                raise ValueError(f"launch file {args.config}: {e}") from None
            for entry in doc.get("analyzer", []):
                if entry.get("name") == cls.name:
                    params.update({k: v for k, v in entry.items() if k not in ("name", "command", "frames")})
        for kv in args.param:
            key, sep, text = kv.partition("=")
            if not sep:
                raise ValueError(f"--param {kv!r}: expected KEY=VALUE")
            try:
                value = tomllib.loads(f"v = {text}")["v"]
            except tomllib.TOMLDecodeError:
                value = text  # a bare word is a string, as for durian analyze
            params[key.strip()] = value
        return params

    def run(self, log=None, live=None, out=None, report_strain=0.05, publish=True, wait=60.0,
            schema=None, durian=None) -> int:
        """Runs over a log (path) or a live run (id); returns the exit status."""
        name = self.name
        stop = _Signals()
        try:
            if log is not None:
                source = Log(log)
                out = Path(out) if out is not None else source.path.parent
                messages = source.messages
                items = source.items()
                bus_id = source.run.run_id
            else:
                source = Live(live, wait, frames=self.frames, schema=schema, durian=durian)
                messages = source.messages
                items = source
                bus_id = live
            self.fit_to_run(source.run)
        except (OSError, LiveError, ValueError) as e:
            print(f"{name}: {e}", file=sys.stderr)
            return EXIT_FAILED
        except KeyboardInterrupt:
            print(f"{name}: interrupted by a signal", file=sys.stderr)
            return EXIT_FAILED
        out.mkdir(parents=True, exist_ok=True)
        recorder = _Recorder(out / f"{name}.mcap", messages)
        recorder.write(TOPIC_RUN, sch.RUN_INFO, sch.to_message(messages, source.run), 0.0)
        recorder.metadata(source.run)
        publisher = None
        if publish:
            try:
                from .bus import ResultsPublisher

                publisher = ResultsPublisher(bus_id, name)
            except Exception as e:
                print(f"{name}: warning: results not published on the bus: {e}", file=sys.stderr)
        self.start(source.run)
        em = Emitter(name, messages)
        missed = {"observables": 0, "frames": 0, "gaps": []}
        end = None
        error = None
        next_report = source.run.initial_strain + report_strain
        count = 0

        def flush():
            nonlocal publisher, count
            for r in em.results:
                data = r.SerializeToString()
                count += 1
                if publisher is not None:
                    try:
                        publisher.send(data)
                    except Exception as e:  # the bus is for viewers: never fatal
                        print(f"{name}: warning: publishing results failed: {e}", file=sys.stderr)
                        publisher = None
                recorder.write(TOPIC_RESULTS + name, sch.RESULT, r, r.time)
            em.results.clear()

        try:
            for item in items:
                if isinstance(item, Gap):
                    em.partial = True
                    missed[item.stream] += item.count
                    missed["gaps"].append(
                        {"stream": item.stream, "count": item.count, "after": item.after, "before": item.before})
                    continue
                if isinstance(item, End):
                    end = item
                    continue
                em.step, em.time, em.strain = item.step, item.time, item.strain
                if isinstance(item, Frame):
                    self.frame(item, em)
                else:
                    self.observables(item, em)
                # Reports on the stream this analyzer reads: frames, as the
                # Rust framework, or the observables when it reads no frames.
                paced = isinstance(item, Frame) == self.frames
                if paced and item.strain >= next_report:
                    em.reports += 1
                    self.report(em)
                    next_report += report_strain
                flush()
                if stop.signal is not None:
                    raise KeyboardInterrupt
        except KeyboardInterrupt:
            error = "interrupted by a signal"
        except LiveError as e:
            error = str(e)
        em.final = True
        em.reports += 1
        self.report(em)
        flush()
        if end is not None:
            recorder.write(TOPIC_END, sch.RUN_END, sch.to_message(messages, end), end.time)
        recorder.finish()
        if isinstance(source, Live):
            source.close()
        if publisher is not None:
            publisher.close(linger=0.5)
        gaps = bool(missed["gaps"])
        summary = dict(self.summary())
        taken = sorted(set(summary) & set(SUMMARY["envelope"]))
        if taken:
            print(f"durian: {name}: warning: the summary's keys {taken} are the framework's own; "
                  "the framework's values are written", file=sys.stderr)
        summary["analyzer"] = name
        summary["run_id"] = source.run.run_id
        summary["complete"] = error is None and end is not None and not gaps
        if gaps:
            summary["missed"] = missed
        note = getattr(source, "truncation", None)
        if note:
            summary["note"] = note
        units = {k: v for k, v in SHARED_UNITS.items() if k in summary}
        units.update(self.units())
        summary["units"] = units
        json_path = out / f"{name}.json"
        _write_json(json_path, summary)
        print(f"durian: {name}: {count} results in {recorder.path}, summary {json_path}", file=sys.stderr)
        if note:
            print(f"durian: {name}: warning: {note}", file=sys.stderr)
        if error is not None:
            print(f"{name}: {error} (what was computed up to then is in {json_path})", file=sys.stderr)
            return EXIT_FAILED
        if gaps:
            print(f"{name}: missed items of the live run: the results are partial and {json_path} says complete: false", file=sys.stderr)
            return EXIT_DEGRADED
        return 0


class _Signals:
    """SIGTERM as a request to stop, as SIGINT is (KeyboardInterrupt): the
    analyzer then writes what it has computed and says it is incomplete."""

    def __init__(self):
        self.signal = None
        if hasattr(signal, "SIGTERM"):
            try:
                signal.signal(signal.SIGTERM, self._set)
            except ValueError:
                pass  # not the main thread: leave signals alone

    def _set(self, signum, _frame):
        self.signal = signum


class _Recorder:
    """NAME.mcap: the run info, the results and the end record, as the Rust
    analyzers write it (durian's schemas, zstd chunks, one-second flushes
    so that a killed analyzer loses at most a second of its results)."""

    def __init__(self, path: Path, messages: sch.Messages):
        self.path = path
        self.file = path.open("wb")
        self.writer = Writer(self.file, chunk_size=1 << 20, compression=CompressionType.ZSTD)
        self.writer.start(profile="", library="durian-python")
        self.messages = messages
        self.schemas = {}
        self.channels = {}
        self.last_flush = time.monotonic()

    def _channel(self, topic, schema_name):
        if topic not in self.channels:
            if schema_name not in self.schemas:
                self.schemas[schema_name] = self.writer.register_schema(
                    schema_name, "protobuf", self.messages.descriptor_set)
            self.channels[topic] = self.writer.register_channel(topic, "protobuf", self.schemas[schema_name])
        return self.channels[topic]

    def metadata(self, run):
        values = {}
        for k, v in run.as_dict().items():
            if isinstance(v, (str, int, float)) and k != "config":
                values[k] = str(v)
        self.writer.add_metadata(METADATA_RUN, values)

    def write(self, topic, schema_name, message, time_):
        t = log_time(time_)
        self.writer.add_message(self._channel(topic, schema_name), t, message.SerializeToString(), t)
        if time.monotonic() - self.last_flush >= 1.0:
            self.writer.flush()
            self.last_flush = time.monotonic()

    def finish(self):
        self.writer.finish()
        self.file.close()


def _clean(value):
    """JSON has no NaN: non-finite numbers become null, as durian writes them."""
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, dict):
        return {k: _clean(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_clean(v) for v in value]
    if isinstance(value, np.ndarray):
        return _clean(value.tolist())
    if isinstance(value, np.generic):
        return _clean(value.item())
    return value


def _write_json(path: Path, summary: dict):
    tmp = path.with_suffix(".json.tmp")
    tmp.write_text(json.dumps(_clean(summary), indent=2, sort_keys=True) + "\n")
    os.replace(tmp, path)  # a reader never sees half a file
