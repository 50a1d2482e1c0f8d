# A population of 100 subjects drawn from a seed: phenotypes, poses and clothing colours within
# ranges, about half of them in garments and hair drawn from the outfits below (from each
# member's own random stream: the others are drawn as they were before outfits existed), each
# rendered from 16 views at 22.5 degree steps (the sweeps take views evenly from them). `python -m avatar_steps render datasets_synthetic/population.yaml OUT --member K`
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
  outfits:
    clothed: 0.5
    choices:
      - - {kind: shirt, thickness_m: [0.006, 0.012], sleeves: [short, long], hem_m: [-0.08, 0.0], color: [[30, 30, 40], [220, 220, 210]]}
        - {kind: trousers, thickness_m: [0.006, 0.015], color: [[20, 25, 50], [90, 80, 70]]}
        - {kind: shoes, probability: 0.6, thickness_m: [0.008, 0.015], color: [[10, 10, 10], [90, 60, 40]]}
        - {kind: hair, cap_m: [0.006, 0.02], color: [[20, 15, 10], [160, 120, 70]]}
      - - {kind: jacket, thickness_m: [0.02, 0.035], sleeves: long, hem_m: [0.0, 0.12], color: [[30, 30, 30], [150, 120, 90]]}
        - {kind: trousers, thickness_m: [0.008, 0.015], flare_m: [0.0, 0.03], color: [[20, 25, 50], [90, 80, 70]]}
        - {kind: shoes, thickness_m: [0.01, 0.02], color: [[10, 10, 10], [90, 60, 40]]}
        - {kind: hair, cap_m: [0.01, 0.04], ears: [free, covered], color: [[20, 15, 10], [160, 120, 70]]}
      - - {kind: skirt, thickness_m: [0.008, 0.015], hem_height_m: [0.35, 0.5], color: [[30, 30, 80], [160, 60, 80]]}
        - {kind: shirt, thickness_m: [0.006, 0.012], sleeves: [none, short], hem_m: [-0.1, -0.05], color: [[150, 150, 150], [240, 235, 225]]}
        - {kind: shoes, thickness_m: [0.008, 0.012], color: [[10, 10, 10], [120, 40, 40]]}
        - {kind: hair, cap_m: [0.01, 0.02], long_m: [0.08, 0.22], color: [[20, 15, 10], [160, 120, 70]]}
      - - {kind: dress, thickness_m: [0.01, 0.02], hem_height_m: [0.15, 0.35], sleeves: [none, short], color: [[40, 40, 60], [180, 80, 120]]}
        - {kind: shoes, thickness_m: [0.008, 0.012], color: [[10, 10, 10], [60, 40, 30]]}
        - {kind: hair, cap_m: [0.01, 0.025], bun: {radius_m: [0.04, 0.06]}, color: [[20, 15, 10], [160, 120, 70]]}
      - - {kind: jacket, thickness_m: [0.035, 0.05], sleeves: long, hem_m: [0.15, 0.3], color: [[40, 35, 30], [170, 140, 100]]}
        - {kind: trousers, thickness_m: [0.01, 0.015], color: [[20, 25, 50], [90, 80, 70]]}
        - {kind: shoes, thickness_m: [0.02, 0.03], color: [[10, 10, 10], [60, 40, 30]]}
        - {kind: hair, cap_m: [0.01, 0.02], ponytail: {length_m: [0.12, 0.25], radius_m: [0.02, 0.035]}, color: [[20, 15, 10], [160, 120, 70]]}
