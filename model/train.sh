#!/usr/bin/env bash
# The commands that made the shipped checkpoints (see model/README.md). Run from the repo root.
# Data: `cmacf-viz synth runs/synth2000 --scenes 2000 --seed 1 --size 240 --clutter 1-3`.
# Each run resumes from its last state (`--resume`), so a stopped machine loses at most an epoch.
set -euo pipefail
DATA=${DATA:-runs/synth2000}
OUT=${OUT:-runs/train}
CLI=${CLI:-.venv/bin/cmacf-viz}
# --preset cpu-fast: one pass over the split per epoch (the runs below predate the paper preset,
# now train's default, whose epoch is 1,000 batches of 32).
common=(--data "$DATA" --preset cpu-fast --batch-size 8 --workers 0 --no-progress --seed 123 --resume)
run() { # threads nice name size epochs [extra…]
  local threads=$1 nice=$2 name=$3 size=$4 epochs=$5; shift 5
  mkdir -p "$OUT/$name"
  OMP_NUM_THREADS=$threads nice -n "$nice" "$CLI" train --model "$name" --out "$OUT/$name" --size "$size" \
    --epochs "$epochs" "${common[@]}" "$@" >>"$OUT/$name.log" 2>&1
}
# The four baselines (2026-12-13): side by side on the 2-core CPU, niced; each was stopped at a
# fixed wall-clock deadline (its card records the epochs it completed) and then finalised with
# `--epochs <completed>`.
if [[ "${BASELINES:-1}" == 1 ]]; then
  run 1 5 grconvnet3 112 8 &
  run 1 10 ggcnn 120 10 &
  run 1 10 se-resunet 112 6 --config base_width=16 &
  run 1 10 tf-grasp 224 6 --config embed_dim=32 &
  wait
fi
# CMACF-Net (2026-12-15): alone on the machine, both cores, bf16 autocast (AMX), 20 epochs.
# (The 2026-12-13 run shared the CPU with the four above, fp32, and was stopped after 9 of 12
# epochs at 84.5 %.)
if [[ "${CMACF:-1}" == 1 ]]; then
  run 2 0 cmacf 112 20 --precision bf16
fi
# Continuation of the baselines (2026-12-17; CONTINUE=1): the 2026-12-13 runs' resume states were
# lost with their machine, so each run restarts from its shipped weights (`--init`, a warm start:
# the checkpoint's epochs count as done, the LR decay goes on, Adam restarts) toward CMACF-Net's
# 20 epochs, one thread each, side by side with other work on the 2-core CPU, in this order; a
# run cut at the session's deadline is finalised with `--epochs <completed>` (its card says so).
if [[ "${CONTINUE:-0}" == 1 ]]; then
  OUT=${OUT2:-runs/train2}
  run 1 10 ggcnn 120 20 --init model/ggcnn.safetensors
  run 1 10 grconvnet3 112 20 --init model/grconvnet3.safetensors
fi
# Session 6 (2026-12-17 afternoon; CONTINUE2=1): GG-CNN resumed from its 10-epoch state to 20, and
# SE-ResUNet warm-started from its 1-epoch weights, both niced below the lever runs and with the
# decoded samples cached; then GR-ConvNet3 resumed from its 7-epoch state and TF-Grasp was
# warm-started from its 1-epoch weights; the runs still going
# at the session's deadline were cut and finalised with `--epochs <completed>`.
if [[ "${CONTINUE2:-0}" == 1 ]]; then
  OUT=${OUT2:-runs/train2}
  common+=(--cache)
  run 1 15 ggcnn 120 20 --init model/ggcnn.safetensors &
  run 1 15 se-resunet 112 20 --init model/se-resunet.safetensors --config base_width=16 &
  wait %1
  run 1 10 grconvnet3 112 20 --init model/grconvnet3.safetensors &  # resumes its 7-epoch state
  run 1 10 tf-grasp 224 20 --init model/tf-grasp.safetensors --config embed_dim=32 &
  wait
