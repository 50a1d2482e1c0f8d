# The paper's "Roberto" as a turntable capture: 4 views at 90 degrees, 256x512, a cluttered room,
# soft floor shadow, a plate of slightly different exposure, JPEG, trousers close to the wall's
# colour; only the turntable's numbers (no focal length) reach dataset.yaml.
name: roberto
description: captured-style subject on a turntable, 4 views at 90 degrees, rough calibration
seed: 11
subject:
  shape: {gender: 1.0, age: 0.55, muscle: 0.55, weight: 0.6, height: 0.65, proportions: 0.5}
  pose:
    upperarm01.L: [0, 0, 14]
    upperarm01.R: [0, 0, -14]
    lowerarm01.L: [0, -10, 12]
    lowerarm01.R: [0, 10, -12]
    upperleg01.L: [0, 0, 4]
    upperleg01.R: [0, 0, -4]
  clothing:
    skin: [190, 145, 120]
    top: [160, 178, 210]
    bottom: [120, 125, 135]
    shoes: [40, 30, 25]
  texture: 0.05
cameras: {count: 4, start_deg: 0, distance_m: 3.4, height_m: 1.05, target_height_m: 0.9, focal_px: 640}
image: {width: 256, height: 512}
background: {kind: clutter, color: [150, 150, 145], color2: [185, 180, 170], floor: [120, 105, 90], objects: 8}
noise: {sigma: 2.5}
lighting: {direction: [0.4, 0.85, 0.35], ambient: 0.45}
capture:
  jitter: {distance_m: 0.04, height_m: 0.02, angle_deg: 1.5, focal: 0.0}
  exposure: 1.03
  shadow: 0.35
  shadow_blur_px: 6
  jpeg_quality: 90
  report_focal: false
