# lss-hybrid small test configuration: the whole pipeline end to end with reduced sizes, run by .ci/run:
#   snakemake --snakefile Snakefile --directory .test --configfile .test/config.yaml --cores 2 all
# Outputs land under .test/ (results/, resources/, logs/, benchmarks/, reports/), never in results/.
# A full configuration (every section), validated like config/config.yaml; reduced sizes are marked "test:".

reference_data:
  # Folder laid out like data/reference_manifest.csv (an offline mirror). null: use the
  # LSS_REFERENCE_MIRROR environment variable if set, otherwise download the pinned upstream files.
  mirror: null

passive:
  # Passive hybrid FE-MB L1-S1 model (Remus et al. 2021; docs/passive.md; schema workflow/schemas/passive.schema.yaml).
  moment_Nm: 2.5                        # test: a small moment (one increment converges quickly)
  follower_N: 500.0                     # follower load of the FL_ cases
  combined_modes: true                  # combined-mode ROM cases (unverified assignment)
  cases: [pure_flexion]                 # test: one ROM case
  output_steps: 1                       # test: one recorded moment increment
  load_steps: 1                         # Newton load steps per increment (auto cut-back)
  tol_force_N: 1.0e-3                   # residual max-norm (moments / 0.01 m)
  max_iterations: 25
  min_step: 0.03125                     # give up (converged = false) below this load increment
  refactor_ratio: 0.2                   # modified Newton: refactorise if the residual falls by less
  refactor_rule: projected              # ... | also keep factors at a projected rate within budget and cost
  refactor_cost: 6.0                    # a refactorisation ~ this many residual-only iterations
  factorisation: cholmod                # K_ff back end: cholmod | superlu
  kernels: compiled                     # element kernels: compiled (numba) | numpy (reference)
  contact_stiffness_Pa_per_m: 1.0e+11   # facet penalty per area
  facet_variant: v2_extruded            # v2_extruded | v1_legacy
  sdf_spacing_m: 0.5e-3                 # test: coarser contact grids (8x fewer points)
  sdf_margin_m: 5.0e-3                  # SDF grid = contact nodes' box + margin
  follower_path: lssbase                # test: the LSSBase.java particles (no optimisation run, ~15 min)
  follower_path_forces_N: [500.0, 1200.0]
  follower_path_bound_mm: 10.0
  follower_path_regularisation_deg2_per_mm2: 1.0e-4
  compression_force_N: 1000.0           # isolated L4/5 IDP check
  benchmark_steps: 2                    # test (schema minimum)
  workers: 2                            # ROM cases in parallel processes

registration:
  # Landmark repeatability, per-bone REF -> TGT transforms and surface projection (docs/registration.md).
  seed: 20231223
  n_perturbations: 1                  # test: one run per perturbation kind (repose, jitter, decimate)
  repose_rotation_deg: 2.0
  repose_translation_m: 0.002
  jitter_fraction_of_edge: 0.1        # vertex jitter sd / mean edge length
  decimation_cell_fraction_of_edge: 1.0
  repeatability_threshold_m: 0.004    # exclude landmarks above this RMS (either skeleton, L/R pairs)
  projection_flag_threshold_m: 0.010
  pelvis_points_on_sacrum: true       # MF pelvis points that lie on the sacrum use the sacrum transform
  landmark_dir: data/landmarks
  models: {L1: affine, L2: affine, L3: affine, L4: affine, L5: affine, sacrum: similarity, pelvis: affine,
           humerus_r: similarity, humerus_l: similarity}

muscle_model:
  # Completion, musculotendon parameters and outputs (docs/muscle_model.md; schema workflow/schemas/muscle_model.schema.yaml).
  include_ta: true                          # false: the w/oTA model (119 fascicles per side)
  specific_tension_N_per_cm2: 100           # K; the calibration stage chooses it (Remus et al. 2023, §2.7: 46, 73, 100)
  reference_specific_tension_N_per_cm2: 46  # behind the reference max_force values (PCSA = max_force / 46)
  optimal_sarcomere_length_um: 2.8          # Remus et al. 2023, §2.3
  body_mass_kg: null                        # target b of Eq. 1: not sourced (data/body_masses.csv) -> ratio 1
  reference_body_mass_kg:
    christophy_2012: null                   # b_ref: not sourced
    bayoglu_2017: null                      # b_ref (TA): not sourced
  ta_pcsa_per_side_cm2: null                # null: data/transversus_abdominis.csv (not sourced placeholder)
  ta_fibre_ratio: null                      # null: data/transversus_abdominis.csv
  figure_seed: 0

abdominal:
  # Abdominal-plate kinematics from motion capture (docs/abdominal.md; schema
  # workflow/schemas/abdominal.schema.yaml holds all keys and defaults).
  input: synthetic                    # "synthetic" (seeded SYNTHETIC cohort) or a folder with subjects.csv + C3D
  seed: 20230712
  n_subjects: 2                       # test
  noise_m: 0.001                      # synthetic skin-marker noise per coordinate (1 mm)
  sagittal_sense: thorax              # theta1/theta2 positive about +y (see docs); "literal" = Table 3 axes as read
  fit:                                # MATLAB patternsearch defaults
    mesh_tolerance: 1.0e-6
    step_tolerance: 1.0e-6
    function_tolerance: 1.0e-6
    max_iterations_per_variable: 10   # test: short pattern searches
    max_evaluations_per_variable: 200  # test
    complete_poll: false
  profiles:
    n_points: 11                      # test: objective profile points

