#!/usr/bin/env bash
# Stop the SLURM daemons named as arguments (those start_slurm.sh started). When it stops the
# controller it also removes the slurm.conf start_slurm.sh wrote: with a configuration but no
# controller, every SLURM client call (and Snakemake's SLURM plugin, at each start) waits ~9 s
# for a controller that is gone.
for d in "$@"; do
  pkill -x "$d" 2>/dev/null || true
done
case " $* " in
  *" slurmctld "*) rm -f /etc/slurm/slurm.conf ;;
esac
exit 0
