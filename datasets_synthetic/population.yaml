# A population of 100 subjects drawn from a seed: phenotypes, poses and clothing colours within
# ranges, each rendered from 16 views at 22.5 degree steps (the sweeps take views evenly from
# them). `python -m avatar_steps render datasets_synthetic/population.yaml OUT --member K`
# renders subject K; a config names it as {name: pop_07, spec: ..., member: 7}.
population:
  name: pop
  count: 100
  seed: 2024
  base:
    seed: 0
    subject: {texture: 0.04}
    cameras: {count: 16, start_deg: 0, distance_m: 3.2, height_m: 1.0, target_height_m: 0.85, focal_px: 620}
    image: {width: 256, height: 512}
    background: {kind: gradient, color: [120, 130, 125], color2: [185, 185, 175]}
    noise: {sigma: 1.5}
    lighting: {direction: [0.3, 0.8, 0.5], ambient: 0.4}
  ranges:
    shape:
      gender: [0.0, 1.0]
      age: [0.3, 0.7]
      muscle: [0.3, 0.7]
      weight: [0.3, 0.7]
      height: [0.3, 0.7]
      proportions: [0.4, 0.6]
    arm_abduction_deg: [-5, 25]     # both upper arms out (+) or in (-) from the rest A-pose
    elbow_deg: [0, 20]
    leg_abduction_deg: [0, 8]
    yaw_deg: [-40, 40]
    clothing:
      skin: [[170, 120, 90], [235, 195, 170]]
      top: [[20, 20, 60], [200, 80, 80]]
      bottom: [[20, 30, 60], [110, 90, 70]]
      shoes: [[10, 10, 10], [60, 50, 40]]
