"""Paper Fig. 20-21 with the paper's controller next to the shipped one: modal amplitudes
(minus the trim, per unit u_g) of closed-loop DARPA gusts, t_g = 1 s, u_g = 0.2 / 1 / 2 m/s.

    python docs/figures/make_fig20_21.py PAPER_CONTROLLER.npz SHIPPED_CONTROLLER.npz [N_MODES]

writes docs/figures/fig20_modal_amplitudes.png, fig21_modal_amplitudes.png and prints the
departure from the linear loop of each amplitude (JSON).  The controllers are the files
``flexase design`` writes (controller.npz) on the same basis.
"""

import json
import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from flexase.analyses.gust_response import closed_loop_gust_responses  # noqa: E402

HERE = Path(__file__).resolve().parent
MODEL = HERE.parents[1] / "models" / "flying_wing.toml"
FIGURES = {"fig20": ["q2_7", "q1_2"], "fig21": ["q2_11", "q2_14", "q2_19"]}


def main(paper, shipped, n_modes=150):
    states = [s for group in FIGURES.values() for s in group]
    runs = {label: closed_loop_gust_responses(MODEL, controller=path, u_g_m_s=(0.2, 1.0, 2.0), t_g_s=1.0,
                                              t_end=20.0, states=states, n_modes=n_modes)
            for label, path in (("paper's design", paper), ("shipped design", shipped))}
    summary = {label: [{"u_g_m_s": c["u_g_m_s"], "status": c["status"],
                        "nonlinearity": {s: c["nonlinearity"][s] for s in states},
                        "peak_per_unit": {s: c["peak_per_unit"][s] for s in states}} for c in r.cases]
               for label, r in runs.items()}
    for fig, group in FIGURES.items():
        f, axes = plt.subplots(len(group), 2, figsize=(11, 2.6 * len(group)), sharex=True, squeeze=False)
        for col, (label, r) in enumerate(runs.items()):
            for row, state in enumerate(group):
                ax = axes[row, col]
                i = r.channels.index(state)
                for resp, style in zip(r.responses, ("-", "--", ":")):
                    ax.plot(resp.t, resp.per_unit[:, i], style, label=f"u_g = {resp.u_g_m_s:g} m/s")
                ax.set_ylabel(f"({state} - trim) / u_g")
                ax.grid(True, alpha=0.3)
                if row == 0:
                    ax.set_title(f"{label}, {r.n_modes} modes, t_g = 1 s")
            axes[-1, col].set_xlabel("t [s]")
        axes[0, 0].legend(loc="best", fontsize=8)
        f.tight_layout()
        f.savefig(HERE / f"{fig}_modal_amplitudes.png", dpi=110)
        plt.close(f)
    print(json.dumps(summary, indent=1))


if __name__ == "__main__":
    main(sys.argv[1], sys.argv[2], *(int(a) for a in sys.argv[3:4]))
