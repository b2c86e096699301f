#!/usr/bin/env python3
"""stress_stats: an external durian analyzer in Python, on the live bus.

It follows a running `durian sim --publish` over iceoryx2 shared memory and
computes what a rheologist asks of a steady shear flow beyond the built-in
`rheology` analyzer: the steady-state means (--from <= strain <= --to) of

    sigma_xy                 shear stress
    pressure                 p  = -(sigma_xx + sigma_yy) / 2   (rheology's sign:
                             the virial is tensile-positive, so p > 0 when jammed)
    n1                       N1 = sigma_xx - sigma_yy, first normal-stress difference
    mu                       <sigma_xy> / <p>, the macroscopic friction coefficient
    eta                      <sigma_xy> / shear_rate, the (contact) viscosity

each with a block-averaged standard error, and publishes them as durian.v1.Result
messages on `durian/<run>/results/<name>`, where `durian bus results`, the viewer
or any other reader sees them like those of a built-in analyzer.

Run it (a virtual environment with requirements.txt next to this file):

    python3 -m venv venv && venv/bin/pip install -r requirements.txt
    durian sim --publish --wait-subscribers 1 --run-id RUN ... &
    venv/bin/python stress_stats.py --live RUN --out DIR [--name stress_stats] \\
        [--from 0.5] [--to inf] [--every 0.05] [--wait 30] [--schema FILE] [--durian PATH]
    durian bus count RUN      # --wait-subscribers counts *frame* subscribers only

Start it before the simulation shears (observables have no history: what was
published before this process subscribed is not seen). It stops by itself at
the run's end (the `end` record) and on SIGINT/SIGTERM, with exit code 0; if
the simulator vanishes without an end (killed), it stops a few seconds later
with exit code 1, as `durian analyze --live` does. Every way out publishes a
last set of results with final=True and writes DIR/<name>.json with the means
("complete": true only when the run's end was seen).

Needs: Python >= 3.10 (protobuf 7 does), the PyPI packages `iceoryx2==0.10.0`
(exactly durian's iceoryx2 version: the shared-memory layout and service
metadata differ between versions) and `protobuf`; and the message schema, a
binary FileDescriptorSet
written by `durian schema --out FILE` (give it with --schema, or let this script
run `durian schema` itself: --durian, $DURIAN, `durian` on PATH, or the
repository's target/release/durian, in that order).

What it relies on from the Rust side (schema/src/bus.rs, schema/src/shm.rs):
service names `durian/<run>/<service>`; `observables` carries the #[repr(C)]
ObservablesRecord, lossless (the simulator waits for a full subscriber, up to
its --wait-limit); `run` and `end` carry protobuf bytes with history 1; `wake`
is an event notified after every frame and at the end. Every service is opened
with exactly the Rust builder's settings, since iceoryx2 refuses to connect
ports whose type names, sizes or QoS disagree.
"""

import argparse
import ctypes
import gc
import json
import math
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import iceoryx2 as iox2
from google.protobuf import descriptor_pb2, message_factory

# --- The shared-memory contract ---------------------------------------------


class ObservablesRecord(ctypes.Structure):
    """schema/src/shm.rs `ObservablesRecord`, field for field.

    iceoryx2 matches the payload by type name, size and alignment, so the
    name must be the one of Rust's #[type_name(...)] and the layout #[repr(C)]'s
    (2 u64, 13 f64, 3 u64, 1 f64, 1 u64, 1 f64, 1 u64: 176 bytes, 8-aligned, no padding).
    """

    _fields_ = (
        [("step", ctypes.c_uint64), ("contacts", ctypes.c_uint64)]
        + [
            (name, ctypes.c_double)
            for name in (
                "time strain tilt sigma_xx sigma_xy sigma_yy energy dissipation gamma"
                " max_overlap sigma_drag_xx sigma_drag_xy sigma_drag_yy"
            ).split()
        ]
        + [
            (name, ctypes.c_uint64)
            for name in "steps_taken steps_rejected force_evaluations".split()
        ]
        + [("step_dt", ctypes.c_double)]
        + [("solver_iterations", ctypes.c_uint64), ("solver_residual", ctypes.c_double)]
        # The record's number from the publisher: a jump means missed records.
        + [("sequence", ctypes.c_uint64)]
    )

    @staticmethod
    def type_name():
        # iceoryx2.get_type_name() prefers this over the Python class name.
        return "durian.v1.shm.ObservablesRecord"


