# Stage 7: the subject's silhouettes divided into body parts, the paper's 2D mapping per part,
# unprojection and the mean over views; the fit method (beyond the paper), which also picks the
# avatar's shape by reshape.method; figures 10 and 16, the error map.


rule divide_parts:
    input:
        aligned=rules.align_reference.output.aligned,
        hull_mesh=rules.visual_hull.output.mesh,
        masks=rules.visual_hull.output.masks,
        cameras=rules.visual_hull.output.cameras,
    output:
        parts=directory(run_file(rf.PARTS)),
    params:
        guard=guard_prefix,
        run=run_dir(),  # a string with wildcards: Snakemake fills it in (no function call per job)
    log:
        f"{RESULTS}/logs/divide_parts/{{dataset}}_v{{views}}_r{{resolution}}.log",
    benchmark:
        f"{RESULTS}/benchmarks/divide_parts/{{dataset}}_v{{views}}_r{{resolution}}.tsv"
    threads: 1
    resources:
        mem_mb=1500,
        runtime=10,
    shell:
        "{params.guard} divide {params.run} 2> {log}"


rule displace:
    input:
        aligned=rules.align_reference.output.aligned,
        reference=rules.render_reference.output.views,
        parts=rules.divide_parts.output.parts,
        cameras=rules.visual_hull.output.cameras,
        masks=rules.visual_hull.output.masks,
    output:
        paper=run_file(rf.AVATAR_PAPER),
        refined=run_file(rf.AVATAR_REFINED),
        info=run_file(rf.PAPER_INFO),
    params:
        guard=guard_prefix,
        run=run_dir(),  # a string with wildcards: Snakemake fills it in (no function call per job)
    log:
        f"{RESULTS}/logs/displace/{{dataset}}_v{{views}}_r{{resolution}}.log",
    benchmark:
        f"{RESULTS}/benchmarks/displace/{{dataset}}_v{{views}}_r{{resolution}}.tsv"
    threads: 1
    resources:
        mem_mb=1500,
        runtime=10,
    shell:
        "{params.guard} displace {params.run} 2> {log}"


rule fit_body:
    input:
        aligned=rules.align_reference.output.aligned,
        info=rules.align_reference.output.info,
        hull=rules.visual_hull.output.hull,
        masks=rules.visual_hull.output.masks,
        paper=rules.displace.output.info,
        cameras=rules.visual_hull.output.cameras,
        paper_avatars=[rules.displace.output.paper, rules.displace.output.refined],
    output:
        fit=run_file(rf.AVATAR_FIT),
        body=run_file(rf.AVATAR_BODY),  # the fitted body before the free-form layer
        info=run_file(rf.FIT_INFO),
        shape=run_file(rf.AVATAR_SHAPE),
        choice=run_file(rf.SHAPE_INFO),
    params:
        guard=guard_prefix,
        run=run_dir(),  # a string with wildcards: Snakemake fills it in (no function call per job)
        method=config.get("reshape", {}).get("method", "fit"),
    log:
        f"{RESULTS}/logs/fit_body/{{dataset}}_v{{views}}_r{{resolution}}.log",
    benchmark:
        f"{RESULTS}/benchmarks/fit_body/{{dataset}}_v{{views}}_r{{resolution}}.tsv"
    threads: 1
    resources:
        mem_mb=2000,
        runtime=10,
    shell:
        "{params.guard} fit {params.run} --method {params.method} 2> {log}"


rule avatar_figures:
    input:
        dataset=dataset_input,
        avatar=run_file(rf.AVATAR),  # the coloured avatar (rule color)
        parts=rules.divide_parts.output.parts,
        reference=rules.render_reference.output.views,
        cameras=rules.visual_hull.output.cameras,
        masks=rules.visual_hull.output.masks,
    output:
        pair=report(run_file(rf.FIGURES, "parts_pair.png"), caption="../report/parts_pair.rst",
                    category="Avatar", subcategory="{dataset}", labels={"figure": "body parts", "views": "{views}", "resolution": "{resolution}"}),
        inputs=report(run_file(rf.FIGURES, "input_views.png"), caption="../report/input_views.rst",
                      category="Avatar", subcategory="{dataset}", labels={"figure": "input views", "views": "{views}", "resolution": "{resolution}"}),
        avatar=report(run_file(rf.FIGURES, "avatar.png"), caption="../report/avatar.rst",
                      category="Avatar", subcategory="{dataset}", labels={"figure": "avatar", "views": "{views}", "resolution": "{resolution}"}),
    params:
        guard=guard_prefix,
        run=run_dir(),  # a string with wildcards: Snakemake fills it in (no function call per job)
        title="{dataset}, {views} views, {resolution}^3",
    log:
        f"{RESULTS}/logs/avatar_figures/{{dataset}}_v{{views}}_r{{resolution}}.log",
    benchmark:
        f"{RESULTS}/benchmarks/avatar_figures/{{dataset}}_v{{views}}_r{{resolution}}.tsv"
    threads: 1
    resources:
        mem_mb=1500,
        runtime=10,
    shell:
        "{params.guard} avatar-figures {input.dataset} {params.run} --title '{params.title}' 2> {log}"
