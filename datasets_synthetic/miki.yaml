# The paper's "Miki" as a turntable capture: 4 views, 256x512, hull at 128^3 in the paper's
# table; a different subject and pose from roberto and wolf, the focal length known from the
# camcorder's zoom setting.
name: miki
description: captured-style subject on a turntable, 4 views, rough calibration with a known focal length
seed: 12
subject:
  shape: {gender: 0.1, age: 0.4, muscle: 0.45, weight: 0.4, height: 0.4, proportions: 0.55}
  pose:
    upperarm01.L: [0, 0, 20]
    upperarm01.R: [0, 0, -20]
    lowerarm01.L: [0, 0, 15]
    lowerarm01.R: [0, 0, -15]
    spine03: [0, 8, 0]
  yaw_deg: 10
  clothing:
    skin: [220, 180, 155]
    top: [200, 60, 120]
    bottom: [100, 65, 50]
    shoes: [200, 200, 200]
  texture: 0.05
cameras: {count: 4, start_deg: 30, distance_m: 3.1, height_m: 0.95, target_height_m: 0.8, focal_px: 600}
image: {width: 256, height: 512}
background: {kind: clutter, color: [70, 80, 100], color2: [120, 125, 140], floor: [90, 80, 75], objects: 10}
noise: {sigma: 3.0}
lighting: {direction: [-0.3, 0.8, 0.5], ambient: 0.4}
capture:
  jitter: {distance_m: 0.05, height_m: 0.03, angle_deg: 2.0, focal: 0.02}
  exposure: 0.97
  shadow: 0.4
  shadow_blur_px: 5
  jpeg_quality: 85
  report_focal: true
