# Inventory of the imported inputs: per-disc node/element counts and volumes, fibre strands per
# layer and region, ligament springs/strands per level, facet meshes, muscle fascicles per group
# and side. Package code: preprocessing/acquisition/inventory.py (readers documented in docs/importers.md);
# stage function: analysis/stages/inventory.py.


rule inventory:
    input:
        record=REFERENCE_RECORD,
        # read by the Christophy reader (side correction from the segment translations)
        reference_bodies=DATA["reference_bodies"],
    output:
        json="results/inventory/inventory.json",
        md="results/inventory/inventory.md",
    log:
        "logs/inventory.log",
    benchmark:
        "benchmarks/inventory.tsv"
    resources:
        mem_mb=300,
    conda:
        "../envs/lss-hybrid.yaml"
    script:
        "../scripts/inventory.py"
