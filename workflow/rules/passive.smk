# Passive hybrid FE-multibody L1-S1 spine (Remus et al. 2021): ROM, IDP/facet/symmetry checks, benchmark.
# Package code: sim/{fe,bodies,forces,model,solver,studies,benchmarks}; stage functions in
# analysis/stages/passive.py. Files, columns and units: docs/passive.md.

from sim.studies.follower_path import FOLLOWER_CONFIG_KEYS

PASSIVE_DIR = "results/passive"
PASSIVE_CFG = config["passive"]          # validated, defaults filled (workflow/schemas/passive.schema.yaml)
PASSIVE_SDF = f"{PASSIVE_DIR}/sdf_grids"
# Optional user table in the rom.csv layout: when it exists it is an input of passive_rom, and the
# comparison rom_comparison.csv becomes one of its outputs.
PASSIVE_REFERENCE = project_path("data/passive_rom_reference.csv")
PASSIVE_HAS_REFERENCE = Path(PASSIVE_REFERENCE).is_file()
# Follower guide particles: the optimised table of rule passive_follower_path (passive.follower_path =
# optimised, the in vitro method) is an input of every rule that applies a follower load; "lssbase" keeps
# the LSSBase.java particles and needs no table.
PASSIVE_FOLLOWER_PATH = f"{PASSIVE_DIR}/follower_path.csv"
PASSIVE_FOLLOWER_INPUT = [PASSIVE_FOLLOWER_PATH] if PASSIVE_CFG["follower_path"] == "optimised" else []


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
    benchmark:
        "benchmarks/passive_sdf_grids.tsv"
    resources:
        mem_mb=1500,
    conda:
        "../envs/lss-hybrid.yaml"
    script:
        "../scripts/passive_sdf.py"


rule passive_follower_path:
    """Sagittal positions of the follower guide particles for which the follower load alone barely
    rotates the segments (Patwardhan et al. 1999; sim/studies/follower_path.py; a few minutes)."""
    input:
        record=REFERENCE_RECORD,
        grids=PASSIVE_SDF,
    output:
        path=PASSIVE_FOLLOWER_PATH,
        rotations=f"{PASSIVE_DIR}/follower_path_rotations.csv",
        record=f"{PASSIVE_DIR}/follower_path.json",
    params:
        cfg={k: PASSIVE_CFG[k] for k in FOLLOWER_CONFIG_KEYS},   # the keys the optimisation depends on
    log:
        "logs/passive/passive_follower_path.log",
    benchmark:
        "benchmarks/passive_follower_path.tsv"
    resources:
        mem_mb=2000,
    conda:
        "../envs/lss-hybrid.yaml"
    script:
        "../scripts/passive_follower_path.py"


rule passive_rom:
    input:
        record=REFERENCE_RECORD,
        grids=PASSIVE_SDF,
        follower_path=PASSIVE_FOLLOWER_INPUT,
        reference_table=[PASSIVE_REFERENCE] if PASSIVE_HAS_REFERENCE else [],
    output:
        rom=f"{PASSIVE_DIR}/rom.csv",
        curves=report(f"{PASSIVE_DIR}/rom_moment_rotation.png", caption="../report/rom_moment_rotation.rst",
                      category=REPORT_CATEGORY["passive"], subcategory="Range of motion"),
        levels=report(f"{PASSIVE_DIR}/rom_levels.png", caption="../report/rom_levels.rst",
                      category=REPORT_CATEGORY["passive"], subcategory="Range of motion"),
        summary=f"{PASSIVE_DIR}/rom_summary.json",
        vtu=directory(f"{PASSIVE_DIR}/vtu_flexion_FL"),
        comparison=[f"{PASSIVE_DIR}/rom_comparison.csv"] if PASSIVE_HAS_REFERENCE else [],
    params:
        cfg=PASSIVE_CFG,
    threads: int(PASSIVE_CFG["workers"])
    log:
        "logs/passive/passive_rom.log",
    benchmark:
        "benchmarks/passive_rom.tsv"
    resources:
        # measured: 1.7 GB PSS for the stage process and two case workers
        mem_mb=1000 + 900 * int(PASSIVE_CFG["workers"]),
    conda:
        "../envs/lss-hybrid.yaml"
    script:
        "../scripts/passive_rom.py"


rule passive_idp_checks:
    input:
        record=REFERENCE_RECORD,
        grids=PASSIVE_SDF,
        follower_path=PASSIVE_FOLLOWER_INPUT,
    output:
        checks=f"{PASSIVE_DIR}/idp_checks.json",
        verification=f"{PASSIVE_DIR}/verification.csv",
    params:
        cfg=PASSIVE_CFG,
    log:
        "logs/passive/passive_idp_checks.log",
    benchmark:
        "benchmarks/passive_idp_checks.tsv"
    resources:
        mem_mb=2500,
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
    benchmark:
        "benchmarks/passive_benchmark.tsv"
    resources:
        mem_mb=3000,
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
