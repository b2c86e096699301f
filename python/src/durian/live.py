"""A running simulation over the bus: `durian.live(run_id)`.

It yields what `Log.items()` yields for the log of the same run, item for
item and bit for bit: `Observables` and `Frame`s in step order (at equal
steps the observables first), then the `End`. Two things only the bus has:
a `Gap` when this reader fell behind past the simulator's wait limit (the
items it never got), and `PublisherGone` when the simulator vanished
without an end (killed), raised about a second after its last item.

Frames and observables are lossless: the simulator waits (up to its
`--wait-limit`) for a reader that falls behind, so iterate promptly. The
run must be subscribed before it shears (`durian sim --publish
--wait-subscribers 1` waits for the frame subscriber this opens).
"""

from __future__ import annotations

import ctypes
import gc
import math
import time
from collections import deque

import iceoryx2 as iox2
import numpy as np

from . import bus
from . import schema as sch
from .items import End, Frame, Gap, Observables, RunInfo

# Observables held beyond those up to the queued frame (the subscriber's own
# buffer holds more): memory stays bounded however far the reader lags.
OBSERVABLES_QUEUED = 64
WAIT = iox2.Duration.from_millis(50)


class LiveError(Exception):
    """The bus could not be read: no such run, or malformed data."""


class PublisherGone(LiveError):
    """The simulator vanished (killed?) without an end of stream."""


def live(run_id: str, wait: float = 60.0, frames: bool = True, observables: bool = True,
         schema=None, durian=None) -> "Live":
    """The live run `run_id`, waited for up to `wait` seconds.

    `frames=False` leaves the frames unsubscribed (the simulator's
    `--wait-subscribers` counts frame subscribers). The message classes come
    from `schema` (a file from `durian schema --out FILE`) or from the
    durian binary (`durian`: a path; else $DURIAN, $DURIAN_BIN_DIR, PATH).
    """
    return Live(run_id, wait, frames, observables, schema, durian)


class _Expect:
    """The next sequence number of a lossless stream and the last strain."""

    def __init__(self, strain):
        self.next = 0
        self.strain = strain

    def take(self, stream, sequence, strain):
        gap = None
        if sequence > self.next:
            gap = Gap(stream, sequence - self.next, self.strain, strain)
        self.next = max(self.next, sequence + 1)
        self.strain = strain
        return gap


