# pose spec: a walking step, left leg forward with the knee a little bent, right leg back
name: step
description: 'pose spec: a walking step, left leg forward with the knee a little bent,
  right leg back'
seed: 6
subject:
  shape: {gender: 0.9, age: 0.45, muscle: 0.6, weight: 0.5, height: 0.55, proportions: 0.5}
  pose:
    upperleg01.L: [-22, 0, 0]
    lowerleg01.L: [12, 0, 0]
    upperleg01.R: [14, 0, 0]
    upperarm01.L: [0, 0, 5]
    upperarm01.R: [0, 0, -5]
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
