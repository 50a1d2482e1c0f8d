# Stage 9: evaluation against gt/ (Open3D for the hull and the surfaces), the true joints and
# the held-out views; metrics.json per run (its keys: docs/conventions.md).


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
        # Everything the metrics read (the whole run folder).
        masks=rules.visual_hull.output.masks,
        hull_mesh=rules.visual_hull.output.mesh,
        slices=rules.slice_moments.output.slices,
        aligned=rules.align_reference.output.aligned,
        aligned_info=rules.align_reference.output.info,
        parts=rules.divide_parts.output.parts,
        paper=rules.displace.output.paper,
        refined=rules.displace.output.refined,
        paper_info=rules.displace.output.info,
        fit=rules.fit_body.output.fit,
        body=rules.fit_body.output.body,
        fit_info=rules.fit_body.output.info,
        choice=rules.fit_body.output.choice,
        color_info=rules.color.output.info,
    output:
        metrics=report(
            run_file(rf.METRICS),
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
