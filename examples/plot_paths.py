"""Draw the six built-in paths and setpoint sequences (docs/figures/paths.png)."""

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from omnihinf.sim.references import PATHS, SETPOINTS


def main(out: str = "docs/figures/paths.png") -> None:
    fig, axes = plt.subplots(2, 6, figsize=(18, 6))
    for ax, ref in zip(axes.ravel(), list(PATHS.values()) + list(SETPOINTS.values())):
        t = np.linspace(0, ref.duration, 2000)
        x, _ = ref.sample(t)
        ax.plot(x[:, 0], x[:, 2], color="tab:red")
        for k in range(0, 2000, 200):  # heading arrows
            ax.arrow(
                x[k, 0],
                x[k, 2],
                0.15 * np.cos(x[k, 4]),
                0.15 * np.sin(x[k, 4]),
                head_width=0.04,
                color="k",
                alpha=0.5,
            )
        ax.set_title(f"{ref.name}: {getattr(ref, 'description', '')}", fontsize=8)
        ax.set_aspect("equal", adjustable="datalim")
        ax.grid(alpha=0.3)
    fig.tight_layout()
    Path(out).parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=80)


if __name__ == "__main__":
    main()
