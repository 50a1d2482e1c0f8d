# With `fuse: true`, a run's stages after the silhouettes are one job: `avatar_steps batch`
# runs their commands one after another in one process, so that a sweep pays the imports, the
# model data and the GL context once a run rather than once a stage (config/sweep.yaml: 35 jobs
# instead of 455; docs/performance.md). Every stage's outputs are written as before, under
# the same names, and the report is the same; what is lost is the caching of single stages.

# The per-run rules in the pipeline's order, each with the command its rule runs (figures
# where the config makes them); a rule's command changed there must change here too, which
# tests/test_workflow.py checks by comparing the two ways' run folders.
FUSED = [
    ("visual_hull", "hull {silhouettes} {run} --resolution {resolution} --views {views} {hull_flags}"),
    ("slice_moments", "slices {run}"),
    ("fit_skeleton", "skeleton {run}"),
    ("pose_figures", "figures {run} --title {title}"),
    ("align_reference", "align {run} {reference_flags}"),
    ("render_reference", "render-reference {run}"),
    ("reference_figure", "reference-figure {dataset} {run} --title {reference_title}"),
    ("divide_parts", "divide {run}"),
    ("displace", "displace {run}"),
    ("fit_body", "fit {run} --method {method}"),
    ("color", "color {dataset} {run}"),
    ("avatar_figures", "avatar-figures {dataset} {run} --title {title}"),
    ("export", "export {run}"),
    ("animate", "animate {run}/" + rf.GLB + " {run}/" + rf.FIGURES + "/animated.png"),
    ("viewer", "{scripts}/viewer_html.py {run}/" + rf.GLB + " {run}/" + rf.FIGURES + "/viewer.html"),
    ("viewer", "{scripts}/turntable_png.py {run}/" + rf.GLB + " {run}/" + rf.FIGURES + "/turntable.png"),
    ("evaluate", "evaluate {dataset} {run} --resolution {resolution} {heldout}"),
]
FIGURE_RULES = {"pose_figures", "reference_figure", "avatar_figures", "animate", "viewer"}
FUSED_RULES = [name for name, _ in dict(FUSED).items() if FIGURES or name not in FIGURE_RULES]


def fused_outputs():
    """Every output of the fused rules by rule_key, with its flags (directory, report)."""
    from snakemake.io import flag

    outputs = {}
    for name in FUSED_RULES:
        proxy = getattr(rules, name)
        for (key, path), flagged in zip(proxy.output.items(), proxy.rule.output):
            path = str(path)
            for k, v in flagged.flags.items():
                path = flag(path, k, v)
            outputs[f"{name}_{key}"] = path
    return outputs


def fused_command(wildcards):
    """The `batch` command line of one run: each stage's command, and with keep_failed its
    outputs after `@@` (which a refusal stands in for, as `guard` does)."""
    import shlex

    run = run_dir(wildcards.dataset, wildcards.views, wildcards.resolution)
    values = dict(
        silhouettes=f"{RESULTS}/{wildcards.dataset}/silhouettes", run=run, dataset=dataset_dir(wildcards.dataset),
        resolution=wildcards.resolution, views=wildcards.views, hull_flags=hull_flags(wildcards),
        title=shlex.quote(f"{wildcards.dataset}, {wildcards.views} views, {wildcards.resolution}^3"),
        reference_title=shlex.quote(
            f"{wildcards.dataset}: subject and aligned reference, {wildcards.views} views, {wildcards.resolution}^3"
        ),
        reference_flags=REFERENCE_FLAGS, method=config.get("reshape", {}).get("method", "fit"),
        scripts=f"{workflow.basedir}/workflow/scripts",
        heldout=f"--heldout {RESULTS}/datasets/{wildcards.dataset}_heldout" if "spec" in DATASETS[wildcards.dataset] else "",
    )
    stages = []
    for name, command in FUSED:
        if name not in FUSED_RULES:
            continue
        guard = KEEP_FAILED and name != "evaluate"  # as the rules: evaluate records a failed run itself
        outputs = expand(list(getattr(rules, name).output), **wildcards) if guard else None
        stages.append(command.format(**values) + (" @@ " + " ".join(outputs) if guard else ""))
    return " :: ".join(stages)


rule fused_run:
    input:
        dataset=dataset_input,
        masks=rules.segment.output.masks,
        cameras=rules.calibrate.output.cameras,
        heldout=heldout_input,
    output:
        **fused_outputs(),
    params:
        run=run_dir(),
        stages=fused_command,
    log:
        f"{RESULTS}/logs/fused_run/{{dataset}}_v{{views}}_r{{resolution}}.log",
    benchmark:
        f"{RESULTS}/benchmarks/fused_run/{{dataset}}_v{{views}}_r{{resolution}}.tsv"
    threads: 1
    resources:
        mem_mb=lambda wc: 2500 + int(wc.resolution) ** 3 * 24 // 2**20,
        runtime=30,
    shell:
        "{PY} batch --run {params.run} -- {params.stages} 2> {log}"


# Where the fused job and a stage's own rule could both make a file, the fused job does.
for name in FUSED_RULES:
    workflow.ruleorder("fused_run", name)
