"""durian's live bus from Python: the shared-memory layouts and the services.

iceoryx2 connects two ports only if their payload and header types agree
by name, size and alignment, and their services by every setting, so each
layout below is the Rust `#[repr(C)]` struct field for field (with its
`#[type_name]`), and each service is opened with exactly the Rust
builder's settings (schema/src/bus/services.rs, schema/src/shm.rs).

Services of run ID, all under `durian/ID/`: `frames` ([Particle] with a
FrameHeader, lossless), `observables` (ObservablesRecord, lossless), `run`
and `end` (protobuf bytes, history 1), `wake` (an event after every frame
and at the end), `results/NAME` (protobuf Result bytes, lossy, history 32).
"""

from __future__ import annotations

import ctypes

import iceoryx2 as iox2

from .contract import BUS

FRAME_BUFFER = BUS["frame_buffer"]
OBSERVABLE_BUFFER = BUS["observable_buffer"]
MAX_SUBSCRIBERS = BUS["max_subscribers"]
RESULTS_BUFFER = BUS["results_buffer"]
RESULTS_HISTORY = BUS["results_history"]
MAX_NAME = BUS["max_name"]


class Name(ctypes.Structure):
    """A fixed-capacity UTF-8 string (shm.rs `Name`)."""

    _fields_ = [("len", ctypes.c_uint32), ("bytes", ctypes.c_uint8 * MAX_NAME)]

    def text(self) -> str:
        if self.len > MAX_NAME:
            raise ValueError(f"a name of {self.len} bytes (at most {MAX_NAME} fit)")
        return bytes(self.bytes[: self.len]).decode("utf-8")


FRAME_SCALARS = (
    "time strain tilt lx ly shear_rate sigma_xx sigma_xy sigma_yy energy dissipation".split()
)


class FrameHeader(ctypes.Structure):
    """shm.rs `FrameHeader`: everything of a frame but its particles."""

    _fields_ = (
        [("sequence", ctypes.c_uint64), ("step", ctypes.c_uint64), ("n", ctypes.c_uint64)]
        + [(f, ctypes.c_double) for f in FRAME_SCALARS]
        + [("run_id", Name), ("drag", Name)]
    )

    @staticmethod
    def type_name():
        return "durian.v1.shm.FrameHeader"


PARTICLE_COLUMNS = ("x", "y", "vx", "vy", "ux", "uy", "radius")


class Particle(ctypes.Structure):
    """shm.rs `Particle`: one row of a frame's columns."""

    _fields_ = [(c, ctypes.c_double) for c in PARTICLE_COLUMNS]

    @staticmethod
    def type_name():
        return "durian.v1.shm.Particle"


class ObservablesRecord(ctypes.Structure):
    """shm.rs `ObservablesRecord`: the Observables message's fields, and the
    record's number in its stream (`sequence`: a jump is a missed record)."""

    _fields_ = (
        [("step", ctypes.c_uint64), ("contacts", ctypes.c_uint64)]
        + [
            (f, ctypes.c_double)
            for f in (
                "time strain tilt sigma_xx sigma_xy sigma_yy energy dissipation gamma"
                " max_overlap sigma_drag_xx sigma_drag_xy sigma_drag_yy"
            ).split()
        ]
        + [(f, ctypes.c_uint64) for f in "steps_taken steps_rejected force_evaluations".split()]
        + [("step_dt", ctypes.c_double)]
        + [("solver_iterations", ctypes.c_uint64), ("solver_residual", ctypes.c_double)]
        + [("velocity_solves", ctypes.c_uint64)]
        + [("sequence", ctypes.c_uint64)]
    )

    @staticmethod
    def type_name():
        return "durian.v1.shm.ObservablesRecord"


# The Rust sizes (a mismatch would only show as a refused connection).
assert ctypes.sizeof(FrameHeader) == 248 and ctypes.alignment(FrameHeader) == 8
assert ctypes.sizeof(Particle) == 56
assert ctypes.sizeof(ObservablesRecord) == 184 and ctypes.alignment(ObservablesRecord) == 8

# [u8] on the Rust side.
Bytes = iox2.Slice[ctypes.c_uint8]


