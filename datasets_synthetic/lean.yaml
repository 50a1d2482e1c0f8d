# pose spec: the torso leaning forward and to the subject's right over the hips (not vertical)
name: lean
description: 'pose spec: the torso leaning forward and to the right over the hips, about 25 degrees from vertical'
seed: 8
subject:
  shape: {gender: 0.2, age: 0.5, muscle: 0.5, weight: 0.55, height: 0.5, proportions: 0.5}
  pose:
    spine02: [12, 0, 6]
    spine03: [10, 0, 6]
    upperarm01.L: [0, 0, 10]
    upperarm01.R: [0, 0, -10]
  clothing:
    skin: [205, 160, 130]
    top: [40, 110, 150]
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
