#!/usr/bin/env bash
# The chaos run (deploy/chaos.py has the details): router, physics, controller,
# gym server and an RL client on loopback while a seeded schedule SIGKILLs and
# SIGSTOP/SIGCONTs them, one at a time; a monitor checks every arm command (finite, within
# the limits), the hold after each controller or router fault (<= 100 ms), that every
# service comes back, and that the client's completed episodes all replay identically.
#
#   deploy/chaos.sh [--duration SECONDS] [--seed N] [--bin target/release/catchds]
#                   [--out DIR] [--scenario throw] [--models DIR]
#
# Defaults: 600 s of faults, seed 1, the release binary (else the debug one), logs and
# report.json in a new directory under $TMPDIR. Needs the venv (`make venv`). Exit status:
# 0 all checks hold, 1 a check failed (report.json's "failures" say which), 2 no stack.
set -euo pipefail
ROOT=$(cd "$(dirname "$0")/.." && pwd)
PY=$ROOT/target/venv/bin/python
[[ -x $PY ]] || { echo "chaos.sh: no venv at $ROOT/target/venv: run \`make venv native\` first" >&2; exit 2; }
exec "$PY" "$ROOT/deploy/chaos.py" "$@"
