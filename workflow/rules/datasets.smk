# Stage 1: images and cameras. Synthetic sets are rendered from their spec.


rule render_dataset:
    input:
        spec=lambda wc: DATASETS[wc.dataset]["spec"],
    params:
        member=member_flag,
    output:
        dataset=directory(f"{RESULTS}/datasets/{{dataset}}"),
    log:
        f"{RESULTS}/logs/render_dataset/{{dataset}}.log",
    benchmark:
        f"{RESULTS}/benchmarks/render_dataset/{{dataset}}.tsv"
    threads: 1
    resources:
        mem_mb=2000,
        runtime=10,
    shell:
        "{PY} render {input.spec} {output.dataset} {params.member} 2> {log}"
