"""durian's messages in Python, built at run time from a FileDescriptorSet.

A log carries the descriptors of its messages in its MCAP schema records,
and `durian schema --out FILE` writes the same set for the live bus, so no
generated `_pb2.py` is kept in step with the Rust side by hand: the classes
come from whatever durian wrote the data.

Messages are handed to users as `Record`s: plain attributes named as in the
`.proto` files, repeated numbers as numpy arrays (exact copies of the
doubles, so values equal the Rust reader's bit for bit).
"""

from __future__ import annotations

import os
import shutil
import subprocess
import tempfile
from pathlib import Path

import numpy as np
from google.protobuf import descriptor_pb2, message_factory
from google.protobuf.descriptor import FieldDescriptor

PACKAGE = "durian.v1."
RUN_INFO = PACKAGE + "RunInfo"
OBSERVABLES = PACKAGE + "Observables"
FRAME = PACKAGE + "Frame"
RESULT = PACKAGE + "Result"
RUN_END = PACKAGE + "RunEnd"

# numpy types of the protobuf scalar types durian uses.
_NUMPY = {
    FieldDescriptor.TYPE_DOUBLE: np.float64,
    FieldDescriptor.TYPE_FLOAT: np.float32,
    FieldDescriptor.TYPE_UINT64: np.uint64,
    FieldDescriptor.TYPE_INT64: np.int64,
    FieldDescriptor.TYPE_UINT32: np.uint32,
    FieldDescriptor.TYPE_INT32: np.int32,
    FieldDescriptor.TYPE_BOOL: np.bool_,
    FieldDescriptor.TYPE_ENUM: np.int32,
}


class Messages:
    """The message classes of one FileDescriptorSet, by full name."""

    def __init__(self, descriptor_set: bytes):
        files = descriptor_pb2.FileDescriptorSet.FromString(descriptor_set).file
        self.classes = message_factory.GetMessages(files)
        self.descriptor_set = descriptor_set

    def __getitem__(self, name: str):
        return self.classes[name]

    def __contains__(self, name: str) -> bool:
        return name in self.classes

    def decode(self, name: str, data: bytes):
        return self.classes[name].FromString(data)

    def dtype(self, name: str) -> np.dtype:
        """A structured numpy dtype of a message of scalar numbers (Observables)."""
        fields = sorted(self.classes[name].DESCRIPTOR.fields, key=lambda f: f.number)
        return np.dtype(
            [(f.name, _NUMPY[f.type]) for f in fields if not _repeated(f) and f.type in _NUMPY]
        )


def _repeated(field) -> bool:
    # protobuf >= 5 has is_repeated; label is the older spelling.
    is_repeated = getattr(field, "is_repeated", None)
    if is_repeated is not None:
        return is_repeated
    return field.label == FieldDescriptor.LABEL_REPEATED


class Record:
    """A message as plain attributes: numbers, strings, numpy arrays for
    repeated numbers, Records for nested messages (None when unset)."""

    __slots__ = ("_fields", "_type")

    def __init__(self, type_name: str, fields: dict):
        object.__setattr__(self, "_type", type_name)
        object.__setattr__(self, "_fields", fields)

    def __getattr__(self, name):
        try:
            return self._fields[name]
        except KeyError:
            raise AttributeError(f"{self._type} has no field {name!r}") from None

    def __setattr__(self, name, value):
        raise AttributeError(f"{self._type} is read-only")

    def __getitem__(self, name):
        return self._fields[name]

    def __contains__(self, name):
        return name in self._fields

    def keys(self):
        return self._fields.keys()

    def as_dict(self) -> dict:
        return dict(self._fields)

    def __eq__(self, other):
        if not isinstance(other, Record) or other._type != self._type:
            return NotImplemented
        if self._fields.keys() != other._fields.keys():
            return False
        return all(_same(v, other._fields[k]) for k, v in self._fields.items())

    __hash__ = None

    def __repr__(self):
        def short(v):
            if isinstance(v, np.ndarray):
                return f"array[{v.size}]"
            return repr(v)

        inner = ", ".join(f"{k}={short(v)}" for k, v in self._fields.items())
        return f"{type(self).__name__}({inner})"


def _same(a, b) -> bool:
    if isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
        a, b = np.asarray(a), np.asarray(b)
        # Bit for bit: NaN equals NaN, -0.0 differs from 0.0.
        return a.dtype == b.dtype and a.shape == b.shape and a.tobytes() == b.tobytes()
    if isinstance(a, float) and isinstance(b, float):
        return np.float64(a).tobytes() == np.float64(b).tobytes()
    return a == b


def fields_of(message) -> dict:
    """Every field of a protobuf message, defaults included, as Python values."""
    out = {}
    for field in message.DESCRIPTOR.fields:
        value = getattr(message, field.name)
        if _repeated(field):
            if field.type == FieldDescriptor.TYPE_MESSAGE:
                value = [record(m) for m in value]
            elif field.type in _NUMPY:
                value = np.array(value, dtype=_NUMPY[field.type])
            else:
                value = list(value)
        elif field.type == FieldDescriptor.TYPE_MESSAGE:
            has = message.HasField(field.name)
            value = record(value) if has else None
        out[field.name] = value
    return out


def record(message, cls=Record) -> Record:
    return cls(message.DESCRIPTOR.full_name, fields_of(message))


def find_durian(explicit=None):
    """The durian binary to ask for the schema: `explicit`, $DURIAN,
    $DURIAN_BIN_DIR/durian (set by `durian launch` for its processes), or
    `durian` on PATH."""
    candidates = [explicit, os.environ.get("DURIAN")]
    if os.environ.get("DURIAN_BIN_DIR"):
        candidates.append(str(Path(os.environ["DURIAN_BIN_DIR"]) / "durian"))
    candidates.append(shutil.which("durian"))
    for c in candidates:
        if c and Path(c).is_file() and os.access(c, os.X_OK):
            return c
    raise FileNotFoundError(
        "no durian binary to ask for the message schema: pass schema=FILE (from "
        "`durian schema --out FILE`), or set DURIAN to the durian binary, or put it on PATH"
    )


def from_durian(schema=None, durian=None) -> Messages:
    """The messages from a FileDescriptorSet file, or from `durian schema`."""
    if schema is not None:
        return Messages(Path(schema).read_bytes())
    exe = find_durian(durian)
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "durian.fds"
        done = subprocess.run([exe, "schema", "--out", str(out)], capture_output=True, text=True)
        if done.returncode != 0:
            raise RuntimeError(f"{exe} schema failed: {done.stderr.strip()}")
        return Messages(out.read_bytes())


def to_message(messages: Messages, rec: Record):
    """The protobuf message of a Record (to write it back: NAME.mcap)."""
    msg = messages[rec._type]()
    for field in msg.DESCRIPTOR.fields:
        value = rec._fields.get(field.name)
        if value is None:
            continue
        if _repeated(field):
            if field.type == FieldDescriptor.TYPE_MESSAGE:
                for v in value:
                    getattr(msg, field.name).append(to_message(messages, v))
            else:
                getattr(msg, field.name).extend(value.tolist() if isinstance(value, np.ndarray) else value)
        elif field.type == FieldDescriptor.TYPE_MESSAGE:
            getattr(msg, field.name).CopyFrom(to_message(messages, value))
        else:
            setattr(msg, field.name, value)
    return msg
