# The population's evaluation half (datasets_synthetic/population.yaml: odd members; the even
# ones calibrate and are never reported) at 4, 6, 8 and 16 views, 64^3 and 128^3: summary.md
# gives per setting the share of subjects that got an avatar, the median and 90th percentile of
# MPJPE and surface errors and every refusal with its reason; the plots show the median and the
# 10th-90th percentile band. 320 runs: a job for a cluster (README, "Cluster").
datasets:
  - {name: pop_01, spec: datasets_synthetic/population.yaml, member: 1}
  - {name: pop_03, spec: datasets_synthetic/population.yaml, member: 3}
  - {name: pop_05, spec: datasets_synthetic/population.yaml, member: 5}
  - {name: pop_07, spec: datasets_synthetic/population.yaml, member: 7}
  - {name: pop_09, spec: datasets_synthetic/population.yaml, member: 9}
  - {name: pop_11, spec: datasets_synthetic/population.yaml, member: 11}
  - {name: pop_13, spec: datasets_synthetic/population.yaml, member: 13}
  - {name: pop_15, spec: datasets_synthetic/population.yaml, member: 15}
  - {name: pop_17, spec: datasets_synthetic/population.yaml, member: 17}
  - {name: pop_19, spec: datasets_synthetic/population.yaml, member: 19}
  - {name: pop_21, spec: datasets_synthetic/population.yaml, member: 21}
  - {name: pop_23, spec: datasets_synthetic/population.yaml, member: 23}
  - {name: pop_25, spec: datasets_synthetic/population.yaml, member: 25}
  - {name: pop_27, spec: datasets_synthetic/population.yaml, member: 27}
  - {name: pop_29, spec: datasets_synthetic/population.yaml, member: 29}
  - {name: pop_31, spec: datasets_synthetic/population.yaml, member: 31}
  - {name: pop_33, spec: datasets_synthetic/population.yaml, member: 33}
  - {name: pop_35, spec: datasets_synthetic/population.yaml, member: 35}
  - {name: pop_37, spec: datasets_synthetic/population.yaml, member: 37}
  - {name: pop_39, spec: datasets_synthetic/population.yaml, member: 39}
  - {name: pop_41, spec: datasets_synthetic/population.yaml, member: 41}
  - {name: pop_43, spec: datasets_synthetic/population.yaml, member: 43}
  - {name: pop_45, spec: datasets_synthetic/population.yaml, member: 45}
  - {name: pop_47, spec: datasets_synthetic/population.yaml, member: 47}
  - {name: pop_49, spec: datasets_synthetic/population.yaml, member: 49}
  - {name: pop_51, spec: datasets_synthetic/population.yaml, member: 51}
  - {name: pop_53, spec: datasets_synthetic/population.yaml, member: 53}
  - {name: pop_55, spec: datasets_synthetic/population.yaml, member: 55}
  - {name: pop_57, spec: datasets_synthetic/population.yaml, member: 57}
  - {name: pop_59, spec: datasets_synthetic/population.yaml, member: 59}
  - {name: pop_61, spec: datasets_synthetic/population.yaml, member: 61}
  - {name: pop_63, spec: datasets_synthetic/population.yaml, member: 63}
  - {name: pop_65, spec: datasets_synthetic/population.yaml, member: 65}
  - {name: pop_67, spec: datasets_synthetic/population.yaml, member: 67}
  - {name: pop_69, spec: datasets_synthetic/population.yaml, member: 69}
  - {name: pop_71, spec: datasets_synthetic/population.yaml, member: 71}
  - {name: pop_73, spec: datasets_synthetic/population.yaml, member: 73}
  - {name: pop_75, spec: datasets_synthetic/population.yaml, member: 75}
  - {name: pop_77, spec: datasets_synthetic/population.yaml, member: 77}
  - {name: pop_79, spec: datasets_synthetic/population.yaml, member: 79}
views: [4, 6, 8, 16]
resolutions: [64, 128]
keep_failed: true
fuse: true           # each run's stages as one job (one process): the sweep's throughput
results: results/population
