"""The paper's Figs. 3-9 from the Python API, with matplotlib.

    python python/examples/paper.py [OUT_DIR] [--seed 1]

Runs the default scenario (SPEC 7: the paper's MLV, R and L0 x 1.9 at 1.5 s, paper2 structure,
delta RLS) with `fdi.run` and draws from its trajectory and summary:
fig3_input_gap.png (input and gap), fig4_a0.png ... fig6_b0.png (estimates with the true values
before and after the fault), fig7_chi2.png ... fig9_student.png (decision functions with the
nominal and calibrated thresholds). Prints the summary table the CLI prints.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

import fdi  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser(description="Figs. 3-9 of the paper from the Python API")
    ap.add_argument("out", nargs="?", default="out/python-paper")
    ap.add_argument("--seed", type=int, default=1)
    args = ap.parse_args()
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)

    run = fdi.run(fdi.Scenario.default(), seed=args.seed, progress=True)
    tr, s = run.trajectory, run.summary
    t = tr["t"]
    fault = s["fault_time_s"]
    written = []

    def save(fig, name):
        fig.tight_layout()
        fig.savefig(out / name, dpi=110)
        plt.close(fig)
        written.append(name)

    # Fig. 3: the input and the measured gap.
    fig, (a, b) = plt.subplots(2, 1, figsize=(8, 5), sharex=True)
    a.plot(t, tr["dv"], lw=0.6)
    a.set_ylabel("input Δv, V")
    b.plot(t, tr["y"] * 1e6, lw=0.6)
    b.set_ylabel("gap Δz, µm")
    b.set_xlabel("t, s")
    for ax in (a, b):
        ax.axvline(fault, color="k", ls=":", lw=1)
    a.set_title("Fig. 3: excitation and output")
    save(fig, "fig3_input_gap.png")

    # Figs. 4-6: the model parameters with the true values before and after the fault.
    model = s["model"]
    for i, name in enumerate(model["names"]):
        fig, ax = plt.subplots(figsize=(8, 3.5))
        ax.plot(t, tr[name], lw=0.8, label=f"estimated {name}")
        tb, ta = model["true_before"][name], model["true_after"][name]
        ax.hlines(tb, t[0], fault, colors="C1", ls="--", label="true before")
        ax.hlines(ta, fault, t[-1], colors="C2", ls="--", label="true after")
        lo, hi = sorted([tb, ta])
        pad = max(0.6 * (hi - lo), 0.05 * max(abs(lo), abs(hi)))
        ax.set_ylim(lo - pad, hi + pad)
        ax.set_xlabel("t, s")
        ax.set_ylabel(f"{name}, {model['units'][i]}")
        ax.set_title(f"Fig. {4 + i}: {name} (change {model['relative_change'][name]:.3f})")
        ax.legend(loc="best", fontsize=8)
        save(fig, f"fig{4 + i}_{name}.png")

    # Figs. 7-9: the decision functions with their thresholds.
    first = 4 + len(model["names"])
    for i, (name, test) in enumerate(s["tests"].items()):
        fig, ax = plt.subplots(figsize=(8, 3.5))
        stat = tr[f"{name}_stat"]
        ax.plot(t, stat, lw=0.6, label=f"{name} statistic")
        for key, style, label in [
            ("threshold_nominal", "--", "nominal"),
            ("threshold_calibrated", ":", "calibrated"),
        ]:
            region = test.get(key)
            if not region:
                continue
            for bound in ("lower", "upper"):
                if region[bound] is not None:
                    ax.axhline(region[bound], color="C3" if label == "nominal" else "C2",
                               ls=style, lw=1, label=f"{label} {bound}")
        if np.nanmin(stat) > 0:
            ax.set_yscale("log")
        ax.axvline(fault, color="k", ls=":", lw=1)
        ax.set_xlabel("t, s")
        ax.set_title(
            f"Fig. {first + i}: {name}, FA rate {test['false_alarm_rate']:.4f} (nominal), "
            f"{(test.get('false_alarm_rate_calibrated') or float('nan')):.4f} (calibrated)"
        )
        ax.legend(loc="upper left", fontsize=7)
        save(fig, f"fig{first + i}_{name}.png")

    print("parameter   before          after           1-after/before")
    for name in model["names"]:
        print(f"{name:<10}  {model['before'][name]:<14.6e}  {model['after'][name]:<14.6e}  "
              f"{model['relative_change'][name]:.4f}")
    print("physical ratio after/before:",
          {k: round(v, 4) for k, v in s["physical"]["ratio"].items()})
    print("isolated:", s["isolated"])
    print(f"wrote {', '.join(written)} into {out}")


if __name__ == "__main__":
    main()