spinebench:
  # SpineBench in vitro scorecard (SpineBench, farghea/SpineBench, CC BY-NC 4.0; docs/spinebench.md).
  categories: [fe_idp_invitro]          # test: one category
  tests: [fe_idp_invitro.brinckmann1991.L4L5_idp_vs_compression_secondary]   # test: one test (L4/5 compression ramp)
  max_increment_Nm: 2.5
  max_increment_N: 500.0                # test: coarse preload increments
  max_range_levels: 1                   # test: isolated segments only
  diagnosis_follower_N: []              # test: no full-model follower run
  workers: 1


active_model:
  # Muscle-driven active model (Remus et al. 2023 Sect. 2.1-2.5; docs/active.md; schema
  # workflow/schemas/active_model.schema.yaml). Passive parts and solver: the passive section.
  include_ta: true                      # false: w/oTA (2 x 119 fascicles)
  specific_tension_N_per_cm2: 100       # K of the run (the K calibration chooses it: 46, 73, 100)
  curves: artisynth                     # Millard2012 curves: artisynth (cubic Hermite) | opensim (quintic Bezier)
  force_velocity: true
  fibre_damping: 0.0                    # ArtiSynth default (OpenSim 0.1)
  resting_activation: 0.001             # resting tone 0.1 % (Remus et al. 2023 Sect. 2.9)
  body_mass_kg: null                    # null: de Leva 1996 reference male 73.0 kg (VHP male mass not sourced)
  ap_coefficients: table3               # Eq. 2 coefficients: table3 | fitted (abdominal stage)
  cavity_diameter_m: null               # d_AC (not sourced); null: AP centre to L3 body centre
  spring_placement: exact               # FrameSpring: exact | artisynth
  wrap_iterations: 10                   # knot-strand iterations per step (ArtiSynth default)
  forward:
    duration_s: 0.2                     # test: a short run
    h_s: 0.01
    gravity_ramp_s: 0.1
    excitation: 0.0
  moment_arm_poses_deg: [-5.0, 0.0, 5.0]     # test: three poses
calibration:
  # Model calibrations (Remus et al. 2023 Sect. 2.7-2.8; docs/calibration.md; schema
  # workflow/schemas/calibration.schema.yaml). Model: active_model; static solver: passive; controller,
  # step tolerance and procedure numerics: load_cases. Selections: results/calibration/*_selection.json.
  k_test:
    values_N_per_cm2: [100]             # test: one value
    tests:
      - {name: extension, thorax_deg: -10.0, force_N: 50.0}   # test: small forces (no saturation, fast steps)
      - {name: flexion, thorax_deg: 10.0, force_N: 60.0}
    tracking_limit_deg: 1.0
    abort_deg: 5.0
    saturation: 0.999
    rhythm: R5
    idp_tie_tolerance_MPa: 0.0
    posture_ramp_s: 0.1                 # test: short time course
    posture_hold_s: 0.05
    load_ramp_s: 0.1
    max_extra_s: 0.2
    iap_include_ta: [true]              # test: one variant
    iap_levels: 3                       # test
    workers: 1
  rhythm_test:
    rhythms: [R2, R5]                   # test: one gap, one sourced rhythm
    tilts_deg: [15.0]                   # test: one tilt
    specific_tension_N_per_cm2: auto
    rms_tie_tolerance_pct: 0.0
    workers: 1
load_cases:
  # Validation load cases (Remus et al. 2023 Sect. 2.9, Table 4; data/load_cases.csv) under the tracking
  # controller, with (TA) and without (noTA) the transversus abdominis; docs/load_cases.md; schema
  # workflow/schemas/load_cases.schema.yaml. Model: active_model; passive parts and solver: passive.
  cases: [N0_2]                         # test: one loaded case
  variants: [TA]
  specific_tension_N_per_cm2: null      # null: active_model.specific_tension_N_per_cm2
  rhythm: R5                            # segmental rhythm of the vertebral targets (Sect. 2.8)
  step_tol_force_N: 0.01                # Newton tolerance of the implicit steps [N]
  procedure: {h_s: 0.01, h_min_s: 0.000625, max_iterations: 8, gravity_ramp_s: 0.1, settle_deg: 2.0,   # test: short phases
              settle_up_s: 0.1, settle_down_s: 0.1, settle_hold_s: 0.0, posture_ramp_s: 0.0, posture_hold_s: 0.0,
              load_ramp_s: 0.2, v_tol_m_s: 0.001, error_tol_deg: 0.01, window_s: 0.1, max_extra_s: 0.3}
  controller: {chase_time_s: 0.01, l2_weight: 0.667, damping_weight: 0.00003, damping_h2: false,
               thorax_weight: 1.0, vertebra_weight: 0.0666666667, response_solve: linear, response_factors: reuse}
report:
  title: "lss-hybrid validation report (small test configuration)"
  output: reports/validation_report.pdf
