"""``puppet take plot``: channels over time, with their reduced keyframes."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from puppet.errors import TakeError
from puppet.rig.skeleton import DofKind
from puppet.take.keys import reduce_take
from puppet.take.reader import read_take


def plot_channels(
    take_path: Path, channels: list[str], out: Path, tolerance_deg: float = 0.1
) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    take = read_take(take_path)
    skeleton = take.skeleton()
    reduction = None
    fig, axes = plt.subplots(len(channels), 1, figsize=(10, 2.6 * len(channels)), squeeze=False)
    t0 = take.start
    for ax, name in zip(axes[:, 0], channels):
        if name in take.dofs:
            if reduction is None:
                reduction = reduce_take(take, tolerance_deg)
            rot = skeleton.dof_kind[skeleton.dof_index[name]] == DofKind.ROTATION
            y = take.dof(name)
            y = np.degrees(np.unwrap(y)) if rot else y
            keys = reduction.keys[name]
            ax.plot(take.times - t0, y, lw=1, label="samples")
            dense = np.linspace(take.times[0], take.times[-1], max(len(take.times) * 4, 2))
            ax.plot(dense - t0, keys.curve()(dense), lw=0.8, ls="--", label="reduced curve")
            ax.plot(keys.times - t0, keys.values, "o", ms=3, label=f"{len(keys)} keys")
            ax.set_ylabel("deg" if rot else "m")
        elif name in take.target_names:
            ax.plot(take.target_times - t0, take.targets[:, take.target_names.index(name)], lw=1)
            ax.set_ylabel("target")
        elif name in take.raw.names:
            t, v = take.raw.series(name)
            ax.plot(t - t0, v, ".", ms=2)
            ax.set_ylabel("raw")
        else:
            raise TakeError(f"{name!r} is not a dof, target or raw channel of {take_path}")
        ax.set_title(name, fontsize=9, loc="left")
        ax.grid(alpha=0.3)
        if ax.get_legend_handles_labels()[0]:
            ax.legend(fontsize=7, loc="upper right")
    axes[-1, 0].set_xlabel("time (s)")
    fig.tight_layout()
    fig.savefig(out, dpi=110)
    plt.close(fig)
