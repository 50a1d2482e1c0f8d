# The sweep over resolution and view count: one of the population spec's 100 subjects,
# rendered from 16 views; every combination is built once (Snakemake caches each stage).
# Runs the pipeline refuses (a 32^3 hull cannot tell front from back, two views cannot carve a
# body) are recorded as failed rows instead of stopping the sweep (keep_failed).
datasets:
  - {name: pop_03, spec: datasets_synthetic/population.yaml, member: 3}
views: [2, 3, 4, 6, 8, 12, 16]
resolutions: [32, 64, 128, 256]
keep_failed: true
fuse: true           # each run's stages as one job (one process): the sweep's throughput
results: results/sweep
