"""fdi on recorded data from a CSV file, via pandas.

    python python/examples/recorded.py [DATA.csv --input COL --output COL --time COL] [--out DIR]

Without a file, it first records one: the default scenario's plant (R and L0 x 1.9 at 1.5 s)
simulated by `fdi.run`, its input and measured output written with pandas to
OUT/recording.csv. Then, as a user with a lab recording would: read the CSV with pandas, give
the columns to `fdi.estimate` (the time column sets the period), with a config that marks the
known fault time, and look at the summary, the isolated parameters and the a1 estimate.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import pandas as pd  # noqa: E402

import fdi  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser(description="fdi.estimate on a CSV read with pandas")
    ap.add_argument("data", nargs="?")
    ap.add_argument("--input", default="dv")
    ap.add_argument("--output", default="y")
    ap.add_argument("--time", default="t")
    ap.add_argument("--fault-time", type=float, default=1.5,
                    help="where 'before' ends (a fault you know of), s")
    ap.add_argument("--out", default="out/python-recorded")
    args = ap.parse_args()
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)

    if args.data is None:
        sim = fdi.run(fdi.Scenario.default()).to_pandas()
        args.data = out / "recording.csv"
        sim[["t", "dv", "y"]].to_csv(args.data, index=False, float_format="%.17g")
        print(f"recorded {len(sim)} samples of the simulated plant into {args.data}")

    df = pd.read_csv(args.data)
    # The plant/structure/estimator/tests come from the default scenario; its [fault] table only
    # marks where "before" ends in the report.
    config = fdi.Scenario.default()
    config["fault.onset"] = args.fault_time
    run = fdi.estimate(df[args.input], df[args.output], t=df[args.time].to_numpy(), config=config)
    s = run.summary

    print(f"{s['samples']} samples at dt = {s['dt']} s; missing: {s['missing_samples']}")
    for name in s["model"]["names"]:
        print(f"  {name}: before {s['model']['before'][name]:.6e}, "
              f"after {s['model']['after'][name]:.6e}")
    print("physical ratio after/before:",
          {k: round(v, 4) for k, v in s["physical"]["ratio"].items()})
    print("isolated:", s["isolated"])
    for name, t in s["tests"].items():
        delay = t["first_alarm_after_fault_s"]
        print(f"  {name}: false-alarm rate {t['false_alarm_rate']:.4f}, "
              f"first alarm after the fault {delay if delay is None else f'{delay:.4f} s'}")

    traj = run.to_pandas()
    fig, ax = plt.subplots(figsize=(8, 3.5))
    ax.plot(traj["t"], traj["a1"], lw=0.8)
    ax.axvline(args.fault_time, color="k", ls=":")
    ax.set_ylim(0, 150)
    ax.set_xlabel("t, s")
    ax.set_ylabel("a1, 1/s")
    ax.set_title("a1 estimated from the recording")
    fig.tight_layout()
    fig.savefig(out / "recorded_a1.png", dpi=110)
    print(f"wrote {out / 'recorded_a1.png'}")


if __name__ == "__main__":
    main()
