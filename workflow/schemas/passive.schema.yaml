$schema: "https://json-schema.org/draft/2020-12/schema"
description: >
  Section `passive:` of config/config.yaml: the passive hybrid FE-multibody L1-S1 model of
  Remus et al. (2021) (docs/passive.md). SI units (N, N m, m, Pa). The only source of defaults:
  sim.solver.newton.SolverOptions / sim.model.spine.SpineOptions are built from the validated section.
type: object
additionalProperties: false
properties:
  moment_Nm:
    type: number
    exclusiveMinimum: 0
    maximum: 20
    default: 7.5
    description: pure-moment magnitude of the ROM cases on L1 (Remus et al. 2021, Sect. 2.4)
  follower_N:
    type: number
    minimum: 0
    maximum: 2000
    default: 500.0
    description: follower load of the "FL_" ROM cases (total, both sides)
  combined_modes:
    type: boolean
    default: true
    description: also run the four combined modes of Dreischarf et al. (2014, J Biomech 47:1757-1766)
  cases:
    type: array
    minItems: 1
    uniqueItems: true
    items:
      enum: [pure_flexion, pure_extension, pure_left_lateral_bending, pure_right_lateral_bending,
             pure_left_axial_rotation, pure_right_axial_rotation, FL_flexion, FL_extension,
             FL_left_lateral_bending, FL_right_lateral_bending, FL_left_axial_rotation,
             FL_right_axial_rotation, combined_flexion, combined_extension, combined_lateral_bending,
             combined_axial_rotation]
    default: [pure_flexion, pure_extension, pure_left_lateral_bending, pure_right_lateral_bending,
              pure_left_axial_rotation, pure_right_axial_rotation, FL_flexion, FL_extension,
              FL_left_lateral_bending, FL_right_lateral_bending, FL_left_axial_rotation,
              FL_right_axial_rotation, combined_flexion, combined_extension, combined_lateral_bending,
              combined_axial_rotation]
    description: >
      ROM cases to run (names as in rom.csv; default all 16). A short configuration can run one
      case, e.g. [FL_flexion]. Combined cases need combined_modes = true.
  output_steps:
    type: integer
    minimum: 1
    maximum: 50
    default: 5
    description: moment increments recorded per ROM case (points of the moment-rotation curves)
  load_steps:
    type: integer
    minimum: 1
    maximum: 100
    default: 2
    description: initial Newton load steps per recorded increment (automatic cut-back halves them)
  tol_force_N:
    type: number
    exclusiveMinimum: 0
    maximum: 1.0
    default: 1.0e-3
    description: Newton tolerance on the max-norm of the residual (forces N; moments N m / 0.01 m)
  max_iterations:
    type: integer
    minimum: 2
    maximum: 200
    default: 25
  min_step:
    type: number
    exclusiveMinimum: 0
    maximum: 1
    default: 0.00390625
    description: smallest load increment after cut-backs before a step is reported as not converged
  refactor_ratio:
    type: number
    minimum: 0
    maximum: 1
    default: 0.2
    description: modified Newton - refactorise when the residual drops by less than this factor
  refactor_rule:
    enum: [projected, ratio]
    default: projected
    description: >
      modified-Newton rule (sim.solver.newton._refactorise): "ratio" refactorises whenever the residual
      drops by less than refactor_ratio; "projected" also keeps the factors while the residual at least
      halves and the linear rate reaches the tolerance within the remaining iterations and within
      refactor_cost iterations
  refactor_cost:
    type: number
    minimum: 0
    default: 6.0
    description: cost of a tangent assembly + factorisation in residual-only Newton iterations (rule "projected")
  factorisation:
    enum: [cholmod, superlu]
    default: cholmod
    description: >
      sparse factorisation of the per-block free-free tangents K_ff: CHOLMOD supernodal Cholesky
      (cvxopt's bundled SuiteSparse; symbolic analysis once per block and workspace; falls back to
      SuperLU, with a warning, if cvxopt is missing or a block is not positive definite) or SciPy's
      SuperLU (the reference path)
  kernels:
    enum: [compiled, numpy]
    default: compiled
    description: >
      element kernels of the FE solids and strands: numba-compiled loops (sim.fe.kernels,
      sim.forces.strand_kernels; same results to round-off) or the numpy reference path
  contact_stiffness_Pa_per_m:
    type: number
    minimum: 1.0e+8
    maximum: 1.0e+14
    default: 1.0e+11
    description: facet penalty per contact area (1 MPa contact pressure -> 10 um penetration at 1e+11)
  facet_variant:
    enum: [v2_extruded, v1_legacy]
    default: v2_extruded
    description: >
      extruded OBJ facets of the model repository's v2.0 (LSSBase.java, commit 3ba97fa) or the
      V1.x wedge meshes (.node/.elem files of tag V1.1)
  sdf_spacing_m:
    type: number
    minimum: 0.05e-3
    maximum: 2.0e-3
    default: 0.25e-3
    description: grid spacing of the articular-process signed-distance fields
  sdf_margin_m:
    type: number
    minimum: 0.5e-3
    maximum: 20.0e-3
    default: 5.0e-3
    description: >
      the signed-distance grid covers the facet's contact nodes plus this margin (in the lower
      vertebra's frame); beyond it the field is continued linearly
  follower_path:
    enum: [optimised, lssbase]
    default: optimised
    description: >
      guide particles of the follower load: "optimised" = the sagittal positions of rule
      passive_follower_path (the in vitro method of Patwardhan et al. 1999, Spine 24:1003: the
      follower load alone produces minimal segmental rotation; sim/studies/follower_path.py) or
      "lssbase" = the particles of LSSBase.java (l. 1016-1027) unchanged
  follower_path_forces_N:
    type: array
    minItems: 1
    items: {type: number, exclusiveMinimum: 0, maximum: 3000}
    default: [500.0, 1200.0]
    description: follower loads alone whose squared intersegmental sagittal rotations are minimised
  follower_path_bound_mm:
    type: number
    exclusiveMinimum: 0
    maximum: 30
    default: 10.0
    description: largest sagittal shift of a guide particle from its LSSBase.java position
  follower_path_regularisation_deg2_per_mm2:
    type: number
    minimum: 0
    maximum: 1
    default: 1.0e-4
    description: Tikhonov weight on the squared shifts (chooses the smallest shifts among near-equal optima)
  compression_force_N:
    type: number
    exclusiveMinimum: 0
    maximum: 5000
    default: 1000.0
    description: axial force of the isolated-L4/5 IDP check
  benchmark_steps:
    type: integer
    minimum: 2
    maximum: 100
    default: 5
    description: implicit time steps timed by the benchmark
  workers:
    type: integer
    minimum: 1
    maximum: 16
    default: 2
    description: processes for the independent ROM cases (forked, sharing the frozen model)
default: {}
