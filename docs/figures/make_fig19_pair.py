"""Paper Fig. 19 with the paper's controller next to the shipped one, from two
``flexase gust-boundary`` output folders (their gust_boundary.csv):

    python docs/figures/make_fig19_pair.py PAPER_FOLDER SHIPPED_FOLDER

writes docs/figures/fig19_gust_boundary_paper_vs_shipped.png.
"""

import csv
import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

HERE = Path(__file__).resolve().parent
MARKERS = {"returned": ("o", "tab:green"), "diverged": ("x", "tab:red"), "undecided": ("^", "tab:orange"),
           "error": ("s", "tab:gray")}


def main(paper, shipped):
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.5), sharey=True)
    for ax, (label, folder) in zip(axes, (("paper's design", paper), ("shipped design", shipped))):
        with open(Path(folder) / "gust_boundary.csv", newline="") as f:
            rows = list(csv.DictReader(f))
        for outcome, (marker, colour) in MARKERS.items():
            picked = [r for r in rows if r["outcome"] == outcome]
            if picked:
                ax.scatter([float(r["t_g_s"]) for r in picked], [float(r["u_g_m_s"]) for r in picked], marker=marker,
                           s=70, color=colour, facecolors="none" if marker != "x" else None, label=outcome)
        ax.set_title(f"{label}: {len(rows)} cases")
        ax.set_xlabel("gust duration t_g [s]")
        ax.grid(True, alpha=0.3)
        ax.legend(loc="best")
    axes[0].set_ylabel("gust strength u_g [m/s]")
    fig.tight_layout()
    fig.savefig(HERE / "fig19_gust_boundary_paper_vs_shipped.png", dpi=110)


if __name__ == "__main__":
    main(sys.argv[1], sys.argv[2])
