# Stage 9: evaluation against gt/ with Open3D (hull) and the true joints; metrics.json per run.


rule evaluate:
    input:
        unpack(figure_inputs),  # the run's figures, unless the config says figures: false
        dataset=dataset_input,
        hull=rules.visual_hull.output.hull,
        cameras=rules.visual_hull.output.cameras,
        timings=rules.visual_hull.output.timings,
        skeleton=rules.fit_skeleton.output.skeleton,
        reference=rules.render_reference.output.views,
        avatar=rules.color.output.avatar,
        glb=rules.export.output.glb,
        heldout=heldout_input,
    output:
        metrics=report(
            f"{run_dir()}/metrics.json",
            caption="../report/metrics.rst",
            category="Metrics",
            subcategory="{dataset}",
            labels={"views": "{views}", "resolution": "{resolution}"},
        ),
    params:
        run=run_dir(),  # a string with wildcards: Snakemake fills it in (no function call per job)
        heldout=lambda wc: f"--heldout {RESULTS}/datasets/{wc.dataset}_heldout" if "spec" in DATASETS[wc.dataset] else "",
    log:
        f"{RESULTS}/logs/evaluate/{{dataset}}_v{{views}}_r{{resolution}}.log",
    benchmark:
        f"{RESULTS}/benchmarks/evaluate/{{dataset}}_v{{views}}_r{{resolution}}.tsv"
    threads: 1
    resources:
        mem_mb=lambda wc: 1000 + int(wc.resolution) ** 3 * 16 // 2**20,
        runtime=10,
    shell:
        "{PY} evaluate {input.dataset} {params.run} --resolution {wildcards.resolution} "
        "{params.heldout} 2> {log}"
