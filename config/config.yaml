# lss-hybrid default configuration. Validated at workflow start against
# workflow/schemas/config.schema.yaml (sections) and workflow/schemas/<section>.schema.yaml.
# SI units unless a key names its unit (…_deg, …_mmHg, …_N_per_cm2).

reference_data:
  # Folder laid out like data/reference_manifest.csv (an offline mirror). null: use the
  # LSS_REFERENCE_MIRROR environment variable if set, otherwise download the pinned upstream files.
  mirror: null

passive:
  # Passive hybrid FE-MB L1-S1 model (Remus et al. 2021; docs/passive.md; schema workflow/schemas/passive.schema.yaml).
  moment_Nm: 7.5                        # ROM pure moments on L1
  follower_N: 500.0                     # follower load of the FL_ cases
  combined_modes: true                  # the combined modes of the upstream README (Dreischarf et al. 2014 loads; assignment unverified)
  output_steps: 3                       # recorded moment increments per case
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
  sdf_spacing_m: 0.25e-3
  sdf_margin_m: 5.0e-3                  # SDF grid = contact nodes' box + margin
  follower_path: optimised              # optimised (Patwardhan et al. 1999 method, rule passive_follower_path) | lssbase
  follower_path_forces_N: [500.0, 1200.0]   # follower loads alone whose segmental rotations are minimised
  follower_path_bound_mm: 10.0          # largest sagittal shift of a guide particle
  follower_path_regularisation_deg2_per_mm2: 1.0e-4
  compression_force_N: 1000.0           # isolated L4/5 IDP check
  benchmark_steps: 5
  workers: 2                            # ROM cases in parallel processes

registration:
  # Landmark repeatability, per-bone REF -> TGT transforms and surface projection (docs/registration.md).
  seed: 20231223
  n_perturbations: 4                  # runs per perturbation kind (repose, jitter, decimate)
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
  n_subjects: 4
  noise_m: 0.001                      # synthetic skin-marker noise per coordinate (1 mm)
  sagittal_sense: thorax              # theta1/theta2 positive about +y (see docs); "literal" = Table 3 axes as read
  fit:                                # MATLAB patternsearch defaults
    mesh_tolerance: 1.0e-6
    step_tolerance: 1.0e-6
    function_tolerance: 1.0e-6
    max_iterations_per_variable: 100
    max_evaluations_per_variable: 2000
    complete_poll: false

spinebench:
  # SpineBench in vitro scorecard of the passive model (SpineBench, farghea/SpineBench, CC BY-NC 4.0;
  # docs/spinebench.md; schema workflow/schemas/spinebench.schema.yaml). Model/solver: passive section.
  categories: [fe_rom_lumbar_fsu, fe_rom_lumbar_multi, fe_idp_invitro, fe_facet, fe_compression_stiffness]
  tests: []                             # empty: every test of the categories
  max_increment_Nm: 2.5                 # largest recorded moment increment of a ramp
  max_increment_N: 300.0                # largest recorded preload increment
  max_range_levels: 5                   # multi-segment models up to L1-S1
  diagnosis_follower_N: [500.0, 1200.0] # follower load alone on L1-S1: posture, facet force per joint
  workers: 2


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
  forward: {duration_s: 1.0, h_s: 0.01, gravity_ramp_s: 0.1, excitation: 0.0}
  moment_arm_poses_deg: [-10.0, -5.0, 0.0, 5.0, 10.0]
calibration:
  # Model calibrations (Remus et al. 2023 Sect. 2.7-2.8; docs/calibration.md; schema
  # workflow/schemas/calibration.schema.yaml). Model: active_model; static solver: passive; controller,
  # step tolerance and procedure numerics: load_cases. Selections: results/calibration/*_selection.json.
  k_test:
    values_N_per_cm2: [46, 73, 100]     # Remus et al. 2023 Sect. 2.7
    tests:                              # Remus et al. 2023 Sect. 2.7: force at T7, perpendicular to the thorax
      - {name: extension, thorax_deg: -10.0, force_N: 700.0}
      - {name: flexion, thorax_deg: 10.0, force_N: 870.0}
    tracking_limit_deg: 1.0             # delta_alpha_y limit (Eq. 4)
    abort_deg: 5.0                      # stop a test once its tracking error exceeds this on the ramp (null: never)
    saturation: 0.999                   # excitation counted as fully activated
    rhythm: R5                          # vertebral targets of the K tests (data/rhythms.csv)
    idp_tie_tolerance_MPa: 0.0
    posture_ramp_s: 1.0                 # durations: choices (the paper gives none)
    posture_hold_s: 0.5
    load_ramp_s: 2.0
    max_extra_s: 3.0
    iap_include_ta: [true, false]       # IAP-maximum activation for w/TA and w/oTA
    iap_levels: 21
    workers: 2
  rhythm_test:
    rhythms: [R1, R2, R3, R4, R5, R6, R7]   # data/rhythms.csv; gaps are listed and skipped
    tilts_deg: [-10.0, 15.0, 30.0]      # Remus et al. 2023 Sect. 2.8
    specific_tension_N_per_cm2: auto    # auto = calibrate_k's choice
    rms_tie_tolerance_pct: 0.0
    workers: 2
load_cases:
  # Validation load cases (Remus et al. 2023 Sect. 2.9, Table 4; data/load_cases.csv) under the tracking
  # controller, with (TA) and without (noTA) the transversus abdominis; docs/load_cases.md; schema
  # workflow/schemas/load_cases.schema.yaml. Model: active_model; passive parts and solver: passive.
  cases: all
  variants: [TA, noTA]
  specific_tension_N_per_cm2: auto      # auto: the K calibration's choice; a number overrides; null: active_model
  rhythm: auto                          # segmental rhythm of the vertebral targets (Sect. 2.8); auto: calibrate_rhythm
  step_tol_force_N: 0.01                # Newton tolerance of the implicit steps [N]
  procedure: {h_s: 0.01, h_min_s: 0.000625, max_iterations: 8, gravity_ramp_s: 0.1, settle_deg: 2.0,
              settle_up_s: 0.5, settle_down_s: 0.5, settle_hold_s: 0.5, posture_ramp_s: 1.0, posture_hold_s: 0.5,
              load_ramp_s: 1.0, v_tol_m_s: 0.001, error_tol_deg: 0.01, window_s: 0.2, max_extra_s: 10.0}
  controller: {chase_time_s: 0.01, l2_weight: 0.667, damping_weight: 0.00003, damping_h2: false,
               thorax_weight: 1.0, vertebra_weight: 0.0666666667, response_solve: linear, response_factors: reuse}
report:
  title: "lss-hybrid validation report"
  output: reports/validation_report.pdf
