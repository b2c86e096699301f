"""The constants this package shares with durian's Rust side, from one file.

`contract.json` beside this module is written by `durian schema --contract`
from the Rust constants themselves (bus settings, log topics, the keys the
framework adds to every summary and the units of the shared ones, exit
statuses), and durian's test suite fails when it differs from what the Rust
side would write; nothing here is copied by hand.
"""

from __future__ import annotations

import json
from importlib import resources

CONTRACT = json.loads(resources.files(__package__).joinpath("contract.json").read_text())

BUS = CONTRACT["bus"]
LOG = CONTRACT["log"]
SUMMARY = CONTRACT["summary"]
EXIT = CONTRACT["exit"]
