# pose spec: legs wide apart, arms slightly out
name: legs_apart
description: 'pose spec: legs wide apart, arms slightly out'
seed: 5
subject:
  shape: {gender: 0.6, age: 0.6, muscle: 0.4, weight: 0.7, height: 0.6, proportions: 0.5}
  pose:
    upperleg01.L: [0, 0, 14]
    upperleg01.R: [0, 0, -14]
    upperarm01.L: [0, 0, 10]
    upperarm01.R: [0, 0, -10]
  clothing:
    skin: [205, 160, 130]
    top: [150, 40, 40]
    bottom: [40, 55, 110]
    shoes: [35, 30, 25]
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
