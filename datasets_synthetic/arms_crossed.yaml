# pose spec: the forearms folded across the front of the torso (the arms cross it in the side views)
name: arms_crossed
description: 'pose spec: the forearms folded across the front of the torso, crossing it in the side views'
seed: 10
subject:
  shape: {gender: 0.6, age: 0.6, muscle: 0.4, weight: 0.6, height: 0.5, proportions: 0.5}
  pose:
    upperarm01.L: [-19.0, -17.6, -20.5]
    lowerarm01.L: [-20.5, -62.7, -22.2]
    upperarm01.R: [-19.0, 17.6, 20.5]
    lowerarm01.R: [-9.8, 61.3, 22.8]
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
