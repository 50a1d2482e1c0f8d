# pose spec: both arms raised in a V above the shoulders
name: arms_raised
description: 'pose spec: both arms raised in a V above the shoulders'
seed: 3
subject:
  shape: {gender: 0.2, age: 0.4, muscle: 0.5, weight: 0.45, height: 0.45, proportions: 0.5}
  pose:
    upperarm01.L: [0, 0, 100]
    upperarm01.R: [0, 0, -100]
  clothing:
    skin: [190, 140, 110]
    top: [30, 120, 60]
    bottom: [90, 70, 50]
    shoes: [20, 20, 20]
  texture: 0.04
cameras: {count: 8, start_deg: 0, distance_m: 3.2, height_m: 1.0, target_height_m: 0.85,
  focal_px: 620}
image: {width: 256, height: 512}
background:
  kind: gradient
  color: [120, 130, 125]
  color2: [185, 185, 175]
noise: {sigma: 1.5}
lighting:
  direction: [0.3, 0.8, 0.5]
  ambient: 0.4