fi
# Session 7 (2026-12-17 evening; CONTINUE3=1): SE-ResUNet resumed from its 6-epoch state and,
# once the lighting runs below were done, TF-Grasp from its 3-epoch state, both towards 20 on one
# core each; cut at the session's deadline after an epoch ended and finalised with
# `--epochs <completed>` (runs/train2/finalise7.sh).
if [[ "${CONTINUE3:-0}" == 1 ]]; then
  OUT=${OUT2:-runs/train2}
  common+=(--cache)
  run 1 10 se-resunet 112 20 --init model/se-resunet.safetensors --config base_width=16 &
  run 1 10 tf-grasp 224 20 --init model/tf-grasp.safetensors --config embed_dim=32 &
  wait
fi
# The mesh lever's objects (LEVERS2 and LIGHTING): pybullet's random objects as half of the draws
pybullet_meshes() { .venv/bin/python -c "import pybullet_data, os; print(os.path.join(pybullet_data.getDataPath(), 'random_urdfs'))"; }
FAMS=box,cylinder,sphere,capsule,torus,cone,polygon,letter,mug,tool,user,user,user,user,user,user,user,user,user,user
# Lever ablation (2026-12-17; ABLATION=1, issue 13): 1000-scene sets, generator seed 11, one
# lever each, GG-CNN from scratch, 6 epochs, cached decoded samples; scored by
# bench/lever_ablation.py (see docs/data.md).
if [[ "${ABLATION:-0}" == 1 ]]; then
  synth() { local out=$1; shift; [ -f "$out/synth.json" ] || "$CLI" synth "$out" --scenes 1000 --seed 11 \
    --size 240 --clutter 1-3 --workers 1 "$@"; }
  synth runs/synthD1000
  synth runs/synthJ1000 --label-rule jacquard --camera jacquard --placement touching
  synth runs/synthC1000 --camera jacquard
  synth runs/synthL1000 --label-rule jacquard
  synth runs/synthT1000 --placement touching
  OUT=runs/ablation
  for set in D J C L T; do
    DATA=runs/synth${set}1000 common=(--data runs/synth${set}1000 --preset cpu-fast --batch-size 8 --workers 0 \
      --no-progress --seed 123 --resume --cache)
    mkdir -p "$OUT/$set"
    OMP_NUM_THREADS=1 nice -n 10 "$CLI" train --model ggcnn --out "$OUT/$set" --size 120 --epochs 6 \
      "${common[@]}" >>"$OUT/$set.log" 2>&1
  done
  # the 224-px lever: today's recipe at 228 (GG-CNN needs a multiple of 12) instead of 120
  OMP_NUM_THREADS=1 nice -n 10 "$CLI" train --model ggcnn --out "$OUT/D228" --size 228 --epochs 6 \
    --data runs/synthD1000 --preset cpu-fast --batch-size 8 --workers 0 --no-progress --seed 123 --resume --cache \
    >>"$OUT/D228.log" 2>&1
  # CMACF-Net: 2 more epochs from its shipped weights on all three levers, and (the control, same
  # budget) on today's recipe
  for set in J D; do
    OMP_NUM_THREADS=1 nice -n 10 "$CLI" train --model cmacf --out "$OUT/cmacf-$set" --data runs/synth${set}1000 \
      --size 112 --init model/cmacf.safetensors --preset cpu-fast --epochs 22 --batch-size 8 --workers 0 \
      --no-progress --seed 123 --resume --cache >>"$OUT/cmacf-$set.log" 2>&1
  done
