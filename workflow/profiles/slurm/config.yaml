# A SLURM cluster through snakemake-executor-plugin-slurm: every job is an sbatch job whose
# threads, mem_mb and runtime come from the rule (sized from measurements, see the README).
# Change the partition and account here or on the command line:
#   --default-resources slurm_partition=NAME slurm_account=NAME
executor: slurm
jobs: 64
latency-wait: 60
retries: 1
keep-going: true
rerun-incomplete: true
printshellcmds: false
default-resources:
  mem_mb: 2000
  runtime: 30
  slurm_partition: ""
# One SLURM job per run for its stages after the silhouettes: each is seconds of work behind a
# process start and a queue wait, so a run's 15 jobs go as one allocation (run one after
# another inside it; every rule's outputs, logs and benchmarks are kept as before). The
# dataset-wide jobs (render, segment, calibrate, check) and the aggregate stay their own.
groups:
  - visual_hull=run
  - slice_moments=run
  - fit_skeleton=run
  - pose_figures=run
  - align_reference=run
  - render_reference=run
  - reference_figure=run
  - divide_parts=run
  - displace=run
  - fit_body=run
  - avatar_figures=run
  - color=run
  - export=run
  - animate=run
  - viewer=run
  - evaluate=run
