$schema: "https://json-schema.org/draft/2020-12/schema"
description: >
  Section `active_model:` of config/config.yaml: the muscle-driven active model (Remus et al. 2023,
  Sect. 2.1-2.5; docs/active.md). Passive parts and solver options come from the `passive:` section;
  the muscle table from the registration stage (its specific tension: `muscle_model:`).
type: object
additionalProperties: false
properties:
  include_ta:
    type: boolean
    default: true
    description: with the transversus abdominis (w/TA, 2 x 129 fascicles) or without (w/oTA, 2 x 119)
  specific_tension_N_per_cm2:
    type: number
    exclusiveMinimum: 0
    maximum: 200
    default: 100
    description: maximum specific muscle tension K of the run [N/cm2] (Remus et al. 2023 Sect. 2.7 tests 46, 73, 100)
  curves:
    enum: [artisynth, opensim]
    default: artisynth
    description: Millard2012 curve set (ArtiSynth cubic Hermite curves, or OpenSim quintic Bezier curves)
  force_velocity: {type: boolean, default: true, description: Millard force-velocity curve on}
  fibre_damping:
    type: number
    minimum: 0
    maximum: 1
    default: 0.0
    description: normalised fibre damping beta (ArtiSynth Millard2012AxialMuscle default 0; OpenSim 0.1)
  resting_activation:
    type: number
    minimum: 0
    maximum: 0.05
    default: 0.001
    description: resting muscle tone added to every activation [-] (Remus et al. 2023 Sect. 2.9, 0.1 %)
  body_mass_kg:
    type: ["number", "null"]
    minimum: 20
    maximum: 300
    default: null
    description: >
      body mass for the segment parameters [kg]; null = the de Leva 1996 reference male (73.0 kg), a
      substitute: the Visible Human male's mass is not sourced
  ap_coefficients:
    enum: [table3, fitted]
    default: table3
    description: >
      Eq. 2 coefficients of the abdominal-plate chain: Remus et al. 2023 Table 3, or the abdominal
      stage's fit (fitted to the configured cohort; the default cohort is synthetic)
  cavity_diameter_m:
    type: ["number", "null"]
    exclusiveMinimum: 0
    maximum: 0.5
    default: null
    description: >
      abdominal-cavity diameter d_AC at the reference [m] (not sourced); null = the model's
      antero-posterior distance from the abdominal-plate centre to the L3 vertebral-body centre
  spring_placement:
    enum: [exact, artisynth]
    default: exact
    description: FrameSpring force placement (exact = momentum-balanced; artisynth = FrameSpring.applyForces)
  wrap_iterations:
    type: integer
    minimum: 1
    maximum: 100
    default: 10
    description: knot-strand iterations per step (ArtiSynth MultiPointSpring maxWrapIterations)
  forward:
    type: object
    additionalProperties: false
    default: {}
    description: forward simulation with constant excitations (no controller)
    properties:
      duration_s: {type: number, exclusiveMinimum: 0, maximum: 10, default: 1.0}
      h_s: {type: number, exclusiveMinimum: 0, maximum: 0.01, default: 0.01}
      gravity_ramp_s: {type: number, minimum: 0, maximum: 5, default: 0.1}
      excitation:
        type: number
        minimum: 0
        maximum: 1
        default: 0.0
        description: constant excitation of every activation group [-] (0 = resting tone only)
  moment_arm_poses_deg:
    type: array
    minItems: 3
    items: {type: number, minimum: -30, maximum: 30}
    default: [-10.0, -5.0, 0.0, 5.0, 10.0]
    description: poses of the moment-arm table (rotation of the bodies above the level) [deg]
