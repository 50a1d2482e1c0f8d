# The spread over subjects: the first 6 of the population spec's 100 subjects at 4, 8 and 16
# views and 64^3 and 128^3; the plots show their mean and range as bands.
datasets:
  - {name: pop_00, spec: datasets_synthetic/population.yaml, member: 0}
  - {name: pop_01, spec: datasets_synthetic/population.yaml, member: 1}
  - {name: pop_02, spec: datasets_synthetic/population.yaml, member: 2}
  - {name: pop_03, spec: datasets_synthetic/population.yaml, member: 3}
  - {name: pop_04, spec: datasets_synthetic/population.yaml, member: 4}
  - {name: pop_05, spec: datasets_synthetic/population.yaml, member: 5}
views: [4, 8, 16]
resolutions: [64, 128]
keep_failed: true
results: results/population