assert ctypes.sizeof(ObservablesRecord) == 176 and ctypes.alignment(ObservablesRecord) == 8

# [u8] on the Rust side: iceoryx2.get_type_name(c_uint8) is "u8", a Dynamic
# (slice) payload of size 1, alignment 1, exactly what Rust registers.
Bytes = iox2.Slice[ctypes.c_uint8]

# The Rust side's constants (schema/src/bus.rs).
OBSERVABLE_BUFFER = 512
MAX_SUBSCRIBERS = 16
RESULTS_BUFFER = 256
# bus::RESULTS_HISTORY: a viewer that finds this service late still gets the
# last results (the final set included).
RESULTS_HISTORY = 32

# Longest wait for an event: the simulator notifies `wake` per frame, not per
# observable, so between frames hundreds of observables can queue up; 20 ms
# keeps the 512-deep buffer drained without spinning. (A full buffer stalls
# the simulator, and after its --wait-limit, 1 s, it drops our copies.)
WAIT = iox2.Duration.from_millis(20)
# No data for this long and no `end`: ask whether the simulator is still there.
SILENCE = 2.0


# --- Schema -------------------------------------------------------------------


def find_durian(explicit):
    for candidate in (explicit, os.environ.get("DURIAN"), shutil.which("durian")):
        if candidate:
            return candidate
    # analyzers/examples/python/ -> the repository root.
    built = Path(__file__).resolve().parents[3] / "target" / "release" / "durian"
    if built.exists():
        return str(built)
    sys.exit("stress_stats: no durian binary for the schema: give --schema FILE or --durian PATH")


def load_messages(schema, durian):
    """The message classes, built at run time from durian's own descriptors.

    No generated _pb2.py files: the FileDescriptorSet comes from the binary
    that publishes, so the Python side cannot drift from the Rust schema.
    """
    if schema is None:
        with tempfile.TemporaryDirectory() as tmp:
            out = Path(tmp) / "durian.fds"
            subprocess.run([find_durian(durian), "schema", "--out", str(out)], check=True)
            data = out.read_bytes()
    else:
        data = Path(schema).read_bytes()
    files = descriptor_pb2.FileDescriptorSet.FromString(data).file
    return message_factory.GetMessages(files)


# --- Statistics ---------------------------------------------------------------


