# Stages 2 and 3: silhouettes by background subtraction, the cameras (given, or the rough
# turntable calibration), the visual hull (the octree by default, or the paper's plane sweep).


rule segment:
    input:
        dataset=dataset_input,
    output:
        masks=directory(segment_file(rf.MASKS)),
        info=segment_file(rf.SEGMENT_INFO),
    params:
        out=segment_file(),
        threshold=SEGMENT_THRESHOLD,
    log:
        f"{RESULTS}/logs/segment/{{dataset}}.log",
    benchmark:
        f"{RESULTS}/benchmarks/segment/{{dataset}}.tsv"
    threads: 1
    resources:
        mem_mb=1000,
        runtime=10,
    shell:
        "{PY} segment {input.dataset} {params.out} --threshold {params.threshold} 2> {log}"


rule calibrate:
    input:
        dataset=dataset_input,
        masks=rules.segment.output.masks,
    output:
        cameras=segment_file(rf.CAMERAS),
        info=segment_file(rf.CALIBRATION),
    params:
        out=segment_file(),
    log:
        f"{RESULTS}/logs/calibrate/{{dataset}}.log",
    benchmark:
        f"{RESULTS}/benchmarks/calibrate/{{dataset}}.tsv"
    threads: 1
    resources:
        mem_mb=1000,
        runtime=10,
    shell:
        "{PY} calibrate {input.dataset} {params.out} 2> {log}"


rule visual_hull:
    input:
        masks=rules.segment.output.masks,
        cameras=rules.calibrate.output.cameras,
    output:
        hull=run_file(rf.HULL),
        mesh=run_file(rf.HULL_MESH),
        masks=directory(run_file(rf.MASKS)),
        cameras=run_file(rf.CAMERAS),
        timings=run_file(rf.TIMINGS),
    params:
        guard=guard_prefix,
        silhouettes=segment_file(),
        out=run_dir(),
        flags=hull_flags,
    log:
        f"{RESULTS}/logs/visual_hull/{{dataset}}_v{{views}}_r{{resolution}}.log",
    benchmark:
        f"{RESULTS}/benchmarks/visual_hull/{{dataset}}_v{{views}}_r{{resolution}}.tsv"
    threads: 2
    resources:
        mem_mb=lambda wc: 500 + int(wc.resolution) ** 3 * 4 // 2**20,
        runtime=10,
    shell:
        "{params.guard} hull {params.silhouettes} {params.out} --resolution {wildcards.resolution} "
        "--views {wildcards.views} {params.flags} 2> {log}"
