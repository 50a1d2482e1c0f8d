# pose spec: sitting on air: thighs forward, knees bent about 70 degrees, arms forward for balance
name: sit_on_air
description: 'pose spec: sitting on air, thighs forward, knees bent about 70 degrees, arms forward'
seed: 9
subject:
  shape: {gender: 0.8, age: 0.4, muscle: 0.55, weight: 0.45, height: 0.5, proportions: 0.5}
  pose:
    upperleg01.L: [-65, 0, 0]
    lowerleg01.L: [70, 0, 0]
    upperleg01.R: [-65, 0, 0]
    lowerleg01.R: [70, 0, 0]
    upperarm01.L: [-81.3, -29.6, -32.3]
    upperarm01.R: [-81.3, 29.6, 32.3]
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