class Blocks:
    """Running sums and block sums of several quantities, kept in lockstep.

    The mean is the plain sequential sum divided by the count, the same
    arithmetic as the Rust analyzers (`iter().sum() / n`), so it agrees with
    `rheology` bit for bit over the same samples. (Not math.fsum or, from
    Python 3.12, sum(), which compensate and so differ in the last bits.)

    The error is a blocking estimate: the stresses are correlated over many
    steps, so the naive sigma/sqrt(n) is far too small. Blocks start one
    sample long and double (neighbours merged) whenever there are MAX of them,
    so memory stays bounded however long the run. The error is the largest
    standard error of the block means over all block lengths that still leave
    MIN_BLOCKS blocks: it grows with the block length until blocks outlast the
    correlation time and then levels off, so the largest is the plateau or,
    for a window only a few correlation times long, the most honest bound
    there is. Cruder than rheology's autocorrelation-chosen block length, and
    noisier; it is not meant to reproduce its error bars.
    """

    MAX = 1024
    MIN_BLOCKS = 8

    def __init__(self, k):
        self.k = k
        self.n = 0
        self.total = [0.0] * k
        self.size = 1
        self.blocks = []
        self.current = [0.0] * k
        self.filled = 0

    def add(self, values):
        self.n += 1
        for i, v in enumerate(values):
            self.total[i] += v
            self.current[i] += v
        self.filled += 1
        if self.filled == self.size:
            self.blocks.append(self.current)
            self.current = [0.0] * self.k
            self.filled = 0
            if len(self.blocks) == self.MAX:
                self.blocks = self._merged(self.blocks)
                self.size *= 2

    @staticmethod
    def _merged(blocks):
        # An odd last block is dropped: every block must be equally long.
        return [[x + y for x, y in zip(blocks[j], blocks[j + 1])] for j in range(0, len(blocks) - 1, 2)]

    def _levels(self):
        """(block length, block sums) for every length with MIN_BLOCKS blocks."""
        blocks, size = self.blocks, self.size
        while len(blocks) >= self.MIN_BLOCKS:
            yield size, blocks
            blocks, size = self._merged(blocks), size * 2

    def mean(self, i):
        return self.total[i] / self.n if self.n else math.nan

    def error(self, i):
        """(standard error of the mean of quantity i, its block length); NaN if too few samples."""
        best = (math.nan, 0)
        for size, blocks in self._levels():
            nb = len(blocks)
            means = [b[i] / size for b in blocks]
            m = sum(means) / nb
            e = math.sqrt(sum((x - m) ** 2 for x in means) / (nb * (nb - 1)))
            if not e <= best[0]:  # also replaces the initial NaN
                best = (e, size)
        return best

    def ratio_error(self, i, j):
        """(jackknife error of mean_i / mean_j, block length), largest over lengths.

        A ratio of two correlated means: leaving one block out at a time
        carries the covariance of numerator and denominator along, which
        adding their relative errors would not.
        """
        best = (math.nan, 0)
        for size, blocks in self._levels():
            nb = len(blocks)
            si = sum(b[i] for b in blocks)
            sj = sum(b[j] for b in blocks)
            if any(sj == b[j] for b in blocks):
                continue
            r = [(si - b[i]) / (sj - b[j]) for b in blocks]
            m = sum(r) / nb
            e = math.sqrt((nb - 1) / nb * sum((x - m) ** 2 for x in r))
            if not e <= best[0]:
                best = (e, size)
        return best


SXY, P, N1 = 0, 1, 2  # column order in Blocks


