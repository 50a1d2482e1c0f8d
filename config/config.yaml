# The Snakefile's default config: wolf at 8 and 4 views, 64^3 and 128^3 (`make reproduce` runs
# config/paper.yaml instead; `make reproduce CONFIG=config/config.yaml` runs this one).
# Validated against workflow/schemas/config.schema.yaml.
datasets:
  - name: wolf
    spec: datasets_synthetic/wolf.yaml      # rendered into results/datasets/wolf
  # - name: mine
  #   path: path/to/mine                   # a dataset folder anywhere (docs/conventions.md)
views: [8, 4]          # view counts, taken evenly from each dataset's views
resolutions: [64, 128] # voxels along the longest side of the silhouettes' box
hull:
  backend: octree      # octree (coarse to fine, the sweep's voxels), cpu (OpenCV plane sweep), gl (moderngl)
  conservative: false  # true: whole-footprint test; the hull contains the subject
segment:
  threshold: 12.0      # colour difference (CIELAB units, lightness half-weighted)
reference:
  shape: null          # Anny phenotype of the reference body (6 values 0..1); null = neutral
  faces: null          # decimate to about this many triangles (the paper's Hiro: 8554); null = 27420
reshape:
  method: fit          # avatar.ply from the fitted body (fit) or the paper's mapping (paper); both written
results: results
