# clothed spec: tight: a 1 cm T-shirt, 1 cm trousers, a short hair cap
name: clothed_tshirt
description: 'tight: a 1 cm T-shirt, 1 cm trousers, a short hair cap'
seed: 21
subject:
  shape: {gender: 0.85, age: 0.4, muscle: 0.55, weight: 0.45, height: 0.6, proportions: 0.5}
  pose:
    upperarm01.L: [0, 0, 8]
    upperarm01.R: [0, 0, -8]
    lowerarm01.L: [0, 0, 10]
    lowerarm01.R: [0, 0, -10]
    upperleg01.L: [0, 0, 3]
    upperleg01.R: [0, 0, -3]
  clothing:
    skin: [205, 160, 130]
    top: [205, 160, 130]
    bottom: [205, 160, 130]
    shoes: [35, 30, 25]
  texture: 0.04
  garments:
    - {kind: shirt, color: [190, 60, 50], thickness_m: 0.01, sleeves: short, hem_m: -0.04}
    - {kind: trousers, color: [45, 60, 110], thickness_m: 0.01}
    - {kind: hair, color: [60, 40, 25], cap_m: 0.012}
cameras: {count: 16, start_deg: 0, distance_m: 3.2, height_m: 1.0, target_height_m: 0.85, focal_px: 620}
image: {width: 256, height: 512}
background: {kind: gradient, color: [120, 130, 125], color2: [185, 185, 175]}
noise: {sigma: 1.5}
lighting: {direction: [0.3, 0.8, 0.5], ambient: 0.4}
