"""Reading a durian MCAP log: `durian.open(path)`.

The log is read front to back one whole record at a time, as durian's own
reader does: a file cut off while it was written (a killed simulator)
yields exactly the messages of its complete chunks, with a
`TruncatedLogWarning`, and a file that is not a durian log is refused with
an error that says why.

Log time is simulation time (`round(time * 1e9)`, one tau_D per second) and
grows with strain, so `frames(strain=(a, b))` decodes no message before `a`
and stops after `b`.
"""

from __future__ import annotations

import io
import json
import math
import struct
import warnings
from pathlib import Path

import numpy as np
from mcap.data_stream import ReadDataStream
from mcap.records import Channel, Chunk, Message, Metadata, Schema
from mcap.stream_reader import breakup_chunk

from . import schema as sch
from .contract import LOG
from .items import End, Frame, Observables, RunInfo
from .results import Results

MAGIC = b"\x89MCAP0\r\n"
TOPIC_RUN = LOG["topic_run"]
TOPIC_OBSERVABLES = LOG["topic_observables"]
TOPIC_FRAMES = LOG["topic_frames"]
TOPIC_END = LOG["topic_end"]
TOPIC_RESULTS = LOG["topic_results"]
METADATA_RUN = LOG["metadata_run"]

# MCAP opcodes (the specification's numbers).
_FOOTER, _SCHEMA, _CHANNEL, _MESSAGE, _CHUNK, _METADATA, _DATA_END = 2, 3, 4, 5, 6, 12, 15

_KINDS = {
    sch.RUN_INFO: RunInfo,
    sch.OBSERVABLES: Observables,
    sch.FRAME: Frame,
    sch.RESULT: None,  # read by results()
    sch.RUN_END: End,
}


class LogError(Exception):
    """A file that cannot be read as a durian log; the message names it."""


class NotADurianLog(LogError):
    """An MCAP file whose channels are not durian's messages."""


class TruncatedLogWarning(UserWarning):
    """The log ends (or is damaged) before its footer: what it holds up to
    its last complete chunk was read."""


def log_time(time: float) -> int:
    """Simulation time (tau_D) to MCAP log time (ns), as durian writes it."""
    return int(round(time * 1e9)) if math.isfinite(time) and time > 0 else 0


def open(path) -> Log:  # noqa: A001 (durian.open, like the builtin, opens a file)
    """The log at `path`: a `frames.mcap`, an analyzer's `NAME.mcap`, or a
    run directory (its `frames.mcap`)."""
    return Log(path)


