# Stage 9: every run's metrics in one table, the paper's Table 1 beside the numbers obtained,
# and plots against resolution and view count (Snakemake's HTML report collects them).


rule aggregate:
    input:
        metrics=[f"{run_dir(d, v, r)}/{rf.METRICS}" for d, v, r in runs()],
    output:
        csv=report(f"{RESULTS}/summary.csv", caption="../report/summary.rst", category="Summary"),
        md=f"{RESULTS}/summary.md",
        paper=report(f"{RESULTS}/paper_table.md", caption="../report/paper_table.rst", category="Summary"),
        by_resolution=report(f"{RESULTS}/plots/against_resolution.png", caption="../report/plots.rst", category="Summary"),
        by_views=report(f"{RESULTS}/plots/against_views.png", caption="../report/plots.rst", category="Summary"),
    log:
        f"{RESULTS}/logs/aggregate/aggregate.log",
    benchmark:
        f"{RESULTS}/benchmarks/aggregate/aggregate.tsv"
    threads: 1
    resources:
        mem_mb=1000,
        runtime=10,
    shell:
        "{PY} aggregate {RESULTS} {input.metrics} 2> {log}"


# Every run's avatar in 3D in the report: one self-contained page (three.js and the glb inside),
# and the textured avatar turning (an animated PNG, which the report shows inline).
rule viewer:
    input:
        glb=rules.export.output.glb,
    output:
        html=report(run_file(rf.FIGURES, "viewer.html"), caption="../report/viewer.rst",
                    category="Avatar", subcategory="{dataset}", labels={"figure": "3D viewer", "views": "{views}", "resolution": "{resolution}"}),
        turntable=report(run_file(rf.FIGURES, "turntable.png"), caption="../report/turntable.rst",
                         category="Avatar", subcategory="{dataset}", labels={"figure": "turntable", "views": "{views}", "resolution": "{resolution}"}),
    log:
        f"{RESULTS}/logs/viewer/{{dataset}}_v{{views}}_r{{resolution}}.log",
    threads: 1
    resources:
        mem_mb=500,
        runtime=5,
    params:
        failed=run_file(rf.FAILED),
    shell:
        # A run a stage refused (keep_failed) has stand-ins for its avatar: empty ones here too.
        "if [ -f {params.failed} ]; then : > {output.html}; : > {output.turntable}; else "
        "{sys.executable} {workflow.basedir}/workflow/scripts/viewer_html.py {input.glb} {output.html} 2> {log} && "
        "{sys.executable} {workflow.basedir}/workflow/scripts/turntable_png.py {input.glb} {output.turntable} 2>> {log}; fi"
