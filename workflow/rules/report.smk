# The PDF validation report: collects the outputs of every stage that exists and states, for
# every stage of the study, whether it was run, what it produced and what is still missing.

rule report:
    input:
        unpack(report_stage_inputs),
        invivo=DATA["invivo"],
        invivo_gaps=DATA["invivo_gaps"],
        # the report lists the unsourced entries of every project data table
        data_tables=sorted(str(p) for p in (PROJECT / "data").glob("*.csv")),
    output:
        pdf=config["report"]["output"],
    params:
        title=config["report"]["title"],
        stages=list(REPORT_STAGES),
        config=config,
    log:
        "logs/report.log",
    benchmark:
        "benchmarks/report.tsv"
    resources:
        mem_mb=400,
    conda:
        "../envs/lss-hybrid.yaml"
    script:
        "../scripts/report.py"
