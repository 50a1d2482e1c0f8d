# A high-resolution subject with fine prints (avatar_steps/patterns.py): 6 mm stripes on the top,
# 2 cm checks on the trousers, a logo on the chest and a face; 8 turntable views of 1024x2048
# (about 1.3 mm a pixel on the subject), for the texture map (docs/texture.md). Held-out views:
# `python -m avatar_steps render datasets_synthetic/hires.yaml OUT --heldout`.
name: hires
description: synthetic subject with fine printed patterns, 8 turntable views at 45 degrees, 1024x2048
seed: 21
subject:
  shape: {gender: 0.8, age: 0.4, muscle: 0.55, weight: 0.5, height: 0.55, proportions: 0.5}
  pose:
    upperarm01.L: [0, 0, 8]
    upperarm01.R: [0, 0, -8]
    lowerarm01.L: [0, 0, 10]
    lowerarm01.R: [0, 0, -10]
  clothing:
    skin: [205, 160, 130]
    top: [150, 60, 50]
    bottom: [60, 75, 120]
    shoes: [35, 30, 25]
  texture: 0.02
  patterns: [stripes, checks, logo, face]
cameras:
  count: 8
  start_deg: 0
  distance_m: 3.2
  height_m: 1.0
  target_height_m: 0.85
  focal_px: 2480
image: {width: 1024, height: 2048}
background: {kind: gradient, color: [120, 130, 125], color2: [185, 185, 175]}
noise: {sigma: 1.5}
lighting: {direction: [0.3, 0.8, 0.5], ambient: 0.4}
