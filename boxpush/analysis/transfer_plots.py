"""Figures of the transfer matrix: a heatmap per noise level and the paper's Fig. 5 line plot."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402


def heatmap(
    mean: np.ndarray, low: np.ndarray, high: np.ndarray, train_sizes, test_sizes, noise: float, counts: str, path: Path
) -> None:
    """Rows = trained team size i, columns = tested team size j; each cell its mean and its 95 % interval over
    the kept replicas (``evaluation/transfer.py``); shared 0–100 colour scale; diagonal boxed."""
    # at least 4.4 × 3.6 in: the title's lines and the colour bar's label need that much for one or two sizes
    fig, ax = plt.subplots(
        figsize=(max(4.4, 1.4 + 0.7 * len(test_sizes)), max(3.6, 1.6 + 0.55 * len(train_sizes))), dpi=120
    )
    im = ax.imshow(mean, vmin=0, vmax=100, cmap="viridis", aspect="auto")
    ax.set_xticks(range(len(test_sizes)), [str(j) for j in test_sizes])
    ax.set_yticks(range(len(train_sizes)), [str(i) for i in train_sizes])
    ax.set_xlabel("test team size j")
    ax.set_ylabel("training team size i")
    for r in range(mean.shape[0]):
        for c in range(mean.shape[1]):
            interval = "" if np.isnan(low[r, c]) else f"\n{low[r, c]:.0f}–{high[r, c]:.0f}"
            ax.text(
                c,
                r,
                f"{mean[r, c]:.0f}{interval}",
                ha="center",
                va="center",
                fontsize=6.5,
                color="white" if mean[r, c] < 60 else "black",
            )
            if train_sizes[r] == test_sizes[c]:
                ax.add_patch(plt.Rectangle((c - 0.5, r - 0.5), 1, 1, fill=False, edgecolor="red", linewidth=1.5))
    fig.colorbar(im, ax=ax, label="mean score (0–100)")
    ax.set_title(
        f"Transfer $N_i^j$, {noise:.0%} random actions\nmean and 95 % interval over replicas\n{counts}", fontsize=8
    )
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


def fig5(
    mean: np.ndarray, low: np.ndarray, high: np.ndarray, train_sizes, test_sizes, noise: list, counts: str, path: Path
) -> None:
    """One panel per noise level; one line per training team size; error bars = 95 % interval over replicas."""
    fig, axes = plt.subplots(1, len(noise), figsize=(5.2 * len(noise), 4.2), dpi=120, squeeze=False, sharey=True)
    cmap = plt.get_cmap("tab10")
    for p, ax in enumerate(axes[0]):
        for r, i in enumerate(train_sizes):
            bars = np.clip(
                np.nan_to_num(np.stack([mean[p, r] - low[p, r], high[p, r] - mean[p, r]])), 0, None
            )  # none for one replica
            ax.errorbar(
                test_sizes, mean[p, r], yerr=bars, marker="o", ms=3, capsize=2, color=cmap(r % 10), label=f"TO{i}"
            )
        ax.set_xlabel("test team size j")
        ax.set_xticks(test_sizes)
        ax.set_ylim(0, 105)
        ax.grid(alpha=0.3)
        ax.set_title(f"{noise[p]:.0%} random actions")
    axes[0][0].set_ylabel("performance score (mean, 95 % interval over replicas)")
    handles, labels = axes[0][0].get_legend_handles_labels()
    fig.legend(handles, labels, title="trained with", fontsize=8, loc="center right")  # outside the data
    fig.suptitle(f"Transfer of trained networks to other team sizes ({counts})", fontsize=10)
    fig.tight_layout(rect=(0, 0, 1 - 0.9 / fig.get_figwidth(), 1))
    fig.savefig(path)
    plt.close(fig)
