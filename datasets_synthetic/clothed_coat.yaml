# clothed spec: loose: a 4.5 cm coat to the thighs, trousers, big shoes, a ponytail
name: clothed_coat
description: 'loose: a 4.5 cm coat to the thighs, trousers, big shoes, a ponytail'
seed: 25
subject:
  shape: {gender: 0.75, age: 0.55, muscle: 0.5, weight: 0.6, height: 0.6, proportions: 0.5}
  pose:
    upperarm01.L: [0, 0, 14]
    upperarm01.R: [0, 0, -14]
    lowerarm01.L: [0, 0, 14]
    lowerarm01.R: [0, 0, -14]
    upperleg01.L: [0, 0, 4]
    upperleg01.R: [0, 0, -4]
  clothing:
    skin: [200, 150, 120]
    top: [230, 225, 215]
    bottom: [200, 150, 120]
    shoes: [25, 20, 15]
  texture: 0.04
  garments:
    - {kind: jacket, color: [150, 120, 80], thickness_m: 0.045, sleeves: long, hem_m: 0.25}
    - {kind: trousers, color: [50, 50, 60], thickness_m: 0.015}
    - {kind: shoes, color: [25, 20, 15], thickness_m: 0.03}
    - {kind: hair, color: [80, 55, 35], cap_m: 0.015, ponytail: {length_m: 0.22, radius_m: 0.03}}
cameras: {count: 16, start_deg: 0, distance_m: 3.2, height_m: 1.0, target_height_m: 0.85, focal_px: 620}
image: {width: 256, height: 512}
background: {kind: gradient, color: [120, 130, 125], color2: [185, 185, 175]}
noise: {sigma: 1.5}
lighting: {direction: [0.3, 0.8, 0.5], ambient: 0.4}
