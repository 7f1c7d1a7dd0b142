#!/usr/bin/env bash
# The `paper` preset (Table I: 98 M parameters, 240x320 cameras, batch 16) on a CUDA GPU, sized for one
# 10-minute device call: a few demonstrations at 240x320, STEPS training steps of pos_ef in bf16 autocast and
# in fp32 (TF32), a few evaluation trials of the first checkpoint through the dual loop (the policy on the
# GPU), and what the full `filic experiment table2 --preset paper` would take to train at the measured speed.
# Writes summary.txt and the metrics into $OUT (the device tool brings them back). Prepare the offline
# packages first: scripts/device_prepare.sh. Runs on a CPU too, slowly; to check the script itself:
#   DEMOS=2 STEPS=4 LOG_EVERY=1 TRIALS=1 PRECISIONS=fp32 OUT=/tmp/check bash scripts/gpu_paper_check.sh
set -euo pipefail
cd "$(dirname "$0")/.."
OUT=${OUT:-/tmp/filic_gpu_check}
DEMOS=${DEMOS:-12}
STEPS=${STEPS:-200}
LOG_EVERY=${LOG_EVERY:-10}
TRIALS=${TRIALS:-4}
PRECISIONS=${PRECISIONS:-"bf16 fp32"}
WORK=${WORK:-$(mktemp -d /tmp/filic_gpu_XXXX)}
mkdir -p "$OUT"
if [ -d .gl ] && ls .gl/*.deb >/dev/null 2>&1; then for f in .gl/*.deb; do dpkg -x "$f" /; done; ldconfig; fi
if ! python -c "import mujoco, mink, av" 2>/dev/null && ls .whl/*.whl >/dev/null 2>&1; then
  python -m pip install -q --disable-pip-version-check --no-index --no-deps .whl/*.whl 2>&1 | grep -v "as the 'root' user" || true
fi
export PYTHONPATH="$PWD/src${PYTHONPATH:+:$PYTHONPATH}" MUJOCO_GL=${MUJOCO_GL:-egl}
log() { echo "$*" | tee -a "$OUT/summary.txt"; }
log "gpu_paper_check $(date -u +%FT%TZ): $(nvidia-smi --query-gpu=name,memory.total --format=csv,noheader 2>/dev/null || echo 'no NVIDIA GPU')"
log "$(python -c 'import torch, mujoco; print(f"torch {torch.__version__}, cuda {torch.cuda.is_available()}, mujoco {mujoco.__version__}")')"
workers=$(( $(nproc) > 16 ? 16 : $(nproc) ))
t0=$SECONDS
log "$(python -m filic collect --episodes "$DEMOS" --image-size 240x320 --workers "$workers" --seed 0 --out "$WORK/dataset" 2>&1 | tail -1) [$((SECONDS - t0)) s]"
for p in $PRECISIONS; do
  t0=$SECONDS
  log "$(python -m filic train --dataset "$WORK/dataset" --variant pos_ef --preset paper --steps "$STEPS" --precision "$p" \
    --val-every 0 --log-every "$LOG_EVERY" --out "$WORK/train_$p" 2>&1 | tail -1) [$((SECONDS - t0)) s]"
  cp "$WORK/train_$p/metrics.json" "$OUT/train_$p.json"
  cp "$WORK/train_$p/log.jsonl" "$OUT/train_${p}_log.jsonl"
done
first=${PRECISIONS%% *}
t0=$SECONDS
device=$(python -c 'import torch; print("cuda" if torch.cuda.is_available() else "cpu")')
log "$(python -m filic eval --checkpoint "$WORK/train_$first" --trials "$TRIALS" --workers "$(( workers > 4 ? 4 : workers ))" \
  --device "$device" --out "$WORK/eval" 2>&1 | tail -1) [policy on $device, $((SECONDS - t0)) s]"
cp "$WORK/eval/metrics.json" "$OUT/eval.json"
python - "$OUT" $PRECISIONS <<'EOF' | tee -a "$OUT/summary.txt"
"""What the full Table II's trainings with the paper preset (3 variants x the preset's steps) take at the measured
speed: each run's second half (its first steps include the frame cache and CUDA's warm-up)."""
import json, sys
from pathlib import Path
from filic.policy.configuration_filic import make_config
out = Path(sys.argv[1])
full = make_config("paper").steps
for p in sys.argv[2:]:
    batch = json.loads((out / f"train_{p}.json").read_text())["batch_size"]
    rows = [json.loads(l) for l in (out / f"train_{p}_log.jsonl").read_text().splitlines()]
    rows = [r for r in rows if "samples_per_s" in r]
    half = rows[len(rows) // 2:]
    if len(half) < 2:
        print(f"{p}: too few logged steps to time")
        continue
    steps = half[-1]["step"] - half[0]["step"]
    seconds = half[-1]["elapsed_s"] - half[0]["elapsed_s"]
    per_step = seconds / max(steps, 1)
    print(f"{p}: {per_step * 1000:.0f} ms per step of batch {batch} ({batch / per_step:.0f} samples/s); 3 x {full} "
          f"steps = {3 * full * per_step / 3600:.1f} h of training on this device")
EOF
