# Reference data: the one rule that obtains every pinned input file (mirror copy or upstream
# download), each verified against data/reference_manifest.csv.


rule reference_data:
    input:
        manifest=DATA["manifest"],
    output:
        record=REFERENCE_RECORD,
    params:
        mirror=config["reference_data"]["mirror"],
        # the record lists every verified file with its hash (checked by each stage that reads resources/);
        # a record of an older layout is rewritten (a changed parameter reruns the rule)
        record_layout="verified_files",
    log:
        "logs/reference_data.log",
    benchmark:
        "benchmarks/reference_data.tsv"
    resources:
        mem_mb=50,
    conda:
        "../envs/lss-hybrid.yaml"
    script:
        "../scripts/reference_data.py"
