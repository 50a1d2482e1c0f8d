# The clothed subjects (garments and hair as geometry; gt/mesh.ply the clothed surface,
# gt/body.ply the body underneath) at 4, 8 and 16 views, 64^3 and 128^3: the avatar against the
# clothed surface (surface_mean_m, fit and paper), the raw visual hull's own surface error
# (hull_surface_mean_m, the baseline) and the fitted body against the body under the clothes
# (body_surface_mean_m, body_mpjpe_m). Refused runs are kept with their reason (keep_failed).
#   .venv/bin/snakemake --cores 2 --configfile config/clothed.yaml --workflow-profile workflow/profiles/default
datasets:
  - {name: clothed_tshirt, spec: datasets_synthetic/clothed_tshirt.yaml}
  - {name: clothed_jacket, spec: datasets_synthetic/clothed_jacket.yaml}
  - {name: clothed_skirt, spec: datasets_synthetic/clothed_skirt.yaml}
  - {name: clothed_dress, spec: datasets_synthetic/clothed_dress.yaml}
  - {name: clothed_coat, spec: datasets_synthetic/clothed_coat.yaml}
views: [4, 8, 16]
resolutions: [64, 128]
figures: false
keep_failed: true
results: results/clothed
