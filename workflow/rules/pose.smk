# Stages 4 and 5: slices of the hull with their blobs and moments, blob tracking, and the
# 18-limb skeleton; the pose figures (the paper's figures 14 and 6).


rule slice_moments:
    input:
        hull=rules.visual_hull.output.hull,
    output:
        slices=run_file(rf.SLICES),
    params:
        guard=guard_prefix,
        run=run_dir(),  # a string with wildcards: Snakemake fills it in (no function call per job)
    log:
        f"{RESULTS}/logs/slice_moments/{{dataset}}_v{{views}}_r{{resolution}}.log",
    benchmark:
        f"{RESULTS}/benchmarks/slice_moments/{{dataset}}_v{{views}}_r{{resolution}}.tsv"
    threads: 1
    resources:
        mem_mb=lambda wc: 500 + int(wc.resolution) ** 3 * 24 // 2**20,
        runtime=10,
    shell:
        "{params.guard} slices {params.run} 2> {log}"


rule fit_skeleton:
    input:
        hull=rules.visual_hull.output.hull,
        slices=rules.slice_moments.output.slices,
        masks=rules.visual_hull.output.masks,  # the pose search fits the body model to them
        cameras=rules.visual_hull.output.cameras,
    output:
        skeleton=run_file(rf.SKELETON),
    params:
        guard=guard_prefix,
        run=run_dir(),  # a string with wildcards: Snakemake fills it in (no function call per job)
    log:
        f"{RESULTS}/logs/fit_skeleton/{{dataset}}_v{{views}}_r{{resolution}}.log",
    benchmark:
        f"{RESULTS}/benchmarks/fit_skeleton/{{dataset}}_v{{views}}_r{{resolution}}.tsv"
    threads: 1
    resources:
        mem_mb=lambda wc: 500 + int(wc.resolution) ** 3 * 24 // 2**20,
        runtime=10,
    shell:
        "{params.guard} skeleton {params.run} 2> {log}"


rule pose_figures:
    input:
        hull=rules.visual_hull.output.hull,
        skeleton=rules.fit_skeleton.output.skeleton,
    output:
        centroids=report(
            run_file(rf.FIGURES, "hull_centroids.png"),
            caption="../report/hull_centroids.rst",
            category="Pose",
            subcategory="{dataset}",
            labels={"figure": "hull and centroids", "views": "{views}", "resolution": "{resolution}"},
        ),
        ellipses=report(
            run_file(rf.FIGURES, "slice_ellipses.png"),
            caption="../report/slice_ellipses.rst",
            category="Pose",
            subcategory="{dataset}",
            labels={"figure": "slices and ellipses", "views": "{views}", "resolution": "{resolution}"},
        ),
    params:
        guard=guard_prefix,
        run=run_dir(),  # a string with wildcards: Snakemake fills it in (no function call per job)
        title="{dataset}, {views} views, {resolution}^3",
    log:
        f"{RESULTS}/logs/pose_figures/{{dataset}}_v{{views}}_r{{resolution}}.log",
    benchmark:
        f"{RESULTS}/benchmarks/pose_figures/{{dataset}}_v{{views}}_r{{resolution}}.tsv"
    threads: 1
    resources:
        mem_mb=1000,
        runtime=10,
    shell:
        "{params.guard} figures {params.run} --title '{params.title}' 2> {log}"
