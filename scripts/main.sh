#!/usr/bin/env bash
# The main job on the embedded default, end to end on the CPU (budget: 30 minutes on 2 cores):
#   1. record the default dataset's store for one task into ./data/ (100 episodes, the paper's
#      behaviour mix; the other default tasks are recorded by python -m tawm_data.collect alone);
#   2. train a small time-aware model and the fixed-Δt (25 ms) baseline on it, side by side, with
#      the offline recipe (behaviour cloning on the prior, the best held-out checkpoint kept);
#   3. score both against the reference predictors on the held-out test episodes (20, every
#      behaviour kind) at the paper's Δt grid and the fixed model's 25 ms;
#   4. choose each model's controller checkpoint by its policy prior's closed-loop success on
#      validation seed 1 (python -m evaluate.closed_loop.select), then run both priors and the
#      scripted expert on test seeds 2 and 3 at 10-50 ms;
#   5. print the offline recipe's targets (scripts/targets.py; MPPI's closed-loop target needs the MPPI run
#      README.md gives, ~20 minutes more).
# Rerunning it resumes: finished stages are kept, not redone.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
PY=.venv/bin/python
TASK=${TAWM_TASK:-lever-pull-v3}
UPDATES=${TAWM_UPDATES:-3000}
resume_flag() { [ -e "$1" ] && echo --resume || true; }

$PY -m tawm_data.collect --task "$TASK" --out "data/$TASK.zarr" $(resume_flag "data/$TASK.zarr")
# The two models train side by side, one thread each: on 2 cores that beats 2 threads in turn.
# The fixed-Δt baseline acts every 25 ms (the trainer's default: TD-MPC2's agent step, docs/design.md §1).
pids=()
for model in tawm fixed; do
  run=runs/main-$model-$TASK
  $PY -m tawm_models.train --model "$model" --task "$TASK" --updates "$UPDATES" --out "$run" --threads 1 \
    --dt.fixed 25ms $(resume_flag "$run") &
  pids+=($!)
done
for pid in "${pids[@]}"; do wait "$pid"; done
MODELS=("runs/main-tawm-$TASK" "runs/main-fixed-$TASK")
OUT=results/prediction_error/$TASK
$PY -m evaluate.prediction_error --store "data/$TASK.zarr" --models "${MODELS[@]}" \
  --dt-grid 1ms 2.5ms 5ms 10ms 20ms 25ms 30ms 50ms --out "$OUT"
# 0.25 s of simulated time is more than the CLI's default 10 steps at 10 and 20 ms.
for pair in 10:25 20:12; do
  $PY -m evaluate.prediction_error --store "data/$TASK.zarr" --models "${MODELS[@]}" \
    --dt-grid "${pair%%:*}ms" --horizon "${pair##*:}" --out "$OUT-${pair%%:*}ms-0.25s"
done
pids=()
for run in "${MODELS[@]}"; do
  $PY -m evaluate.closed_loop.select --run "$run" --seeds 1 --episodes 20 --threads 1 &
  pids+=($!)
done
for pid in "${pids[@]}"; do wait "$pid"; done
CL=results/closed_loop/$TASK
$PY -m evaluate.closed_loop --models "tawm=${MODELS[0]}/checkpoints/best_closed_loop.pt" \
  "fixed=${MODELS[1]}/checkpoints/best_closed_loop.pt" --controllers policy expert --fixed-modes direct \
  --dt-grid 10ms 20ms 25ms 30ms 50ms --episodes 20 --seeds 2 3 --workers 2 --out "$CL"
$PY scripts/targets.py --tawm "${MODELS[0]}" --fixed "${MODELS[1]}" --prediction "$OUT" "$OUT-10ms-0.25s" "$OUT-20ms-0.25s" \
  --closed-loop "$CL" --closed-loop-model tawm | tee "$OUT/targets.txt"
