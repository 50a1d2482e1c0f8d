# pose spec: both hands on the hips, elbows out (the forearms join the waist: a loop in every view)
name: hands_on_hips
description: 'pose spec: both hands on the hips, the elbows out to the sides'
seed: 12
subject:
  shape: {gender: 0.35, age: 0.5, muscle: 0.5, weight: 0.45, height: 0.5, proportions: 0.5}
  pose:
    upperarm01.L: [0.0, 0.0, 18.5]
    lowerarm01.L: [60.0, 0.0, -99.0]
    upperarm01.R: [0.0, 0.0, -18.5]
    lowerarm01.R: [60.0, 0.0, 99.0]
  clothing:
    skin: [205, 160, 130]
    top: [150, 110, 40]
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