class StressStats:
    """The analysis proper: it never touches the bus."""

    def __init__(self, name, start, stop, every, messages):
        self.name = name
        self.start, self.stop, self.every = start, stop, every
        self.Result = messages["durian.v1.Result"]
        self.Scalar = messages["durian.v1.Scalar"]
        self.Point = messages["durian.v1.SeriesPoint"]
        self.steady = Blocks(3)
        self.interval = [0, 0.0, 0.0, 0.0]  # count and sums since the last report
        self.info = None
        self.shear_rate = math.nan
        self.next_report = None
        self.last = None  # (step, time, strain) of the last observable
        self.first_strain = None
        self.seen = 0
        self.missing = 0  # steps absent from the observable sequence

    def run_info(self, info):
        self.info = info
        self.shear_rate = info.shear_rate
        if self.next_report is None:
            # On the same grid as the Rust analyzers' periodic reports.
            self.next_report = info.initial_strain + self.every

    def observe(self, o):
        """One ObservablesRecord; returns the Results due now (maybe none)."""
        if self.last is not None and self.info is not None and self.info.observable_interval:
            gap = o.step - self.last[0]
            if gap > self.info.observable_interval:
                self.missing += gap // self.info.observable_interval - 1
        self.last = (o.step, o.time, o.strain)
        self.seen += 1
        if self.first_strain is None:
            self.first_strain = o.strain
        values = (o.sigma_xy, -(o.sigma_xx + o.sigma_yy) / 2.0, o.sigma_xx - o.sigma_yy)
        iv = self.interval
        iv[0] += 1
        iv[1] += values[SXY]
        iv[2] += values[P]
        iv[3] += values[N1]
        # The same window test as rheology (from <= strain <= to), so the two
        # means cover the same samples.
        if self.start <= o.strain <= self.stop:
            self.steady.add(values)
        if self.next_report is None:
            self.next_report = self.every  # no RunInfo yet: assume strain 0 start
        # A hair of tolerance: 0.05 + 0.05 + 0.05 > 0.15 in floating point,
        # and the strain of the step meant to be on the grid is computed
        # differently again; without it, reports slip by one step.
        slack = 1e-9 * self.every
        if o.strain >= self.next_report - slack:
            while self.next_report - slack <= o.strain:
                self.next_report += self.every
            return self.report(final=False)
        return []

    def _result(self, quantity, final):
        step, t, strain = self.last
        return self.Result(
            analyzer=self.name,
            path=f"{self.name}/{quantity}",
            step=step,
            time=t,
            strain=strain,
            final=final,
        )

    def steady_values(self):
        """(quantity, mean, (error, block length), unit) of every steady-state mean."""
        s = self.steady
        sxy, p = s.mean(SXY), s.mean(P)
        e_sxy = s.error(SXY)
        out = [
            ("sigma_xy", sxy, e_sxy, "k/area"),
            ("pressure", p, s.error(P), "k/area"),
            ("n1", s.mean(N1), s.error(N1), "k/area"),
            ("mu", sxy / p if p else math.nan, s.ratio_error(SXY, P), ""),
        ]
        # The viscosity needs the imposed rate, known only from the RunInfo.
        if self.shear_rate and math.isfinite(self.shear_rate):
            rate = abs(self.shear_rate)
            out.append(("eta", sxy / self.shear_rate, (e_sxy[0] / rate, e_sxy[1]), "k tau_D/area"))
        return out

    def report(self, final):
        """The results of one report: series points, then the steady means."""
        if self.last is None:
            return []
        results = []
        # Series: the mean over the strain since the last report (all strains,
        # so the approach to steady state shows), one point per report.
        n, sxy, p, n1 = self.interval
        if n:
            for quantity, y in (
                ("sigma_xy", sxy / n),
                ("pressure", p / n),
                ("n1", n1 / n),
                ("mu", sxy / p if p else math.nan),
            ):
                r = self._result(quantity, final)
                r.point.CopyFrom(self.Point(x=self.last[2], y=y, x_label="strain", y_label=quantity))
                results.append(r)
            self.interval = [0, 0.0, 0.0, 0.0]
        # Means only once there is a window to speak of (rheology waits for 16).
        if self.steady.n >= 16:
            for quantity, mean, (error, _), unit in self.steady_values():
                r = self._result(f"steady/{quantity}", final)
                r.scalar.CopyFrom(self.Scalar(value=mean, error=error, label=quantity, unit=unit))
                results.append(r)
        return results

    def summary(self, run_id, reason, run_end=None):
        """The JSON summary; reason is why this analyzer stopped ("end",
        "interrupted", "publisher gone"), run_end the simulator's RunEnd."""
        def finite(x):
            # JSON has no NaN; null says "not known" as serde_json does.
            return x if isinstance(x, (int, float)) and math.isfinite(x) else None

        out = {
            "analyzer": self.name,
            # The RunInfo's id, as the Rust analyzers write: a replay (`durian
            # replay`, `bus play`) publishes under another bus id but keeps
            # the original run's, so live and replayed summaries agree.
            "run_id": self.info.run_id if self.info is not None else run_id,
            # As the Rust analyzers: complete when the stream ended with its end record.
            "complete": reason == "end",
            "reason": reason,
            "run_end": run_end.reason if run_end is not None else None,
            "window": [self.start, finite(self.stop)],
            "shear_rate": finite(self.shear_rate),
            "n": self.info.n if self.info is not None else None,
            "observables": self.seen,
            "missing_observables": self.missing,
            "first_strain": finite(self.first_strain),
            "last_strain": finite(self.last[2]) if self.last else None,
            "samples": self.steady.n,
        }
        for quantity, mean, (error, block), unit in self.steady_values():
            out[quantity] = {
                "mean": finite(mean),
                "error": finite(error),
                "block": block,  # samples per block the error came from
                "unit": unit,
            }
        return out


