# Every pose spec at 8 views and 128^3, the paper's method and the fit side by side
# (metrics paper_surface_mean_m and fit_surface_mean_m); the last four are the harder poses
# the paper's method does not claim: a leaning torso, sitting on air, arms crossing the torso,
# hands on the hips (the last two join the arms to the torso: the pose search finds them).
datasets:
  - {name: arms_raised, spec: datasets_synthetic/arms_raised.yaml}
  - {name: arms_forward, spec: datasets_synthetic/arms_forward.yaml}
  - {name: legs_apart, spec: datasets_synthetic/legs_apart.yaml}
  - {name: step, spec: datasets_synthetic/step.yaml}
  - {name: turned_torso, spec: datasets_synthetic/turned_torso.yaml}
  - {name: turned_away, spec: datasets_synthetic/turned_away.yaml}
  - {name: lean, spec: datasets_synthetic/lean.yaml}
  - {name: sit_on_air, spec: datasets_synthetic/sit_on_air.yaml}
  - {name: arms_crossed, spec: datasets_synthetic/arms_crossed.yaml}
  - {name: hands_on_hips, spec: datasets_synthetic/hands_on_hips.yaml}
views: [8]
resolutions: [128]
keep_failed: true
results: results/poses
