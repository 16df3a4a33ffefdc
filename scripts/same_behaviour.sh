#!/usr/bin/env bash
# Whether two catchds binaries behave the same, byte for byte: the per-trial CSV of
# `demo --scenario all --trials N --seed 1 --out DIR` and the `sim --trace` of every scene.
# For refactors that must change no behaviour (build the old one from a git worktree).
#   usage: scripts/same_behaviour.sh OLD_BIN NEW_BIN [TRIALS]   (default 200; run from the repo root)
set -euo pipefail
old=$(realpath "$1"); new=$(realpath "$2"); trials=${3:-200}
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
status=0
for bin in old new; do
  exe=$old; [ "$bin" = new ] && exe=$new
  mkdir -p "$work/$bin/models"
  for scene in throw slope wire; do
    "$exe" sim --scenario "$scene" --seed 7 --duration 3 --trace "$work/$bin/trace_$scene.csv" >/dev/null
  done
  echo "$bin: demo --trials $trials (models trained afresh)" >&2
  "$exe" demo --scenario all --trials "$trials" --seed 1 --models "$work/$bin/models" --out "$work/$bin/demo" >"$work/$bin/table.txt"
done
for f in trace_throw.csv trace_slope.csv trace_wire.csv; do
  if cmp -s "$work/old/$f" "$work/new/$f"; then echo "same: $f ($(wc -l < "$work/new/$f") rows)"; else echo "DIFFERENT: $f"; status=1; fi
done
for f in "$work"/new/models/*.json; do
  b=$(basename "$f")
  if cmp -s "$work/old/models/$b" "$f"; then echo "same: models/$b"; else echo "DIFFERENT: models/$b"; status=1; fi
done
for f in "$work"/new/demo/*.csv; do
  b=$(basename "$f")
  if cmp -s "$work/old/demo/$b" "$f"; then echo "same: demo/$b ($(wc -l < "$f") rows)"; else echo "DIFFERENT: demo/$b"; status=1; fi
done
exit $status
