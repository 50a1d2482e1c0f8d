#!/usr/bin/env bash
# Stop the SLURM daemons named as arguments (those start_slurm.sh started).
for d in "$@"; do
  pkill -x "$d" 2>/dev/null || true
done
exit 0
