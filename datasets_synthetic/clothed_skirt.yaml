# clothed spec: a skirt to the knee, a blouse, long hair, shoes
name: clothed_skirt
description: 'a skirt to the knee, a blouse, long hair, shoes'
seed: 23
subject:
  shape: {gender: 0.1, age: 0.35, muscle: 0.4, weight: 0.4, height: 0.45, proportions: 0.5}
  pose:
    upperarm01.L: [0, 0, 14]
    upperarm01.R: [0, 0, -14]
    lowerarm01.L: [0, 0, 8]
    lowerarm01.R: [0, 0, -8]
    upperleg01.L: [0, 0, 3]
    upperleg01.R: [0, 0, -3]
  clothing:
    skin: [190, 140, 110]
    top: [190, 140, 110]
    bottom: [190, 140, 110]
    shoes: [120, 30, 40]
  texture: 0.04
  garments:
    - {kind: skirt, color: [40, 50, 120], thickness_m: 0.012, hem_height_m: 0.42}
    - {kind: shirt, color: [230, 220, 200], thickness_m: 0.012, sleeves: short, hem_m: -0.08}
    - {kind: shoes, color: [120, 30, 40], thickness_m: 0.01}
    - {kind: hair, color: [35, 25, 20], cap_m: 0.02, long_m: 0.2}
cameras: {count: 16, start_deg: 0, distance_m: 3.2, height_m: 1.0, target_height_m: 0.85, focal_px: 620}
image: {width: 256, height: 512}
background: {kind: gradient, color: [120, 130, 125], color2: [185, 185, 175]}
noise: {sigma: 1.5}
lighting: {direction: [0.3, 0.8, 0.5], ambient: 0.4}
