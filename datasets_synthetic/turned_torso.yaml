# pose spec: the torso turned 30 degrees to the left over the hips
name: turned_torso
description: 'pose spec: the torso turned 30 degrees to the left over the hips'
seed: 7
subject:
  shape: {gender: 0.3, age: 0.5, muscle: 0.5, weight: 0.5, height: 0.5, proportions: 0.5}
  pose:
    spine03: [0, 15, 0]
    spine02: [0, 15, 0]
    upperarm01.L: [0, 0, 8]
    upperarm01.R: [0, 0, -8]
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