# --- The bus ----------------------------------------------------------------


class Stop:
    """SIGINT/SIGTERM as a flag the loop polls, so the exit is orderly.

    The iceoryx2 nodes are created with signal handling disabled (as durian's
    are), so Python's handlers here are the only ones; a blocking iceoryx2
    wait lasts at most WAIT, after which the flag is seen.
    """

    def __init__(self):
        self.signal = None
        for s in (signal.SIGINT, signal.SIGTERM):
            signal.signal(s, self._set)

    def _set(self, signum, _frame):
        if self.signal is not None:
            # A second one: the user means it, even if we seem stuck.
            raise KeyboardInterrupt
        self.signal = signum

    def __bool__(self):
        return self.signal is not None


class Bus:
    """This analyzer's iceoryx2 ports on one run, and their orderly removal."""

    def __init__(self, run_id, name, wait, stop):
        self.run_id = run_id
        # iceoryx2's info-level chatter ("No config file was loaded ...") off
        # unless IOX2_LOG_LEVEL asks for it, as durian's quiet_logs().
        iox2.set_log_level_from_env_or(iox2.LogLevel.Error)
        self.node = (
            iox2.NodeBuilder.new()
            .name(iox2.NodeName.new(f"durian-{name}"))
            .signal_handling_mode(iox2.SignalHandlingMode.Disabled)
            .create(iox2.ServiceType.Ipc)  # == Rust's ipc_threadsafe: same shm
        )
        # A killed earlier reader of this run would otherwise hold its slots
        # (max_subscribers) and files; durian's node() does the same.
        self._cleanup()
        self.services = []
        self.ports = []
        # Wait for the simulator: its `run` service is the first to exist.
        deadline = time.monotonic() + wait
        while True:
            try:
                run = self._bytes("run", history=1).open()
                break
            except Exception as e:  # PublishSubscribeOpenError (DoesNotExist, ...)
                if stop:
                    raise KeyboardInterrupt from None
                if time.monotonic() >= deadline:
                    raise TimeoutError(
                        f"no run {run_id!r} on the bus within {wait} s ({e!r}); "
                        "is `durian sim --publish` running?"
                    ) from None
                time.sleep(0.05)
        self.services.append(run)
        # Rust opens these with open_or_create and the same settings; so do we,
        # should the simulator be between creating one service and the next.
        end = self._bytes("end", history=1).open_or_create()
        wake = (
            self.node.service_builder(self._name("wake"))
            .event()
            .max_listeners(MAX_SUBSCRIBERS * 2)
            .max_notifiers(4)
            .open_or_create()
        )
        self.observables_service = (
            self.node.service_builder(self._name("observables"))
            .publish_subscribe(ObservablesRecord)
            .enable_safe_overflow(False)
            .subscriber_max_buffer_size(OBSERVABLE_BUFFER)
            .history_size(0)
            .max_publishers(1)
            .max_subscribers(MAX_SUBSCRIBERS)
            .open_or_create()
        )
        # The analyzer's own service: the settings of Rust's results_service(),
        # lossy so that a slow viewer never holds this analyzer up.
        results = (
            self.node.service_builder(self._name(f"results/{name}"))
            .publish_subscribe(Bytes)
            .enable_safe_overflow(True)
            .history_size(RESULTS_HISTORY)
            .subscriber_max_buffer_size(RESULTS_BUFFER)
            .max_publishers(1)
            .max_subscribers(MAX_SUBSCRIBERS)
            .open_or_create()
        )
        self.services += [end, wake, self.observables_service, results]
        # The results publisher comes first: a viewer can only follow a
        # service that exists, and the history keeps only the last results,
        # so it must exist before the observables subscription lets the
        # simulator start.
        # As Rust's ResultsPublisher: an encoded Result is usually < 4 KiB;
        # bigger ones make the publisher grow its segment in powers of two.
        self.publisher = (
            results.publisher_builder()
            .initial_max_slice_len(4096)
            .allocation_strategy(iox2.AllocationStrategy.PowerOfTwo)
            .create()
        )
        # `run` and `end` keep their last sample (history 1), so neither is
        # missed however late we connect; observables have no history, hence
        # "start before the shear".
        self.end = end.subscriber_builder().create()
        self.listener = wake.listener_builder().create()
        self.run = run.subscriber_builder().create()
        self.observables = self.observables_service.subscriber_builder().create()
        self.ports = [self.end, self.listener, self.run, self.observables, self.publisher]

    def _name(self, service):
        return iox2.ServiceName.new(f"durian/{self.run_id}/{service}")

    def _bytes(self, service, history):
        # Rust bytes_service(): [u8], safe overflow, history 1, buffer 1.
        return (
            self.node.service_builder(self._name(service))
            .publish_subscribe(Bytes)
            .enable_safe_overflow(True)
            .history_size(history)
            .subscriber_max_buffer_size(1)
            .max_publishers(1)
            .max_subscribers(MAX_SUBSCRIBERS)
        )

    def _cleanup(self):
        try:
            self.node.try_cleanup_dead_nodes()
        except Exception:
            pass  # only housekeeping

    @staticmethod
    def _take_bytes(subscriber):
        sample = subscriber.receive()
        if sample is None:
            return None
        data = bytes(sample.payload().as_memory_view())
        # Give the slot back now rather than whenever Python collects it: a
        # subscriber may only borrow a few samples at a time.
        sample.delete()
        return data

    def run_info(self):
        return self._take_bytes(self.run)

    def end_record(self):
        return self._take_bytes(self.end)

    def drain_observables(self):
        """Every ObservablesRecord queued now, copied out of shared memory."""
        out = []
        size = ctypes.sizeof(ObservablesRecord)
        while True:
            sample = self.observables.receive()
            if sample is None:
                return out
            record = ObservablesRecord()
            ctypes.memmove(ctypes.addressof(record), sample.payload_ptr, size)
            sample.delete()
            out.append(record)

    def publish(self, data):
        sample = self.publisher.loan_slice_uninit(len(data))
        ctypes.memmove(sample.payload_ptr, data, len(data))
        sample.assume_init().send()

    def wait(self):
        try:
            self.listener.timed_wait(WAIT)
        except Exception:
            # An interrupting signal surfaces as ListenerWaitError; the loop
            # looks at the stop flag next, so it is no error here.
            pass

    def publisher_alive(self):
        # A killed simulator's ports stay registered until someone cleans
        # its dead node away.
        self._cleanup()
        # A property in the Python binding (a method in Rust).
        return self.observables_service.dynamic_config.number_of_publishers > 0

    def close(self, linger=0.3):
        """Removes this process's ports and services from shared memory.

        Readers such as `durian bus results` poll every 20 ms or so; the
        linger lets them take the final results before the publisher goes
        (the Rust simulator lingers after its end record likewise). Then
        everything is deleted explicitly: a pyo3 object left to the
        interpreter's shutdown may never be dropped, and its files would stay
        in /dev/shm until another node cleans up after this (dead) one.
        """
        # History reaches a subscriber that joins late only when the
        # publisher updates its connections: keep doing so while lingering.
        until = time.monotonic() + linger
        while time.monotonic() < until:
            try:
                self.publisher.update_connections()
            except Exception:
                pass
            time.sleep(0.02)
        for port in reversed(self.ports):
            port.delete()
        self.ports = []
        # Port factories and nodes have no delete(): dropping the last
        # reference releases them (the service's files go with the last
        # user of the service).
        self.observables_service = self.publisher = self.end = self.run = None
        self.observables = self.listener = None
        self.services = []
        self.node = None
        gc.collect()


