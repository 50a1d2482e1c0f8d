# One machine: all cores, keep going past a failed job, rerun what was interrupted.
cores: all
keep-going: true
rerun-incomplete: true
printshellcmds: false
latency-wait: 5
