"""Print every frame and observables record of a log as the `durian` Python
package reads it, one JSON object per line (floats printed exactly: repr is
the shortest string that reads back as the same double). Used by
tests/tests/e2e/python_package.rs to compare with the Rust reader bit for bit."""

import json
import sys

import durian


def main(path):
    log = durian.open(path)
    for item in log.items():
        if isinstance(item, durian.End):
            continue
        kind = "frame" if isinstance(item, durian.Frame) else "observables"
        fields = {k: (v.tolist() if hasattr(v, "tolist") else v) for k, v in item.as_dict().items()}
        print(json.dumps({"kind": kind, "fields": fields}))
    print(json.dumps({"truncation": log.truncation}))


if __name__ == "__main__":
    main(sys.argv[1])
