# clothed spec: a dress to mid-shin with short sleeves, a bun, shoes
name: clothed_dress
description: 'a dress to mid-shin with short sleeves, a bun, shoes'
seed: 24
subject:
  shape: {gender: 0.2, age: 0.6, muscle: 0.45, weight: 0.6, height: 0.55, proportions: 0.5}
  pose:
    upperarm01.L: [0, 0, 16]
    upperarm01.R: [0, 0, -16]
    lowerarm01.L: [0, 0, 12]
    lowerarm01.R: [0, 0, -12]
    upperleg01.L: [0, 0, 2]
    upperleg01.R: [0, 0, -2]
  clothing:
    skin: [215, 170, 140]
    top: [215, 170, 140]
    bottom: [215, 170, 140]
    shoes: [30, 30, 30]
  texture: 0.04
  garments:
    - {kind: dress, color: [150, 50, 110], thickness_m: 0.015, hem_height_m: 0.25, sleeves: short}
    - {kind: shoes, color: [30, 30, 30], thickness_m: 0.012}
    - {kind: hair, color: [110, 90, 80], cap_m: 0.02, bun: {radius_m: 0.055}}
cameras: {count: 16, start_deg: 0, distance_m: 3.2, height_m: 1.0, target_height_m: 0.85, focal_px: 620}
image: {width: 256, height: 512}
background: {kind: gradient, color: [120, 130, 125], color2: [185, 185, 175]}
noise: {sigma: 1.5}
lighting: {direction: [0.3, 0.8, 0.5], ambient: 0.4}