fi
# More levers (2026-12-17 afternoon; LEVERS2=1): more object shapes (pybullet's 1,000 random
# objects, zlib licence, from the registry's `pybullet` wheel: `pip install pybullet==3.2.7`, used
# only here; half of the draws), stereo depth for half the training examples, and every lever at
# once; the 228-px run above resumed to its 6 epochs. Same seed, size, budget and network.
if [[ "${LEVERS2:-0}" == 1 ]]; then
  MESH=$(pybullet_meshes)
  synth() { local out=$1; shift; [ -f "$out/synth.json" ] || "$CLI" synth "$out" --scenes 1000 --seed 11 \
    --size 240 --clutter 1-3 --workers 1 --quiet "$@"; }
  synth runs/synthM1000 --meshes "$MESH" --families "$FAMS"
  synth runs/synthA1000 --meshes "$MESH" --families "$FAMS" --label-rule jacquard --camera jacquard --placement touching
  OUT=runs/ablation
  lever() { local name=$1 set=$2; shift 2
    OMP_NUM_THREADS=1 nice -n 10 "$CLI" train --model ggcnn --name ggcnn --out "$OUT/$name" --size 120 --epochs 6 \
      --data "runs/synth${set}1000" --preset cpu-fast --batch-size 8 --workers 0 --no-progress --seed 123 --resume \
      --cache "$@" >>"$OUT/$name.log" 2>&1; }
  lever M M
  lever S D --stereo-share 0.5
  lever A A --stereo-share 0.5
  OMP_NUM_THREADS=1 nice -n 10 "$CLI" train --model cmacf --out "$OUT/cmacf-A" --data runs/synthA1000 --size 112 \
    --init model/cmacf.safetensors --preset cpu-fast --epochs 22 --batch-size 8 --workers 0 --no-progress --seed 123 \
    --resume --cache --stereo-share 0.5 >>"$OUT/cmacf-A.log" 2>&1
  # the combination chosen on synthetic figures only (docs/data.md): camera, labels, meshes
  synth runs/synthB1000 --meshes "$MESH" --families "$FAMS" --label-rule jacquard --camera jacquard
  lever B B
  OMP_NUM_THREADS=1 nice -n 10 "$CLI" train --model cmacf --out "$OUT/cmacf-B" --data runs/synthB1000 --size 112 \
    --init model/cmacf.safetensors --preset cpu-fast --epochs 22 --batch-size 8 --workers 0 --no-progress --seed 123 \
    --resume --cache >>"$OUT/cmacf-B.log" 2>&1
fi
# The lighting lever (2026-12-17 evening; LIGHTING=1): today's recipe under soft, mostly ambient
# light (`--lighting jacquard`); the same draws, so runs/synthG1000 has synthD1000's scenes, depth
# and labels byte for byte and only the RGB differs. GG-CNN sees depth only (its run would be D's),
# so the lever is measured with CMACF-Net: 2 more epochs from its shipped weights, as cmacf-D.
if [[ "${LIGHTING:-0}" == 1 ]]; then
  [ -f runs/synthG1000/synth.json ] || "$CLI" synth runs/synthG1000 --scenes 1000 --seed 11 --size 240 --clutter 1-3 \
    --workers 1 --quiet --lighting jacquard
  OUT=runs/ablation
  OMP_NUM_THREADS=1 nice -n 5 "$CLI" train --model cmacf --out "$OUT/cmacf-G" --data runs/synthG1000 --size 112 \
    --init model/cmacf.safetensors --preset cpu-fast --epochs 22 --batch-size 8 --workers 0 --no-progress --seed 123 \
    --resume --cache >>"$OUT/cmacf-G.log" 2>&1
  # lighting lowered none of the shared synthetic figures (docs/data.md), so by the rule it joins the
  # chosen combination: B's scenes (camera, labels, meshes) under the soft light, CMACF-Net as cmacf-B
  MESH=$(pybullet_meshes)
  [ -f runs/synthBG1000/synth.json ] || "$CLI" synth runs/synthBG1000 --scenes 1000 --seed 11 --size 240 \
    --clutter 1-3 --workers 1 --quiet --meshes "$MESH" --families "$FAMS" --label-rule jacquard --camera jacquard \
    --lighting jacquard
  OMP_NUM_THREADS=1 nice -n 5 "$CLI" train --model cmacf --out "$OUT/cmacf-BG" --data runs/synthBG1000 --size 112 \
    --init model/cmacf.safetensors --preset cpu-fast --epochs 22 --batch-size 8 --workers 0 --no-progress --seed 123 \
    --resume --cache >>"$OUT/cmacf-BG.log" 2>&1
fi
