"""Block-averaged means and errors of correlated time series."""

from __future__ import annotations

import math


class Blocks:
    """Running means of several quantities with a blocking error estimate.

    The mean is the plain sequential sum divided by the count, the same
    arithmetic as durian's Rust analyzers (`iter().sum() / n`), so a mean
    over the same samples agrees with theirs bit for bit (not math.fsum, nor
    Python >= 3.12's compensated sum()).

    Successive samples of a sheared packing are correlated over many steps,
    so sigma/sqrt(n) is far too small. Blocks start one sample long and
    double (neighbours merged) whenever there are MAX of them, so memory
    stays bounded; the error is the largest standard error of the block
    means over all block lengths that leave MIN_BLOCKS blocks: it grows with
    the block length until blocks outlast the correlation time, then levels
    off. Cruder than `rheology`'s autocorrelation-chosen blocks.
    """

    MAX = 1024
    MIN_BLOCKS = 8

    def __init__(self, names):
        self.names = list(names)
        k = len(self.names)
        self.n = 0
        self.total = [0.0] * k
        self.size = 1
        self.blocks = []
        self.current = [0.0] * k
        self.filled = 0

    def add(self, *values):
        self.n += 1
        for i, v in enumerate(values):
            self.total[i] += v
            self.current[i] += v
        self.filled += 1
        if self.filled == self.size:
            self.blocks.append(self.current)
            self.current = [0.0] * len(self.names)
            self.filled = 0
            if len(self.blocks) == self.MAX:
                self.blocks = self._merged(self.blocks)
                self.size *= 2

    @staticmethod
    def _merged(blocks):
        # An odd last block is dropped: every block must be equally long.
        return [[x + y for x, y in zip(blocks[j], blocks[j + 1])] for j in range(0, len(blocks) - 1, 2)]

    def _levels(self):
        blocks, size = self.blocks, self.size
        while len(blocks) >= self.MIN_BLOCKS:
            yield size, blocks
            blocks, size = self._merged(blocks), size * 2

    def mean(self, name):
        return self.total[self.names.index(name)] / self.n if self.n else math.nan

    def error(self, name):
        """The standard error of the mean of `name` (NaN with too few samples)."""
        i = self.names.index(name)
        best = math.nan
        for size, blocks in self._levels():
            nb = len(blocks)
            means = [b[i] / size for b in blocks]
            m = sum(means) / nb
            e = math.sqrt(sum((x - m) ** 2 for x in means) / (nb * (nb - 1)))
            if not e <= best:  # also replaces the initial NaN
                best = e
        return best

    def ratio_error(self, num, den):
        """Jackknife error of mean(num) / mean(den), the largest over block
        lengths: leaving one block out carries the covariance along."""
        i, j = self.names.index(num), self.names.index(den)
        best = math.nan
        for size, blocks in self._levels():
            nb = len(blocks)
            si = sum(b[i] for b in blocks)
            sj = sum(b[j] for b in blocks)
            if any(sj == b[j] for b in blocks):
                continue
            r = [(si - b[i]) / (sj - b[j]) for b in blocks]
            m = sum(r) / nb
            e = math.sqrt((nb - 1) / nb * sum((x - m) ** 2 for x in r))
            if not e <= best:
                best = e
        return best