def node(name: str):
    """A node of this process (signals left to Python), after removing what
    killed processes left behind, as durian's own `bus::node` does."""
    iox2.set_log_level_from_env_or(iox2.LogLevel.Error)
    n = (
        iox2.NodeBuilder.new()
        .name(iox2.NodeName.new(name))
        .signal_handling_mode(iox2.SignalHandlingMode.Disabled)
        .create(iox2.ServiceType.Ipc)  # Rust's ipc_threadsafe: the same shared memory
    )
    cleanup(n)
    return n


def cleanup(n):
    try:
        n.try_cleanup_dead_nodes()
    except Exception:
        pass  # housekeeping only


def service_name(run_id: str, service: str):
    return iox2.ServiceName.new(f"durian/{run_id}/{service}")


def bytes_service(n, run_id: str, which: str):
    """`run` or `end`: one protobuf message, history 1."""
    return (
        n.service_builder(service_name(run_id, which))
        .publish_subscribe(Bytes)
        .enable_safe_overflow(True)
        .history_size(1)
        .subscriber_max_buffer_size(1)
        .max_publishers(1)
        .max_subscribers(MAX_SUBSCRIBERS)
    )


def frame_service(n, run_id: str):
    return (
        n.service_builder(service_name(run_id, "frames"))
        .publish_subscribe(iox2.Slice[Particle])
        .user_header(FrameHeader)
        .enable_safe_overflow(False)
        .subscriber_max_buffer_size(FRAME_BUFFER)
        .subscriber_max_borrowed_samples(2)
        .history_size(0)
        .max_publishers(1)
        .max_subscribers(MAX_SUBSCRIBERS)
        .open_or_create()
    )


def observables_service(n, run_id: str):
    return (
        n.service_builder(service_name(run_id, "observables"))
        .publish_subscribe(ObservablesRecord)
        .enable_safe_overflow(False)
        .subscriber_max_buffer_size(OBSERVABLE_BUFFER)
        .history_size(0)
        .max_publishers(1)
        .max_subscribers(MAX_SUBSCRIBERS)
        .open_or_create()
    )


def wake_service(n, run_id: str):
    return (
        n.service_builder(service_name(run_id, "wake"))
        .event()
        .max_listeners(MAX_SUBSCRIBERS * 2)
        .max_notifiers(4)
        .open_or_create()
    )


def results_service(n, run_id: str, analyzer: str):
    """An analyzer's results: lossy, so a slow viewer never holds it up."""
    return (
        n.service_builder(service_name(run_id, f"results/{analyzer}"))
        .publish_subscribe(Bytes)
        .enable_safe_overflow(True)
        .history_size(RESULTS_HISTORY)
        .subscriber_max_buffer_size(RESULTS_BUFFER)
        .max_publishers(1)
        .max_subscribers(MAX_SUBSCRIBERS)
        .open_or_create()
    )


def take_bytes(subscriber):
    """The bytes of the next sample, or None; the slot is given back at once
    (a subscriber may borrow only a few samples)."""
    sample = subscriber.receive()
    if sample is None:
        return None
    data = bytes(sample.payload().as_memory_view())
    sample.delete()
    return data


class ResultsPublisher:
    """An analyzer's results on `durian/RUN/results/NAME`, for viewers."""

    def __init__(self, run_id: str, analyzer: str):
        self.node = node(f"durian-{analyzer}")
        self.service = results_service(self.node, run_id, analyzer)
        # As Rust's: an encoded Result is usually < 4 KiB; bigger ones grow
        # the publisher's segment in powers of two.
        self.publisher = (
            self.service.publisher_builder()
            .initial_max_slice_len(4096)
            .allocation_strategy(iox2.AllocationStrategy.PowerOfTwo)
            .create()
        )

    def send(self, data: bytes):
        sample = self.publisher.loan_slice_uninit(len(data))
        ctypes.memmove(sample.payload_ptr, data, len(data))
        sample.assume_init().send()

    def close(self, linger: float = 0.5):
        """Stays `linger` seconds so that a viewer takes the last results (a
        late subscriber gets the history only when the publisher updates its
        connections), then removes the port."""
        import time

        until = time.monotonic() + linger
        while time.monotonic() < until:
            try:
                self.publisher.update_connections()
            except Exception:
                pass
            time.sleep(0.02)
        self.publisher.delete()
        self.publisher = self.service = self.node = None
