# Stage 8: colour (per vertex and a texture map) from the input images, the skinned glTF and
# OBJ export, the animation check, and the held-out views of synthetic sets (rendered from the
# spec, never seen by the reconstruction).


rule color:
    input:
        dataset=dataset_input,
        shape=rules.fit_body.output.shape,
        masks=rules.visual_hull.output.masks,
        cameras=rules.visual_hull.output.cameras,
    output:
        avatar=run_file(rf.AVATAR),
        info=run_file(rf.COLOR_INFO),
        texture=run_file(rf.TEXTURE),
        atlas=run_file(rf.ATLAS),
    params:
        guard=guard_prefix,
        run=run_dir(),  # a string with wildcards: Snakemake fills it in (no function call per job)
    log:
        f"{RESULTS}/logs/color/{{dataset}}_v{{views}}_r{{resolution}}.log",
    benchmark:
        f"{RESULTS}/benchmarks/color/{{dataset}}_v{{views}}_r{{resolution}}.tsv"
    threads: 1
    resources:
        mem_mb=1500,
        runtime=10,
    shell:
        "{params.guard} color {input.dataset} {params.run} 2> {log}"


rule export:
    input:
        avatar=rules.color.output.avatar,
        texture=rules.color.output.texture,
        atlas=rules.color.output.atlas,
        aligned=rules.align_reference.output.info,
        choice=rules.fit_body.output.choice,
    output:
        glb=run_file(rf.GLB),
        obj=run_file(rf.OBJ),
        mtl=run_file(rf.MTL),
    params:
        guard=guard_prefix,
        run=run_dir(),  # a string with wildcards: Snakemake fills it in (no function call per job)
    log:
        f"{RESULTS}/logs/export/{{dataset}}_v{{views}}_r{{resolution}}.log",
    benchmark:
        f"{RESULTS}/benchmarks/export/{{dataset}}_v{{views}}_r{{resolution}}.tsv"
    threads: 1
    resources:
        mem_mb=2500,
        runtime=10,
    shell:
        "{params.guard} export {params.run} 2> {log}"


rule animate:
    input:
        glb=rules.export.output.glb,
    output:
        figure=report(run_file(rf.FIGURES, "animated.png"), caption="../report/animated.rst",
                      category="Avatar", subcategory="{dataset}", labels={"figure": "animated", "views": "{views}", "resolution": "{resolution}"}),
    params:
        guard=guard_prefix,
    log:
        f"{RESULTS}/logs/animate/{{dataset}}_v{{views}}_r{{resolution}}.log",
    benchmark:
        f"{RESULTS}/benchmarks/animate/{{dataset}}_v{{views}}_r{{resolution}}.tsv"
    threads: 1
    resources:
        mem_mb=1000,
        runtime=10,
    shell:
        "{params.guard} animate {input.glb} {output.figure} 2> {log}"


rule render_heldout:
    input:
        spec=lambda wc: DATASETS[wc.dataset]["spec"],
    params:
        member=member_flag,
    output:
        dataset=directory(f"{RESULTS}/datasets/{{dataset}}_heldout"),
    log:
        f"{RESULTS}/logs/render_heldout/{{dataset}}.log",
    benchmark:
        f"{RESULTS}/benchmarks/render_heldout/{{dataset}}.tsv"
    threads: 1
    resources:
        mem_mb=2000,
        runtime=10,
    shell:
        "{PY} render {input.spec} {output.dataset} --heldout {params.member} 2> {log}"