def write_json(path, summary):
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(".json.tmp")
    tmp.write_text(json.dumps(summary, indent=2) + "\n")
    os.replace(tmp, path)  # a reader never sees half a file


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--live", required=True, metavar="RUN_ID", help="the run to follow")
    ap.add_argument("--out", required=True, type=Path, help="directory for <name>.json")
    ap.add_argument("--name", default="stress_stats", help="analyzer name: results/<name>")
    ap.add_argument("--from", dest="start", metavar="STRAIN", type=float, default=0.5, help="steady state from this strain")
    ap.add_argument("--to", dest="stop", metavar="STRAIN", type=float, default=math.inf, help="... up to this strain")
    ap.add_argument("--every", type=float, default=0.05, help="strain between published reports")
    ap.add_argument("--wait", type=float, default=30.0, help="seconds to wait for the run to appear")
    ap.add_argument("--schema", help="FileDescriptorSet from `durian schema --out FILE`")
    ap.add_argument("--durian", help="durian binary to ask for the schema")
    args = ap.parse_args()
    if not args.every > 0:
        ap.error("--every must be positive")
    if not args.stop > args.start:
        ap.error(f"the window --from {args.start} --to {args.stop} is empty")

    # Signals first: a Ctrl-C while waiting for the run is a clean exit too.
    stop = Stop()
    messages = load_messages(args.schema, args.durian)
    RunInfo, RunEnd = messages["durian.v1.RunInfo"], messages["durian.v1.RunEnd"]
    stats = StressStats(args.name, args.start, args.stop, args.every, messages)
    json_path = args.out / f"{args.name}.json"

    try:
        bus = Bus(args.live, args.name, args.wait, stop)
    except KeyboardInterrupt:  # a signal while waiting for the run
        write_json(json_path, stats.summary(args.live, "interrupted"))
        return 0
    except TimeoutError as e:
        print(f"stress_stats: {e}", file=sys.stderr)
        return 1

    published_ok = True

    def publish(results):
        nonlocal published_ok
        for r in results:
            try:
                bus.publish(r.SerializeToString())
            except Exception as e:
                # The bus is for viewers: losing it must not stop the analysis.
                if published_ok:
                    print(f"stress_stats: publishing results failed: {e!r}", file=sys.stderr)
                published_ok = False

    reason = None
    end = None
    last_data = time.monotonic()
    try:
        while reason is None:
            if stop:
                reason = "interrupted"
                break
            if stats.info is None:
                data = bus.run_info()
                if data is not None:
                    stats.run_info(RunInfo.FromString(data))
            records = bus.drain_observables()
            for o in records:
                publish(stats.observe(o))
            if end is None:
                data = bus.end_record()
                if data is not None:
                    end = RunEnd.FromString(data)
                    continue  # drain once more before believing it
            elif not records:
                # The simulator sends the end after its last observable, and a
                # sample is in our queue once its send returns: after one more
                # empty drain nothing of this run can still come.
                reason = "end"
                break
            now = time.monotonic()
            if records:
                last_data = now
            elif now - last_data >= SILENCE:
                # Quiet, and no end: a simulator that waits for subscribers,
                # or one that was killed (then it never sends the end).
                if not bus.publisher_alive():
                    for o in bus.drain_observables():
                        publish(stats.observe(o))
                    reason = "publisher gone"
                    break
                last_data = now
            if not records:
                bus.wait()
        publish(stats.report(final=True))
    finally:
        # Whatever happened, what was computed so far is kept.
        if reason is None:  # an exception, or a second signal
            reason = "interrupted" if stop else "error"
        summary = stats.summary(args.live, reason, end)
        write_json(json_path, summary)
        bus.close()
    sxy = summary["sigma_xy"]
    run_end = f" (run: {summary['run_end']})" if summary["run_end"] else ""
    print(
        f"stress_stats: {reason}{run_end} at strain {summary['last_strain']}; "
        f"{summary['observables']} observables, {summary['samples']} in the window; "
        f"sigma_xy = {sxy['mean']} +- {sxy['error']}; {json_path}",
        file=sys.stderr,
    )
    # A vanished simulator is an error, as for `durian analyze --live`; the
    # end of the run and a requested stop are not.
    return 1 if reason == "publisher gone" else 0


if __name__ == "__main__":
    try:
        sys.exit(main())
    except KeyboardInterrupt:  # a second signal: the json is written all the same
        sys.exit(130)
