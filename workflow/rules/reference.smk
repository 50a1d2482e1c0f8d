# Stage 6: the synthetic reference body aligned to the estimated pose, rendered from the
# subject's cameras; the paper's figure 15.


rule align_reference:
    input:
        skeleton=rules.fit_skeleton.output.skeleton,
    output:
        aligned=run_file(rf.ALIGNED),
        info=run_file(rf.ALIGNED_INFO),
    params:
        guard=guard_prefix,
        run=run_dir(),  # a string with wildcards: Snakemake fills it in (no function call per job)
        flags=REFERENCE_FLAGS,
    log:
        f"{RESULTS}/logs/align_reference/{{dataset}}_v{{views}}_r{{resolution}}.log",
    benchmark:
        f"{RESULTS}/benchmarks/align_reference/{{dataset}}_v{{views}}_r{{resolution}}.tsv"
    threads: 1
    resources:
        mem_mb=2500,
        runtime=10,
    shell:
        "{params.guard} align {params.run} {params.flags} 2> {log}"


rule render_reference:
    input:
        aligned=rules.align_reference.output.aligned,
        cameras=rules.visual_hull.output.cameras,
    output:
        views=directory(run_file(rf.REFERENCE)),
    params:
        guard=guard_prefix,
        run=run_dir(),  # a string with wildcards: Snakemake fills it in (no function call per job)
    log:
        f"{RESULTS}/logs/render_reference/{{dataset}}_v{{views}}_r{{resolution}}.log",
    benchmark:
        f"{RESULTS}/benchmarks/render_reference/{{dataset}}_v{{views}}_r{{resolution}}.tsv"
    threads: 1
    resources:
        mem_mb=1500,
        runtime=10,
    shell:
        "{params.guard} render-reference {params.run} 2> {log}"


rule reference_figure:
    input:
        dataset=dataset_input,
        views=rules.render_reference.output.views,
        cameras=rules.visual_hull.output.cameras,
    output:
        figure=report(
            run_file(rf.FIGURES, "subject_reference.png"),
            caption="../report/subject_reference.rst",
            category="Reference",
            subcategory="{dataset}",
            labels={"views": "{views}", "resolution": "{resolution}"},
        ),
    params:
        guard=guard_prefix,
        run=run_dir(),  # a string with wildcards: Snakemake fills it in (no function call per job)
        title="{dataset}: subject and aligned reference, {views} views, {resolution}^3",
    log:
        f"{RESULTS}/logs/reference_figure/{{dataset}}_v{{views}}_r{{resolution}}.log",
    benchmark:
        f"{RESULTS}/benchmarks/reference_figure/{{dataset}}_v{{views}}_r{{resolution}}.tsv"
    threads: 1
    resources:
        mem_mb=1000,
        runtime=10,
    shell:
        "{params.guard} reference-figure {input.dataset} {params.run} --title '{params.title}' 2> {log}"