class Log:
    """A durian log: `run` (RunInfo), `frames()`, `observables()`, `items()`,
    `end`, and `results(analyzer)` of the analyzers run beside it."""

    def __init__(self, path):
        path = Path(path)
        if path.is_dir():
            path = path / "frames.mcap"
        self.path = path
        with path.open("rb") as f:  # FileNotFoundError names the path
            head = f.read(len(MAGIC))
        self.size = path.stat().st_size
        if not head:
            raise LogError(f"{path}: the file is empty, not an MCAP log")
        if head != MAGIC[: len(head)] or len(head) < len(MAGIC):
            raise LogError(f"{path}: not an MCAP file (it does not start with the MCAP magic bytes)")
        self.messages: sch.Messages | None = None
        self.metadata: dict | None = None
        #: Why reading stopped before the footer (None for a complete log
        #: read to its end, or before it has been read to its end).
        self.truncation: str | None = None
        self.complete = False
        self._end: End | None = None
        self._end_scanned = False
        self.run = self._first_run_info()

    def __repr__(self):
        return f"durian.Log({str(self.path)!r}, run_id={self.run.run_id!r}, n={self.run.n})"

    # --- what the log holds --------------------------------------------------

    def _first_run_info(self) -> RunInfo:
        for topic, kind, message, _ in self._messages(topics={TOPIC_RUN}, warn=False):
            return sch.record(message, kind)
        why = f" ({self.truncation})" if self.truncation else ""
        raise LogError(f"{self.path}: the log holds no RunInfo (no {TOPIC_RUN} message{why})")

    def items(self, strain=None):
        """Observables, frames and the end record in log order, as the live
        bus delivers them (`strain=(a, b)`: only those with a <= strain <= b,
        and the end)."""
        topics = {TOPIC_OBSERVABLES, TOPIC_FRAMES, TOPIC_END}
        for topic, kind, message, _ in self._messages(topics, strain):
            item = sch.record(message, kind)
            if kind is End:
                self._end = item
            yield item

    def frames(self, strain=None):
        """The frames, each with numpy arrays x, y, vx, vy, ux, uy, radius;
        `strain=(a, b)` seeks to strain a and stops after b."""
        for topic, kind, message, _ in self._messages({TOPIC_FRAMES}, strain):
            yield sch.record(message, Frame)

    def observables(self, strain=None, dataframe=False):
        """Every Observables record as one structured numpy array (fields
        named as in the message), or a pandas DataFrame with `dataframe=True`."""
        # The schemas were read with the run info, so the dtype is known.
        dtype = self.messages.dtype(sch.OBSERVABLES)
        rows = [
            tuple(getattr(message, n) for n in dtype.names)
            for _, _, message, _ in self._messages({TOPIC_OBSERVABLES}, strain)
        ]
        table = np.array(rows, dtype=dtype)
        if dataframe:
            import pandas  # optional: only for this

            return pandas.DataFrame(table)
        return table

    @property
    def end(self) -> End | None:
        """The end record (None if the log was cut before it)."""
        if self._end is None and not self._end_scanned:
            for topic, kind, message, _ in self._messages({TOPIC_END}):
                self._end = sch.record(message, End)
            self._end_scanned = True
        return self._end

    def results(self, analyzer=None) -> Results:
        """The results of `analyzer` (its `NAME.mcap` beside this log, and its
        `NAME.json` summary), or with no name the results in this log itself."""
        if analyzer is None:
            log = self
            name = None
        else:
            log_path = self.path.parent / f"{analyzer}.mcap"
            if not log_path.exists():
                raise FileNotFoundError(
                    f"{log_path}: no results of analyzer {analyzer!r} beside {self.path.name} "
                    f"(run `durian analyze {analyzer} --log {self.path}`)"
                )
            log = Log(log_path) if log_path != self.path else self
            name = analyzer
        results = Results(name)
        topics = None if name is None else {TOPIC_RESULTS + name}
        for topic, kind, message, _ in log._messages(topics):
            if topic.startswith(TOPIC_RESULTS):
                results.add(message)
        if name is not None:
            summary = self.path.parent / f"{name}.json"
            if summary.exists():
                results.summary = json.loads(summary.read_text())
        return results

    # --- the records ---------------------------------------------------------

    def _messages(self, topics=None, strain=None, warn=True):
        """(topic, item class, decoded message, log_time) of the wanted topics, in file order."""
        start_ns, stop = 0, None
        if strain is not None:
            start_ns, stop = self._window(strain)
        schemas: dict[int, tuple[str, str, bytes]] = {}
        channels: dict[int, tuple[str, str, str]] = {}
        for record, at in self._records(warn):
            if isinstance(record, Schema):
                schemas[record.id] = (record.name, record.encoding, record.data)
            elif isinstance(record, Channel):
                name, encoding, data = schemas.get(record.schema_id, ("", "", b""))
                if not name.startswith(sch.PACKAGE) or name not in _KINDS or encoding != "protobuf":
                    raise NotADurianLog(
                        f"{self.path}: not a durian log: channel {record.topic!r} (in the record at "
                        f"byte {at}) has schema {name!r} (encoding {encoding!r}); durian logs hold "
                        "only durian.v1.* protobuf messages"
                    )
                if self.messages is None:
                    self.messages = sch.Messages(data)
                channels[record.id] = (record.topic, name, record.message_encoding)
            elif isinstance(record, Metadata):
                if record.name == METADATA_RUN:
                    self.metadata = dict(record.metadata)
            elif isinstance(record, Message):
                topic, name, _ = channels.get(record.channel_id, (None, None, None))
                if topic is None:
                    raise LogError(f"{self.path}: a message at byte {at} on channel {record.channel_id}, which no record declared")
                if topics is not None and topic not in topics:
                    continue
                if record.log_time < start_ns and topic != TOPIC_END:
                    continue
                try:
                    message = self.messages.decode(name, record.data)
                except Exception as e:
                    raise LogError(f"{self.path}: a message on {topic!r} (in the record at byte {at}) does not decode as {name}: {e}") from None
                kind = _KINDS[name]
                if strain is not None and kind in (Observables, Frame):
                    a, b = strain
                    if message.strain < a:
                        continue
                    if message.strain > b:
                        if stop:
                            return
                        continue
                yield topic, kind, message, record.log_time

    def _window(self, strain):
        a, b = strain
        if not a <= b:
            raise ValueError(f"strain=({a}, {b}): an empty window")
        rate = self.run.shear_rate
        if not rate > 0:
            # No shear: strain does not advance, so nothing to seek by.
            return 0, False
        time = (a - self.run.initial_strain) / rate
        # A little slack for rounding: messages are filtered by their strain.
        return max(log_time(time) - 1000, 0), True

    def _records(self, warn):
        """MCAP records, those inside chunks included, with the byte their
        record starts at. A whole chunk is checked before any of it is
        used, so a chunk cut or damaged counts as the point of truncation.
        (Chunks before a seek point are still opened: they declare the
        schemas and channels; their messages are just not decoded.)"""
        self.truncation = None
        good = len(MAGIC)
        with self.path.open("rb") as f:
            f.seek(good)
            while True:
                head = f.read(9)
                if len(head) < 9:
                    self._truncated(good, "the file ends before its footer", warn)
                    return
                opcode, length = struct.unpack("<BQ", head)
                if length > self.size - good - 9:
                    self._truncated(good, f"a record of {length} bytes runs past the end of the file", warn)
                    return
                body = f.read(length)
                if len(body) < length:
                    self._truncated(good, "the file ends inside a record", warn)
                    return
                at = good
                try:
                    records = self._parse(opcode, body, length)
                except Exception as e:
                    self._truncated(good, f"a damaged record at byte {at}: {e}", warn)
                    return
                good += 9 + length
                for r in records:
                    yield r, at
                if opcode == _FOOTER:
                    if f.read(len(MAGIC)) != MAGIC:
                        self._truncated(good, "no MCAP magic after the footer", warn)
                        return
                    self.complete = True
                    return

    @staticmethod
    def _parse(opcode, body, length):
        stream = ReadDataStream(io.BytesIO(body))
        if opcode == _SCHEMA:
            return [Schema.read(stream)]
        if opcode == _CHANNEL:
            return [Channel.read(stream)]
        if opcode == _MESSAGE:
            return [Message.read(stream, length)]
        if opcode == _METADATA:
            return [Metadata.read(stream)]
        if opcode == _CHUNK:
            # The CRC catches a chunk whose bytes are there but damaged.
            return breakup_chunk(Chunk.read(stream), validate_crc=True)
        return []

    def _truncated(self, good, why, warn):
        self.truncation = (
            f"{self.path}: truncated or damaged after byte {good} of {self.size} ({why}); "
            "read up to its last complete chunk"
        )
        if warn:
            warnings.warn(self.truncation, TruncatedLogWarning, stacklevel=4)
