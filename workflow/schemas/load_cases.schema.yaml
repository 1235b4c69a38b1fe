$schema: "https://json-schema.org/draft/2020-12/schema"
description: >
  Section `load_cases:` of config/config.yaml: the validation load cases of Remus et al. 2023
  (Sect. 2.9, Table 4; data/load_cases.csv) under the tracking controller (Sect. 2.6), each with and
  without the transversus abdominis. The model is the `active_model:` section's (its include_ta is set
  per variant); passive parts and solver options come from `passive:`.
type: object
additionalProperties: false
properties:
  cases:
    description: load-case names of data/load_cases.csv to run, or "all"
    oneOf:
      - {const: all}
      - {type: array, items: {type: string, pattern: "^[A-Z][A-Za-z0-9]*_[0-9]+$"}, minItems: 1, uniqueItems: true}
    default: all
  variants:
    type: array
    items: {enum: [TA, noTA]}
    minItems: 1
    uniqueItems: true
    default: [TA, noTA]
    description: with (TA, 2 x 129 fascicles) and without (noTA, 2 x 119) the transversus abdominis
  specific_tension_N_per_cm2:
    oneOf:
      - {type: "null"}
      - {type: number, exclusiveMinimum: 0, maximum: 200}
      - {const: auto}
    default: null
    description: >
      K of the runs [N/cm2]; null = the active_model section's value; auto = the K calibration's choice
      (results/calibration/k_selection.json)
  rhythm:
    type: string
    pattern: "^[A-Za-z0-9_]+$"
    default: R5
    description: >
      segmental rhythm of the vertebral target frames (Remus et al. 2023 Sect. 2.8): a name of
      data/rhythms.csv, or auto = the rhythm calibration's choice (results/calibration/rhythm_selection.json)
  step_tol_force_N:
    type: number
    exclusiveMinimum: 0
    maximum: 1
    default: 0.01
    description: >
      Newton tolerance of the implicit steps of a run [N, N m] (a choice: 1e-5 of the smallest muscle
      and load forces; the static solves keep passive.tol_force_N)
  procedure:
    type: object
    additionalProperties: false
    description: time course and stopping rule of a run (sim/studies/load_cases.py Procedure)
    default: {}
    properties:
      h_s: {type: number, exclusiveMinimum: 0, maximum: 0.01, default: 0.01, description: "step [s] (paper: h <= 0.01 s)"}
      h_min_s: {type: number, exclusiveMinimum: 0, maximum: 0.01, default: 0.000625, description: "smallest retry step [s] (four halvings)"}
      max_iterations: {type: integer, minimum: 1, maximum: 50, default: 8, description: "Newton iterations of one step"}
      gravity_ramp_s: {type: number, minimum: 0, default: 0.1, description: "linear gravity ramp [s]"}
      settle_deg: {type: number, minimum: 0, maximum: 10, default: 2.0, description: "settling thorax rotation [deg] (paper: 2 deg)"}
      settle_up_s: {type: number, minimum: 0, default: 0.5, description: "settling target 0 -> +settle_deg [s]"}
      settle_down_s: {type: number, minimum: 0, default: 0.5, description: "settling target back to 0 [s]"}
      settle_hold_s: {type: number, minimum: 0, default: 0.5, description: "hold upright after settling [s]"}
      posture_ramp_s: {type: number, minimum: 0, default: 1.0, description: "steady target motion to the posture [s]"}
      posture_hold_s: {type: number, minimum: 0, default: 0.5, description: "hold the posture before the load ramp [s]"}
      load_ramp_s: {type: number, minimum: 0, default: 1.0, description: "smoothstep load ramp [s]"}
      v_tol_m_s: {type: number, exclusiveMinimum: 0, default: 0.001, description: "static: every body-origin speed below [m/s]"}
      error_tol_deg: {type: number, exclusiveMinimum: 0, default: 0.01, description: "static: thorax error change over the window below [deg]"}
      window_s: {type: number, exclusiveMinimum: 0, default: 0.2, description: "equilibrium window [s]"}
      max_extra_s: {type: number, exclusiveMinimum: 0, default: 10.0, description: "failed if not static this long after the schedule [s]"}
  controller:
    type: object
    additionalProperties: false
    description: tracking controller (Remus et al. 2023 Sect. 2.6; sim/control/tracking.py)
    default: {}
    properties:
      chase_time_s: {type: number, exclusiveMinimum: 0, default: 0.01, description: "ArtiSynth MotionTargetTerm chase time [s]"}
      l2_weight: {type: number, minimum: 0, default: 0.667, description: "L2 regularisation weight (paper: 0.667)"}
      damping_weight: {type: number, minimum: 0, default: 0.00003, description: "excitation damping weight (paper: 0.3e-4)"}
      damping_h2: {type: boolean, default: false, description: "keep 1/h^2 in the normalised damping term (ArtiSynth drops it)"}
      thorax_weight: {type: number, exclusiveMinimum: 0, default: 1.0, description: "thorax target weight"}
      vertebra_weight: {type: number, exclusiveMinimum: 0, default: 0.0666666667, description: "vertebral target weight (paper: thorax 15 x higher)"}
      response_solve: {enum: [linear, converged], default: linear, description: "velocity response: linearised step (ArtiSynth) or converged step at the previous excitations"}
      response_factors: {enum: [reuse, fresh], default: reuse, description: "H from the step's Newton factors (ArtiSynth: the solve matrix) or a fresh tangent"}
