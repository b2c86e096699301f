"""The guide's Python example (docs/src/python.md) is python/examples/plot_run.py, and it runs."""

import re
import subprocess
import sys

from conftest import REPO

EXAMPLE = REPO / "python" / "examples" / "plot_run.py"


def test_the_guide_shows_the_example_as_it_is():
    chapter = (REPO / "docs" / "src" / "python.md").read_text()
    blocks = re.findall(r"```python\n(.*?)```", chapter, flags=re.S)
    assert EXAMPLE.read_text() in blocks, "docs/src/python.md's example differs from python/examples/plot_run.py"


def test_the_example_plots_a_run(run_dir, tmp_path):
    png = tmp_path / "example.png"
    done = subprocess.run([sys.executable, str(EXAMPLE), str(run_dir), str(png)], capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    data = png.read_bytes()
    assert data.startswith(b"\x89PNG") and len(data) > 20_000  # two panels, not an empty canvas
