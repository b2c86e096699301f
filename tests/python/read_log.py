"""Decode a durian MCAP log with the generic Python readers only
(mcap + mcap-protobuf-support), no durian code, and print one JSON object per
message with the public field names of the schema. Used by the tests to check
that a log is readable by third-party tools."""

import json
import sys

from mcap.reader import make_reader
from mcap_protobuf.decoder import DecoderFactory

FIELDS = {
    "durian.v1.RunInfo": [
        "run_id", "n", "lx", "ly", "phi", "drag", "contact", "k", "b", "mass", "dt",
        "integrator", "shear_rate", "target_strain", "seed", "radii",
    ],
    "durian.v1.Observables": [
        "step", "time", "strain", "tilt", "sigma_xx", "sigma_xy", "sigma_yy",
        "energy", "dissipation", "gamma", "contacts", "max_overlap",
    ],
    "durian.v1.Frame": [
        "step", "time", "strain", "tilt", "lx", "ly", "shear_rate",
        "x", "y", "vx", "vy", "ux", "uy", "radius",
    ],
    "durian.v1.RunEnd": ["step", "time", "strain", "reason"],
}


def main(path):
    with open(path, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        for schema, channel, message, decoded in reader.iter_decoded_messages():
            fields = FIELDS.get(schema.name, [])
            values = {}
            for name in fields:
                v = getattr(decoded, name)
                values[name] = list(v) if hasattr(v, "__len__") and not isinstance(v, str) else v
            print(json.dumps({
                "topic": channel.topic,
                "schema": schema.name,
                "log_time": message.log_time,
                "fields": values,
            }))
        for record in reader.iter_metadata():
            print(json.dumps({"metadata": record.name, "values": dict(record.metadata)}))


if __name__ == "__main__":
    main(sys.argv[1])
