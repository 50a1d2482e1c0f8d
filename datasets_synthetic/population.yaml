# A population of 100 standing subjects drawn from a seed (avatar_steps/population.py): phenotypes,
# arms from against the torso to above the shoulders, elbows bent up to 100 degrees, hands on hips,
# one leg forwards or back with its knee bent, the torso turned and leant, any facing, clothing
# colours, about half of them in garments and hair from the outfits below; each rendered from a
# ring of 16 cameras at 22.5 degree steps jittered by up to 10 degrees, at drawn heights, focal
# lengths and image sizes (the sweeps take views evenly from them). Even members calibrate (the
# pose stage's constants may be set on them), odd members evaluate (reported only: no constant is
# chosen by looking at them). `python -m avatar_steps render datasets_synthetic/population.yaml
# OUT --member K` renders subject K; a config names it as {name: pop_07, spec: ..., member: 7}.
population:
  name: pop
  count: 100
  seed: 2024
  split: parity                     # even members: calibration; odd members: evaluation (reported only)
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
    arm_abduction_deg: [-12, 80]    # each upper arm from against the torso (-) to above the shoulder
    elbow_deg: [0, 100]
    elbow_forward: 0.5              # the share of elbows bent forwards (the others out, sideways)
    hands_on_hips: 0.1
    leg_abduction_deg: [0, 10]
    leg_swing_deg: [-25, 25]        # one leg forwards (+) or back (-)
    knee_deg: [0, 40]               # that leg's knee
    torso_turn_deg: [-30, 30]
    torso_lean_deg: [0, 15]         # in a direction drawn uniformly
    yaw_deg: [-180, 180]            # any facing
    cameras: {azimuth_jitter_deg: 10, height_m: [0.8, 1.6], focal_px: [450, 900]}
    image: {sizes: [[256, 512], [240, 480], [320, 640]]}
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
