#!/usr/bin/env bash
# Issue 16's goal measurements on a simulated recording (docs/recorded-data.md):
#  1. segment calibration: thresholds from the fault-free segment CAL of the recording, the held-out
#     fault-free alarm rate on the rest, for α = 0.1 and 0.01, χ², Fisher and Student: is it within
#     [α/2, 2α]?
#  2. a 3σ sensor bias injected at FAULT_AT: detected within 0.1 s at the calibrated thresholds?
# Usage: examples/recorded/goal.sh [SCENARIO] [OUT]   (default: realistic.toml, out/recorded-goal)
# Environment: FDI (the fdi binary, default target/release/fdi), CAL (default 1.0..4.0), FAULT_AT
# (default 6.0), SIGMA (the noise's σ, default 1e-6), DETECTOR (default detector.toml).
# Exit code 0 when every check passes, 1 otherwise; the table is printed either way.
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
scenario="${1:-$here/realistic.toml}"
out="${2:-out/recorded-goal}"
fdi="${FDI:-target/release/fdi}"
cal="${CAL:-1.0..4.0}"
fault_at="${FAULT_AT:-6.0}"
sigma="${SIGMA:-1e-6}"
detector="${DETECTOR:-$here/detector.toml}"
mkdir -p "$out"

# The fault-free recording and the same recording with a 3σ sensor bias from FAULT_AT.
"$fdi" run "$scenario" --out "$out/clean" --quiet --force
bias=$(python3 -c "print(3 * float('$sigma'))")
{ cat "$scenario"; printf '\n[fault.sensor_bias]\nvalue = %s\nonset = %s\n' "$bias" "$fault_at"; } \
    | sed 's/^\[fault\] .*$/[fault]/' > "$out/bias.toml"
"$fdi" run "$out/bias.toml" --out "$out/bias" --quiet --force

status=0
for alpha in 0.1 0.01; do
    cfg="$out/detector-$alpha.toml"
    python3 - "$detector" "$alpha" > "$cfg" <<'PY'
import sys
text, alpha = open(sys.argv[1]).read(), sys.argv[2]
out = []
for line in text.splitlines():
    out.append(line)
    if line.strip() == "[tests]":
        out.append(f"calibration_rate = {alpha}")
for t in ("chi2", "fisher", "student"):
    out.append(f"[tests.{t}]\nalpha = {alpha}")
print("\n".join(out))
PY
    "$fdi" estimate --data "$out/clean/trajectory.csv" --input dv --output y --time t \
        --config "$cfg" --calibrate-on "$cal" --out "$out/held-out-$alpha" --quiet --force
    "$fdi" estimate --data "$out/bias/trajectory.csv" --input dv --output y --time t \
        --config "$cfg" --calibrate-on "$cal" --fault-at "$fault_at" --out "$out/bias-$alpha" \
        --quiet --force
    # The baseline: the fault-free recording marked at the same time. An alarm it raises soon after
    # FAULT_AT is a false alarm, so a bias "detected" no sooner than that is not evidence.
    "$fdi" estimate --data "$out/clean/trajectory.csv" --input dv --output y --time t \
        --config "$cfg" --calibrate-on "$cal" --fault-at "$fault_at" --out "$out/baseline-$alpha" \
        --quiet --force
    python3 - "$out" "$alpha" <<'PY' || status=1
import json, sys
out, alpha = sys.argv[1], float(sys.argv[2])
held = json.load(open(f"{out}/held-out-{alpha}/summary.json"))["calibration_segment"]
bias = json.load(open(f"{out}/bias-{alpha}/summary.json"))["tests"]
base = json.load(open(f"{out}/baseline-{alpha}/summary.json"))["tests"]
ok = True
print(f"alpha = {alpha}: held-out fault-free rate (goal [{alpha / 2}, {2 * alpha}]) and bias delay (goal <= 0.1 s)")
for name, t in held["tests"].items():
    h = t["held_out"]
    rate = h["rate"]
    good = rate is not None and alpha / 2 <= rate <= 2 * alpha
    delay = bias[name].get("first_alarm_after_fault_s_calibrated")
    false = base[name].get("first_alarm_after_fault_s_calibrated")
    detected = delay is not None and delay <= 0.1
    ok &= good and detected
    fmt = lambda x: "none" if x is None else f"{x:.4f}"
    lo, hi = h["interval"]
    print(f"  {name:<8} held-out {fmt(rate):<7} [{lo:.4f}, {hi:.4f}] {'ok' if good else 'MISSED':<7}"
          f"bias delay {fmt(delay)} s {'ok' if detected else 'MISSED':<7}"
          f"(fault-free recording: first alarm after the mark at +{fmt(false)} s)")
sys.exit(0 if ok else 1)
PY
done
exit $status
