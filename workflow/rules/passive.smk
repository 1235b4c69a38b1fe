# Passive hybrid FE-multibody L1-S1 spine (Remus et al. 2021): ROM, IDP/facet/symmetry checks, benchmark.
# Package code: sim/{fe,bodies,forces,model,solver,studies,benchmarks}; stage functions in
# analysis/stages/passive.py. Files, columns and units: docs/passive.md.

PASSIVE_DIR = "results/passive"
PASSIVE_CFG = config["passive"]          # validated, defaults filled (workflow/schemas/passive.schema.yaml)
PASSIVE_SDF = f"{PASSIVE_DIR}/sdf_grids"


rule passive_sdf_grids:
    """Signed-distance grids of the articular processes (one .npz per facet, keyed by mesh and grid),
    read by the model builds of the rules below (~2 min to build, < 1 s to load)."""
    input:
        record=REFERENCE_RECORD,
    output:
        grids=directory(PASSIVE_SDF),
    params:
        cfg=PASSIVE_CFG,
    log:
        "logs/passive/passive_sdf_grids.log",
    conda:
        "../envs/lss-hybrid.yaml"
    script:
        "../scripts/passive_sdf.py"


rule passive_rom:
    input:
        record=REFERENCE_RECORD,
        grids=PASSIVE_SDF,
    output:
        rom=f"{PASSIVE_DIR}/rom.csv",
        curves=f"{PASSIVE_DIR}/rom_moment_rotation.png",
        levels=f"{PASSIVE_DIR}/rom_levels.png",
        summary=f"{PASSIVE_DIR}/rom_summary.json",
        vtu=directory(f"{PASSIVE_DIR}/vtu_flexion_FL"),
    params:
        cfg=PASSIVE_CFG,
        reference_table="data/passive_rom_reference.csv",
        comparison=f"{PASSIVE_DIR}/rom_comparison.csv",
    threads: int(PASSIVE_CFG["workers"])
    log:
        "logs/passive/passive_rom.log",
    benchmark:
        "benchmarks/passive_rom.tsv"
    conda:
        "../envs/lss-hybrid.yaml"
    script:
        "../scripts/passive_rom.py"


rule passive_idp_checks:
    input:
        record=REFERENCE_RECORD,
        grids=PASSIVE_SDF,
    output:
        checks=f"{PASSIVE_DIR}/idp_checks.json",
        verification=f"{PASSIVE_DIR}/verification.csv",
    params:
        cfg=PASSIVE_CFG,
    log:
        "logs/passive/passive_idp_checks.log",
    benchmark:
        "benchmarks/passive_idp_checks.tsv"
    conda:
        "../envs/lss-hybrid.yaml"
    script:
        "../scripts/passive_checks.py"


rule passive_benchmark:
    input:
        record=REFERENCE_RECORD,
        grids=PASSIVE_SDF,
    output:
        benchmark=f"{PASSIVE_DIR}/benchmark.json",
    params:
        cfg=PASSIVE_CFG,
    # all cores: the timings are only meaningful when nothing else runs beside it
    threads: workflow.cores
    log:
        "logs/passive/passive_benchmark.log",
    conda:
        "../envs/lss-hybrid.yaml"
    script:
        "../scripts/passive_benchmark.py"


rule passive_validation:
    input:
        rules.passive_rom.output.rom,
        rules.passive_rom.output.curves,
        rules.passive_rom.output.levels,
        rules.passive_rom.output.summary,
        rules.passive_idp_checks.output.checks,
        rules.passive_idp_checks.output.verification,
        rules.passive_benchmark.output.benchmark,
