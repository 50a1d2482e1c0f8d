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
