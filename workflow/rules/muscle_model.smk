# Muscle model completion, issue 4 stages 5-8: completion (mirrored left side, sacral points,
# substitute thorax, abdomen, transversus abdominis), auxiliary bodies, musculotendon parameters,
# outputs (muscle table + schema, OpenSim model, QA figures). Package code:
# preprocessing/muscle_model/completion.py, transversus.py, thorax_substitute.py, auxiliary_bodies.py,
# musculotendon.py, muscle_table.py, osim_export.py; files and columns in docs/muscle_model.md.
# The aggregate rule `registration` (all issue-4 outputs) is defined here.

MM_DIR = "results/registration"
MM_CFG = config.get("muscle_model", {})


rule muscle_completion:
    input:
        record=REFERENCE_RECORD,
        registered_points=f"{MM_DIR}/registered_points.csv",
        transforms=f"{MM_DIR}/transforms.json",
        landmarks_reference=f"{MM_DIR}/landmarks_reference.csv",
        landmarks_target=f"{MM_DIR}/landmarks_target.csv",
        auxiliary="data/auxiliary_bodies.csv",
        transversus="data/transversus_abdominis.csv",
    output:
        muscles=f"{MM_DIR}/completed_muscles.csv",
        reference_lengths=f"{MM_DIR}/reference_musculotendon_lengths.csv",
        thorax_mesh=f"{MM_DIR}/thorax_substitute.obj",
        thorax_transform=f"{MM_DIR}/thorax_substitute.json",
        body_masses=f"{MM_DIR}/body_mass_properties.csv",
        report=f"{MM_DIR}/muscle_completion.json",
    params:
        cfg=MM_CFG,
    log:
        "logs/registration/muscle_completion.log",
    conda:
        "../envs/lss-hybrid.yaml"
    script:
        "../scripts/muscle_completion.py"


rule musculotendon_parameters:
    input:
        muscles=f"{MM_DIR}/completed_muscles.csv",
        reference_lengths=f"{MM_DIR}/reference_musculotendon_lengths.csv",
        sarcomere="data/muscle_sarcomere_lengths.csv",
        body_masses="data/body_masses.csv",
    output:
        table=f"{MM_DIR}/muscle_table.csv",
        schema=f"{MM_DIR}/muscle_table.schema.json",
        summary=f"{MM_DIR}/muscle_group_summary.csv",
    params:
        cfg=MM_CFG,
    log:
        "logs/registration/musculotendon_parameters.log",
    conda:
        "../envs/lss-hybrid.yaml"
    script:
        "../scripts/muscle_musculotendon.py"


rule osim_export:
    input:
        table=f"{MM_DIR}/muscle_table.csv",
        body_masses=f"{MM_DIR}/body_mass_properties.csv",
        auxiliary="data/auxiliary_bodies.csv",
    output:
        osim=f"{MM_DIR}/lss_muscles.osim",
    log:
        "logs/registration/osim_export.log",
    conda:
        "../envs/lss-hybrid.yaml"
    script:
        "../scripts/muscle_osim_export.py"


rule muscle_figures:
    input:
        table=f"{MM_DIR}/muscle_table.csv",
        record=REFERENCE_RECORD,
        thorax_mesh=f"{MM_DIR}/thorax_substitute.obj",
        auxiliary="data/auxiliary_bodies.csv",
    output:
        figure1=f"{MM_DIR}/figures/muscles_figure1_views.png",
        summary_plot=f"{MM_DIR}/figures/muscle_group_summary.png",
        wrap_contact=f"{MM_DIR}/wrap_contact.csv",
    params:
        seed=MM_CFG.get("figure_seed", 0),
    log:
        "logs/registration/muscle_figures.log",
    conda:
        "../envs/lss-hybrid.yaml"
    script:
        "../scripts/muscle_figures.py"


rule registration:
    input:
        f"{MM_DIR}/registration_residuals.csv",
        f"{MM_DIR}/landmark_repeatability.csv",
        f"{MM_DIR}/projection_distances.csv",
        f"{MM_DIR}/registered_points.csv",
        f"{MM_DIR}/transforms.json",
        rules.muscle_completion.output,
        rules.musculotendon_parameters.output,
        rules.osim_export.output,
        rules.muscle_figures.output,
