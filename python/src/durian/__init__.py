"""durian from Python: logs as numpy arrays, live runs over the bus, and
analyzers as plug-ins.

    import durian
    log = durian.open("runs/demo/frames.mcap")    # or the run directory
    log.run.shear_rate, log.run.n                 # the RunInfo
    obs = log.observables()                       # structured numpy array
    for frame in log.frames(strain=(0.5, 1.5)):   # numpy x, y, vx, vy, ux, uy, radius
        ...
    log.results("rheology")["sigma_xy"]           # an analyzer's results

    for item in durian.live("RUN_ID"):            # a running `durian sim --publish`
        ...                                       # Observables, Frame, Gap, then End

    class MyAnalysis(durian.Analyzer): ...        # see durian.analyzer

Message classes are built from the descriptors the log (or `durian schema`)
carries, so this package has no generated code to keep in step with durian.
"""

__version__ = "0.1.0"

from .analyzer import Analyzer, Emitter
from .items import End, Frame, Gap, Observables, RunInfo
from .live import Live, LiveError, PublisherGone, live
from .log import Log, LogError, NotADurianLog, TruncatedLogWarning, open
from .results import Curve, Field, Histogram, Results, Scalar, Series
from .stats import Blocks

__all__ = [
    "Analyzer",
    "Blocks",
    "Curve",
    "Emitter",
    "End",
    "Field",
    "Frame",
    "Gap",
    "Histogram",
    "Live",
    "LiveError",
    "Log",
    "LogError",
    "NotADurianLog",
    "Observables",
    "PublisherGone",
    "Results",
    "RunInfo",
    "Scalar",
    "Series",
    "TruncatedLogWarning",
    "live",
    "open",
]
