# Paths and targets. Outputs: {results}/{dataset}/v{views}_r{resolution}/ (docs/conventions.md);
# the run folder's file names come from avatar_steps.runfolder, as the commands' do.
import os
import re
import sys

from avatar_steps import runfolder as rf

RESULTS = config.get("results", "results")
# The interpreter running Snakemake (the project's .venv) runs every stage.
PY = f"{sys.executable} -m avatar_steps"
DATASETS = {d["name"]: d for d in config["datasets"]}


wildcard_constraints:
    # Only the config's datasets: "wolf_heldout" (held-out views) is not a dataset of its own.
    dataset="|".join(re.escape(name) for name in DATASETS),
    views=r"\d+",
    resolution=r"\d+",


def dataset_dir(name):
    """A rendered synthetic set lives under results/datasets; a given one where it is."""
    d = DATASETS[name]
    return d["path"] if "path" in d else f"{RESULTS}/datasets/{name}"


def member_flag(wildcards):
    m = DATASETS[wildcards.dataset].get("member")
    return f"--member {m}" if m is not None else ""


def dataset_input(wildcards):
    return dataset_dir(wildcards.dataset)


def heldout_input(wildcards):
    """Synthetic sets get held-out views rendered from their spec; given datasets have none."""
    d = DATASETS[wildcards.dataset]
    return [f"{RESULTS}/datasets/{wildcards.dataset}_heldout"] if "spec" in d else []


def run_dir(dataset="{dataset}", views="{views}", resolution="{resolution}"):
    return f"{RESULTS}/{dataset}/v{views}_r{resolution}"


def run_file(*names):
    """A file of the run folder (with wildcards), by its name in avatar_steps.runfolder."""
    return "/".join([run_dir(), *names])


def segment_file(*names):
    """The dataset's segment folder (masks, cameras), or a file in it."""
    return "/".join([f"{RESULTS}/{{dataset}}/silhouettes", *names])


def runs():
    """(dataset, views, resolution) of every run: each dataset's own lists, or the global ones."""
    return [
        (d, v, r)
        for d, spec in DATASETS.items()
        for v in spec.get("views", config["views"])
        for r in spec.get("resolutions", config["resolutions"])
    ]


def all_targets():
    return (
        [f"{run_dir(d, v, r)}/{rf.METRICS}" for d, v, r in runs()]
        + [f"{RESULTS}/{d}/check.json" for d in DATASETS]  # the input check of every dataset
        + [f"{RESULTS}/paper_table.md", f"{RESULTS}/summary.csv"]
    )


# Per-run figures (pose, reference, avatar, animation: a quarter of a sweep's jobs); a large
# sweep that only wants the table turns them off.
FIGURES = bool(config.get("figures", True))


def figure_inputs(wildcards):
    if not FIGURES:
        return {}
    pats = {"figures": rules.pose_figures.output.centroids, "reference_figure": rules.reference_figure.output.figure,
            "avatar_figures": rules.avatar_figures.output.avatar, "animated": rules.animate.output.figure,
            "viewer": rules.viewer.output.html, "turntable": rules.viewer.output.turntable}
    return {k: expand(p, dataset=wildcards.dataset, views=wildcards.views, resolution=wildcards.resolution)
            for k, p in pats.items()}


def hull_flags(wildcards):
    margin = DATASETS[wildcards.dataset].get("margin_px", HULL.get("margin_px", 0))
    return HULL_FLAGS + (f" --margin {margin}" if margin else "")


HULL = config.get("hull", {})
HULL_FLAGS = f"--backend {HULL.get('backend', 'octree')}" + (" --conservative" if HULL.get("conservative") else "")
SEGMENT_THRESHOLD = config.get("segment", {}).get("threshold", 12.0)

REFERENCE = config.get("reference", {})
REFERENCE_FLAGS = " ".join(
    ([f"--shape {','.join(str(float(x)) for x in REFERENCE['shape'])}"] if REFERENCE.get("shape") else [])
    + ([f"--faces {int(REFERENCE['faces'])}"] if REFERENCE.get("faces") else [])
)

# A sweep keeps going past a run the pipeline refuses (a hull too coarse to read a skeleton
# from, two views that cannot carve a body): with keep_failed, each stage of a run is wrapped by
# `avatar_steps guard`, which records the first refusal in the run's FAILED.json and stands in
# for the later stages' outputs, so that metrics.json and the aggregate still come out.
KEEP_FAILED = bool(config.get("keep_failed", False))


def guard_prefix(wildcards, output):
    if not KEEP_FAILED:
        return PY
    run = run_dir(wildcards.dataset, wildcards.views, wildcards.resolution)
    return f"{PY} guard --run {run} --outputs {' '.join(str(o) for o in output)} --"
