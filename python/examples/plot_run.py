import sys

import matplotlib

matplotlib.use("Agg")  # no display needed
import matplotlib.pyplot as plt

import durian

log = durian.open(sys.argv[1])  # a run directory or its frames.mcap
obs = log.observables()  # one structured numpy array
frame = list(log.frames(strain=(0.25, 0.3)))[-1]  # the last frame of the window

fig, (left, right) = plt.subplots(1, 2, figsize=(10, 4.2))
left.plot(obs["strain"], obs["sigma_xy"], lw=0.6)
left.set(xlabel="strain", ylabel="sigma_xy [k / area]", title=f"N = {log.run.n}, gdot = {log.run.shear_rate:g}")
dots = right.scatter(frame.x, frame.y, c=frame.vy, s=12 * frame.radius**2, cmap="coolwarm")
right.set(aspect="equal", xlabel="x", ylabel="y", title=f"v_y (non-affine) at strain {frame.strain:.3f}")
fig.colorbar(dots, ax=right, label="v_y")
fig.tight_layout()
fig.savefig(sys.argv[2], dpi=90)
