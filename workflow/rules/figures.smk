# Figure-1-style views of the imported target and reference skeletons (what was read).


rule skeleton_views:
    input:
        record=REFERENCE_RECORD,
        reference_bodies=DATA["reference_bodies"],
    output:
        png="results/inventory/skeleton_views.png",
    log:
        "logs/skeleton_views.log",
    benchmark:
        "benchmarks/skeleton_views.tsv"
    resources:
        mem_mb=300,
    conda:
        "../envs/lss-hybrid.yaml"
    script:
        "../scripts/skeleton_views.py"