class Live:
    def __init__(self, run_id, wait=60.0, frames=True, observables=True, schema=None, durian=None):
        self.run_id = run_id
        self.messages = sch.from_durian(schema, durian)
        self._ports = []
        self._services = []
        self.node = bus.node("durian-reader")
        deadline = time.monotonic() + wait
        while True:
            try:
                run_service = bus.bytes_service(self.node, run_id, "run").open()
                break
            except Exception:
                if time.monotonic() >= deadline:
                    self.close()
                    raise LiveError(
                        f"no run {run_id!r} appeared on the bus within {wait} s "
                        "(is `durian sim --publish` running?)"
                    ) from None
                time.sleep(0.02)
        # The run info first (from history), then the streams, frames last:
        # a simulator waiting for subscribers counts frame subscribers, so
        # once it starts, every stream of this reader is connected.
        end_service = bus.bytes_service(self.node, run_id, "end").open_or_create()
        wake = bus.wake_service(self.node, run_id)
        self._services += [run_service, end_service, wake]
        self._end_sub = end_service.subscriber_builder().create()
        self._listener = wake.listener_builder().create()
        run_sub = run_service.subscriber_builder().create()
        self._ports += [self._end_sub, self._listener, run_sub]
        data = None
        while data is None:
            data = bus.take_bytes(run_sub)
            if data is None:
                if time.monotonic() >= deadline + 2.0:
                    self.close()
                    raise LiveError(f"no run {run_id!r} appeared on the bus within {wait} s")
                self._wait()
        info = self._decode(sch.RUN_INFO, data)
        self.run = sch.record(info, RunInfo)
        self._obs_sub = self._obs_service = None
        if observables:
            self._obs_service = bus.observables_service(self.node, run_id)
            self._obs_sub = self._obs_service.subscriber_builder().create()
            self._services.append(self._obs_service)
            self._ports.append(self._obs_sub)
        self._frames_sub = self._frames_service = None
        if frames:
            self._frames_service = bus.frame_service(self.node, run_id)
            self._frames_sub = self._frames_service.subscriber_builder().create()
            self._services.append(self._frames_service)
            self._ports.append(self._frames_sub)
        self._obs_fields = [f.name for f in self.messages[sch.OBSERVABLES].DESCRIPTOR.fields]
        self._frame_fields = [f.name for f in self.messages[sch.FRAME].DESCRIPTOR.fields]
        self._queue_obs = deque()
        self._queue_frames = deque()
        self._gaps = deque()
        start = self.run.initial_strain
        self._expect_obs = _Expect(start)
        self._expect_frames = _Expect(start) if frames else None
        self._end = None
        self._tail_counted = False
        self._finished = False
        #: Frames received so far.
        self.received = 0
        self._last_data = time.monotonic()
        #: Without data for this long, the publisher's liveness is checked.
        self.silence = 0.5

    def __repr__(self):
        return f"durian.Live({self.run_id!r}, n={self.run.n})"

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    def __iter__(self):
        return self

    def __next__(self):
        if self._finished:
            raise StopIteration
        try:
            item = self._next()
        except BaseException:
            self.close()
            raise
        if item is None:
            self.close()
            raise StopIteration
        return item

    # --- reading ---------------------------------------------------------------

    def _decode(self, name, data):
        try:
            return self.messages.decode(name, data)
        except Exception as e:
            raise LiveError(f"malformed {name.split('.')[-1]} on the bus: {e}") from None

    def _wait(self):
        try:
            self._listener.timed_wait(WAIT)
        except Exception:
            pass  # an interrupting signal: the caller looks again

    def _frame(self, sample) -> Frame:
        header = sample.user_header().contents
        payload = sample.payload()
        n = header.n
        # The binding counts the slice in bytes or in elements, by version.
        if payload.len() not in (n, n * ctypes.sizeof(bus.Particle)):
            raise LiveError(
                f"malformed frame on the bus: the slice holds {payload.len()} units but the header says {n} particles")
        raw = (ctypes.c_char * (ctypes.sizeof(bus.Particle) * n)).from_address(payload.as_ptr())
        table = np.frombuffer(raw, dtype=np.float64).reshape(n, 7)
        fields = {
            "run_id": header.run_id.text(),
            "drag": header.drag.text(),
            "step": header.step,
        }
        for name in bus.FRAME_SCALARS:
            v = getattr(header, name)
            if not math.isfinite(v):
                raise LiveError(f"malformed frame on the bus: {name} = {v}")
            fields[name] = v
        if not (header.lx > 0 and header.ly > 0):
            raise LiveError(f"malformed frame on the bus: lx = {header.lx}, ly = {header.ly}")
        for k, column in enumerate(bus.PARTICLE_COLUMNS):
            fields[column] = table[:, k].copy()  # out of shared memory
        if not np.isfinite(table).all() or not (fields["radius"] > 0).all():
            raise LiveError("malformed frame on the bus: a particle value that is not finite")
        sample.delete()
        return Frame(sch.FRAME, {f: fields[f] for f in self._frame_fields})

    def _observables(self, sample):
        record = bus.ObservablesRecord()
        ctypes.memmove(ctypes.addressof(record), sample.payload_ptr, ctypes.sizeof(record))
        sample.delete()
        fields = {f: getattr(record, f) for f in self._obs_fields}
        for f, v in fields.items():
            if isinstance(v, float) and not math.isfinite(v):
                raise LiveError(f"malformed observables on the bus: {f} = {v}")
        return record.sequence, Observables(sch.OBSERVABLES, fields)

    def _drain(self, everything=False) -> bool:
        """Moves what the subscribers hold into the queues, one frame at a
        time (the rest stays in shared memory, so a slow reader makes the
        simulator wait instead of this process's memory grow)."""
        got = False
        if self._frames_sub is not None:
            while not self._queue_frames or everything:
                sample = self._frames_sub.receive()
                if sample is None:
                    break
                sequence = sample.user_header().contents.sequence
                frame = self._frame(sample)
                gap = self._expect_frames.take("frames", sequence, frame.strain)
                if gap is not None:
                    self._gaps.append(gap)
                self.received += 1
                self._queue_frames.append(frame)
                got = True
        if self._obs_sub is not None:
            newest = self._queue_frames[-1].step if self._queue_frames else None
            while True:
                caught_up = newest is None or (
                    self._queue_obs and self._queue_obs[-1].step >= newest
                )
                if caught_up and len(self._queue_obs) >= OBSERVABLES_QUEUED and not everything:
                    break
                sample = self._obs_sub.receive()
                if sample is None:
                    break
                sequence, o = self._observables(sample)
                gap = self._expect_obs.take("observables", sequence, o.strain)
                if gap is not None:
                    self._gaps.append(gap)
                self._queue_obs.append(o)
                got = True
        if self._end is None:
            data = bus.take_bytes(self._end_sub)
            if data is not None:
                self._end = self._decode(sch.RUN_END, data)
                got = True
        return got

    def _pop(self):
        if self._gaps:
            return self._gaps.popleft()
        o = self._queue_obs[0] if self._queue_obs else None
        f = self._queue_frames[0] if self._queue_frames else None
        if o is None and f is None:
            return None
        if f is None or (o is not None and o.step <= f.step):
            return self._queue_obs.popleft()
        return self._queue_frames.popleft()

    def _alive(self) -> bool:
        bus.cleanup(self.node)
        service = self._frames_service or self._obs_service
        if service is None:
            return True
        return service.dynamic_config.number_of_publishers > 0

    def _next(self):
        while True:
            if self._drain():
                self._last_data = time.monotonic()
            item = self._pop()
            if item is not None:
                return item
            if self._end is not None:
                # Everything published before the end is visible by now.
                self._drain()
                item = self._pop()
                if item is not None:
                    return item
                end = self._end
                if not self._tail_counted:
                    # What the publisher sent beyond what came: missed at the end.
                    self._tail_counted = True
                    if self._obs_sub is not None:
                        gap = self._expect_obs.take("observables", end.observables_published, end.strain)
                        if gap is not None:
                            self._gaps.append(gap)
                    if self._expect_frames is not None:
                        gap = self._expect_frames.take("frames", end.frames_published, end.strain)
                        if gap is not None:
                            self._gaps.append(gap)
                    # Transport counts: the end record then reads as the log's.
                    end.frames_published = 0
                    end.observables_published = 0
                    if self._gaps:
                        return self._gaps.popleft()
                self._finished = True
                self._let_go_of_end()
                return sch.record(end, End)
            if time.monotonic() - self._last_data >= self.silence:
                if not self._alive():
                    self._drain(everything=True)
                    item = self._pop()
                    if item is not None:
                        return item
                    raise PublisherGone(
                        f"the publisher of run {self.run_id!r} vanished (killed?) without an end "
                        f"of stream; {self.received} frames were received"
                    )
                self._last_data = time.monotonic()
            self._wait()

    def _let_go_of_end(self):
        """Every item before the end has been taken: the publisher waits for
        its lossless readers to let go of their subscriptions before it goes."""
        for name in ("_frames_sub", "_obs_sub", "_end_sub"):
            port = getattr(self, name)
            if port is not None:
                self._ports.remove(port)
                port.delete()
                setattr(self, name, None)

    def close(self):
        """Removes this reader's ports from shared memory (also done when the
        iteration ends). Python may never collect a port left to shutdown,
        and its files would stay in /dev/shm until another node cleans up."""
        for port in reversed(getattr(self, "_ports", [])):
            try:
                port.delete()
            except Exception:
                pass
        self._ports = []
        self._services = []
        self._frames_sub = self._obs_sub = self._end_sub = self._listener = None
        self._frames_service = self._obs_service = None
        self.node = None
        self._finished = True
        gc.collect()
