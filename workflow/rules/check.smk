# The input check (beyond the paper): is a dataset good enough to reconstruct? A verdict (good,
# doubtful, unusable) with its reasons, from the views' spread, the frame, the hull's reprojection
# (leave one out: a bad mask or a bad camera, named) and the pose stage. An unusable set is
# recorded, not fatal (--no-fail), so that sweeps still produce their rows.


rule check:
    input:
        dataset=dataset_input,
    output:
        check=report(
            f"{RESULTS}/{{dataset}}/check.json",
            caption="../report/check.rst",
            category="Input check",
            labels={"dataset": "{dataset}"},
        ),
    params:
        margin=lambda wc: DATASETS[wc.dataset].get("margin_px", HULL.get("margin_px", 0)),
        threshold=SEGMENT_THRESHOLD,
    log:
        f"{RESULTS}/logs/check/{{dataset}}.log",
    benchmark:
        f"{RESULTS}/benchmarks/check/{{dataset}}.tsv"
    threads: 1
    resources:
        mem_mb=1500,
        runtime=10,
    shell:
        "{PY} check {input.dataset} --out {output.check} --margin {params.margin} "
        "--threshold {params.threshold} --no-fail > {log} 2>&1"
