# Inventory of the imported inputs: per-disc node/element counts and volumes, fibre strands per
# layer and region, ligament springs/strands per level, facet meshes, muscle fascicles per group
# and side. Package code: preprocessing/acquisition/inventory.py (readers documented in docs/importers.md).


rule inventory:
    input:
        record=REFERENCE_RECORD,
    output:
        json="results/inventory/inventory.json",
        md="results/inventory/inventory.md",
    log:
        "logs/inventory.log",
    conda:
        "../envs/lss-hybrid.yaml"
    script:
        "../scripts/inventory.py"
