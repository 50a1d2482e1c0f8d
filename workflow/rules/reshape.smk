# Stage 7: the subject's silhouettes divided into body parts, the paper's 2D mapping per part,
# unprojection and the mean over views: the avatar's shape; figures 10 and 16, the error map.


rule divide_parts:
    input:
        aligned=rules.align_reference.output.aligned,
        hull_mesh=rules.visual_hull.output.mesh,
        masks=rules.visual_hull.output.masks,
    output:
        parts=directory(f"{run_dir()}/parts"),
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
    output:
        paper=f"{run_dir()}/avatar_paper.ply",
        refined=f"{run_dir()}/avatar_refined.ply",
        info=f"{run_dir()}/avatar_paper.json",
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
    output:
        fit=f"{run_dir()}/avatar_fit.ply",
        info=f"{run_dir()}/fit.json",
        shape=f"{run_dir()}/avatar_shape.ply",
        choice=f"{run_dir()}/avatar_shape.json",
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
        avatar=f"{run_dir()}/avatar.ply",  # the coloured avatar (rule color)
        parts=rules.divide_parts.output.parts,
        reference=rules.render_reference.output.views,
    output:
        pair=report(f"{run_dir()}/figures/parts_pair.png", caption="../report/parts_pair.rst",
                    category="Avatar", subcategory="{dataset}", labels={"figure": "body parts", "views": "{views}", "resolution": "{resolution}"}),
        inputs=report(f"{run_dir()}/figures/input_views.png", caption="../report/input_views.rst",
                      category="Avatar", subcategory="{dataset}", labels={"figure": "input views", "views": "{views}", "resolution": "{resolution}"}),
        avatar=report(f"{run_dir()}/figures/avatar.png", caption="../report/avatar.rst",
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
