# clothed spec: a 3 cm jacket with a hem, flared trousers, shoes, a 4 cm bob
name: clothed_jacket
description: 'a 3 cm jacket with a hem, flared trousers, shoes, a 4 cm bob'
seed: 22
subject:
  shape: {gender: 0.3, age: 0.5, muscle: 0.5, weight: 0.55, height: 0.5, proportions: 0.5}
  pose:
    upperarm01.L: [0, 0, 12]
    upperarm01.R: [0, 0, -12]
    lowerarm01.L: [0, 0, 12]
    lowerarm01.R: [0, 0, -12]
    upperleg01.L: [0, 0, 4]
    upperleg01.R: [0, 0, -4]
  clothing:
    skin: [225, 185, 160]
    top: [230, 230, 220]
    bottom: [225, 185, 160]
    shoes: [90, 50, 30]
  texture: 0.04
  garments:
    - {kind: jacket, color: [70, 90, 60], thickness_m: 0.03, sleeves: long, hem_m: 0.08}
    - {kind: trousers, color: [40, 40, 50], thickness_m: 0.012, flare_m: 0.04}
    - {kind: shoes, color: [90, 50, 30], thickness_m: 0.012}
    - {kind: hair, color: [150, 110, 60], cap_m: 0.04, ears: covered}
cameras: {count: 16, start_deg: 0, distance_m: 3.2, height_m: 1.0, target_height_m: 0.85, focal_px: 620}
image: {width: 256, height: 512}
background: {kind: gradient, color: [120, 130, 125], color2: [185, 185, 175]}
noise: {sigma: 1.5}
lighting: {direction: [0.3, 0.8, 0.5], ambient: 0.4}
