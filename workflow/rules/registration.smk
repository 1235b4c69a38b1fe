# Registration of the reference (Christophy) muscle points onto the target (VHP) skeleton,
# issue 4 stages 1-4: landmarks, landmark repeatability, per-bone affine/similarity transforms,
# surface projection. Package code: preprocessing/registration/landmarks.py, registration.py,
# registration_stages.py; files, columns and measured residuals in docs/registration.md.
# The aggregate rule `registration` is defined in muscle_model.smk (it consumes
# results/registration/registered_points.csv and transforms.json, whose layout is stable).

REG_DIR = "results/registration"
REG_BONES = ["L1", "L2", "L3", "L4", "L5", "sacrum", "pelvis", "humerus_r", "humerus_l"]


rule landmarks:
    input:
        record=REFERENCE_RECORD,
    output:
        reference=f"{REG_DIR}/landmarks_reference.csv",
        target=f"{REG_DIR}/landmarks_target.csv",
    params:
        cfg=config["registration"],
    log:
        "logs/registration/landmarks.log",
    conda:
        "../envs/lss-hybrid.yaml"
    script:
        "../scripts/registration_landmarks.py"


rule landmark_repeatability:
    input:
        record=REFERENCE_RECORD,
        reference=f"{REG_DIR}/landmarks_reference.csv",
        target=f"{REG_DIR}/landmarks_target.csv",
    output:
        table=f"{REG_DIR}/landmark_repeatability.csv",
    params:
        cfg=config["registration"],
    log:
        "logs/registration/landmark_repeatability.log",
    conda:
        "../envs/lss-hybrid.yaml"
    script:
        "../scripts/registration_repeatability.py"


rule affine_registration:
    input:
        record=REFERENCE_RECORD,
        reference=f"{REG_DIR}/landmarks_reference.csv",
        target=f"{REG_DIR}/landmarks_target.csv",
        repeatability=f"{REG_DIR}/landmark_repeatability.csv",
    output:
        transforms=f"{REG_DIR}/transforms.json",
        residuals=f"{REG_DIR}/registration_residuals.csv",
        landmark_residuals=f"{REG_DIR}/landmark_residuals.csv",
        affine_points=f"{REG_DIR}/affine_points.csv",
        plots=expand(f"{REG_DIR}/plots/{{bone}}.png", bone=REG_BONES),
    params:
        cfg=config["registration"],
    log:
        "logs/registration/affine_registration.log",
    conda:
        "../envs/lss-hybrid.yaml"
    script:
        "../scripts/registration_affine.py"


rule surface_projection:
    input:
        record=REFERENCE_RECORD,
        affine_points=f"{REG_DIR}/affine_points.csv",
    output:
        registered_points=f"{REG_DIR}/registered_points.csv",
        projection_distances=f"{REG_DIR}/projection_distances.csv",
    params:
        cfg=config["registration"],
    log:
        "logs/registration/surface_projection.log",
    conda:
        "../envs/lss-hybrid.yaml"
    script:
        "../scripts/registration_projection.py"
