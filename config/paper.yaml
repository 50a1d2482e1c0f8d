# The paper's Table 1 (the default of `make reproduce`): Wolf (synthetic, 8 images, 64^3),
# Roberto (turntable capture, 4 images at 90 degrees, 64^3) and Miki (turntable capture,
# 4 images, 128^3), all 256x512; the captured sets are calibrated roughly from the turntable.
datasets:
  - {name: wolf, spec: datasets_synthetic/wolf.yaml, views: [8], resolutions: [64]}
  - {name: roberto, spec: datasets_synthetic/roberto.yaml, views: [4], resolutions: [64], margin_px: 2}
  - {name: miki, spec: datasets_synthetic/miki.yaml, views: [4], resolutions: [128], margin_px: 1}
views: [8]
resolutions: [64]
hull: {backend: octree, conservative: false}
segment: {threshold: 12.0}
reference: {shape: null, faces: null}
results: results
