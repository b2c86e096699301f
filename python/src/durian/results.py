"""An analyzer's results as numpy arrays: `Log.results(NAME)`.

Every analyzer emits the generic `durian.v1.Result` family. A later result
with the same path replaces the earlier one (scalars, histograms, curves,
fields, tables) or extends it (series points), so what is kept per path is
the last one, and every series as arrays.
"""

from __future__ import annotations

import numpy as np

from . import schema as sch


class Scalar(sch.Record):
    """One number: value, error (0 when none is known), label, unit."""


class Curve(sch.Record):
    """y(x): numpy arrays x, y, y_error (maybe empty); labels, log_x/log_y,
    and `fit`, the power law fitted to it (exponent, error, prefactor,
    x_min, x_max), or None."""


class Histogram(sch.Record):
    """edges (len(counts) + 1) and counts (a density if `density`), samples."""


_KIND = {"scalar": Scalar, "curve": Curve, "histogram": Histogram}


class Series(sch.Record):
    """A series that grew with the run: numpy arrays x, y, error; x_label, y_label."""


class Field(sch.Record):
    """A 2D map: `values` as an (ny, nx) array (row j is origin + j e2),
    basis ("oblique", "rectangular", "reciprocal"), origin_x/y, e1_x/y, e2_x/y."""

    def coordinates(self):
        """(X, Y): the node positions, each (ny, nx)."""
        j, i = np.mgrid[0 : self.ny, 0 : self.nx]
        x = self.origin_x + i * self.e1_x + j * self.e2_x
        y = self.origin_y + i * self.e1_y + j * self.e2_y
        return x, y


class Results:
    """The results of one analyzer: `results[path]` is the last value under
    that path ("rheology/sigma_xy" or, below the analyzer, "sigma_xy"):
    a `Scalar`, `Histogram` or `Curve` (numpy arrays for repeated numbers),
    a `Field`, a table as {column: array}, or a `Series`.
    `summary` is the analyzer's NAME.json (None if absent)."""

    def __init__(self, analyzer=None):
        self.analyzer = analyzer
        self.summary: dict | None = None
        self._last: dict[str, object] = {}
        self._points: dict[str, list] = {}
        #: The stamp (step, time, strain, final, partial) of each path's last result.
        self.stamps: dict[str, tuple] = {}

    def add(self, result):
        kind = result.WhichOneof("value")
        if kind is None:
            return
        value = getattr(result, kind)
        path = result.path
        self.stamps[path] = (result.step, result.time, result.strain, result.final, result.partial)
        if kind == "point":
            self._points.setdefault(path, []).append(value)
            self._last.pop(path, None)
        elif kind == "field":
            fields = sch.fields_of(value)
            fields["values"] = fields["values"].reshape(value.ny, value.nx)
            self._last[path] = Field(value.DESCRIPTOR.full_name, fields)
        elif kind == "table":
            self._last[path] = {
                c.name: (np.array(c.values) if len(c.values) or not len(c.text) else list(c.text))
                for c in value.columns
            }
        else:
            self._last[path] = sch.record(value, _KIND.get(kind, sch.Record))

    def _series(self, path):
        points = self._points[path]
        first = points[0]
        return Series(
            "durian.Series",
            {
                "x": np.array([p.x for p in points]),
                "y": np.array([p.y for p in points]),
                "error": np.array([p.error for p in points]),
                "x_label": first.x_label,
                "y_label": first.y_label,
            },
        )

    def paths(self):
        """Every path, sorted."""
        return sorted(set(self._last) | set(self._points))

    def _full(self, path):
        if path in self._last or path in self._points or self.analyzer is None:
            return path
        return f"{self.analyzer}/{path}"

    def __getitem__(self, path):
        full = self._full(path)
        if full in self._points:
            return self._series(full)
        if full in self._last:
            return self._last[full]
        raise KeyError(f"no result {path!r}; the paths are: {', '.join(self.paths())}")

    def __contains__(self, path):
        full = self._full(path)
        return full in self._last or full in self._points

    def __iter__(self):
        return iter(self.paths())

    def __len__(self):
        return len(self.paths())

    def __repr__(self):
        return f"durian.Results({self.analyzer!r}, {len(self)} paths)"
