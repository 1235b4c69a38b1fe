$schema: "https://json-schema.org/draft/2020-12/schema"
description: >
  Section `calibration:` of config/config.yaml: the two model calibrations of Remus et al. 2023 (Sect. 2.7
  maximum specific muscle tension K, Sect. 2.8 segmental rotation contributions of the vertebral target
  frames). The active model comes from the `active_model:` section, the static solver from `passive:`, the
  controller, the step tolerance and the procedure numerics from `load_cases:` (the validation runs'
  settings); selections in results/calibration/{k,rhythm}_selection.json (key "selected").
type: object
additionalProperties: false
$defs:
  k_setting:
    oneOf:
      - {const: auto}
      - {type: number, exclusiveMinimum: 0, maximum: 200}
properties:
  k_test:
    type: object
    additionalProperties: false
    default: {}
    description: K calibration (Remus et al. 2023 Sect. 2.7)
    properties:
      values_N_per_cm2:
        type: array
        minItems: 1
        uniqueItems: true
        items: {type: number, exclusiveMinimum: 0, maximum: 200}
        default: [46, 73, 100]
        description: tested K values [N/cm2] (Remus et al. 2023 Sect. 2.7)
      tests:
        type: array
        minItems: 1
        items:
          type: object
          additionalProperties: false
          required: [name, thorax_deg, force_N]
          properties:
            name: {type: string, minLength: 1}
            thorax_deg: {type: number, minimum: -30, maximum: 30}
            force_N: {type: number, exclusiveMinimum: 0, maximum: 3000}
        default:
          - {name: extension, thorax_deg: -10.0, force_N: 700.0}
          - {name: flexion, thorax_deg: 10.0, force_N: 870.0}
        description: >
          thorax target and force at T7 at the end of the ramp (Remus et al. 2023 Sect. 2.7: 700 N at -10 deg,
          870 N at +10 deg); the selection's IDP rule reads the test named flexion
      tracking_limit_deg:
        type: number
        exclusiveMinimum: 0
        maximum: 10
        default: 1.0
        description: largest tracking error delta_alpha_y = |alpha_y* - alpha_y| of a qualifying K (Eq. 4)
      abort_deg:
        type: [number, "null"]
        exclusiveMinimum: 0
        maximum: 45
        default: 5.0
        description: >
          a test whose tracking error exceeds this on the force ramp stops there (status stopped, reason
          tracking_lost): it has failed the limit and its held moment is known; null runs every test to the end
      saturation:
        type: number
        exclusiveMinimum: 0.5
        maximum: 1
        default: 0.999
        description: excitation at or above which an activation group counts as fully activated (bound 1)
      idp_tie_tolerance_MPa:
        type: number
        minimum: 0
        maximum: 1
        default: 0.0
        description: L4/5 flexion IDP differences within this of the smallest are a tie (the smaller K wins)
      rhythm:
        type: string
        minLength: 1
        default: R5
        description: rhythm of the vertebral targets in the K tests (a sourced rhythm of data/rhythms.csv)
      posture_ramp_s: {type: number, exclusiveMinimum: 0, maximum: 10, default: 1.0, description: "target 0 -> alpha_y* (steady)"}
      posture_hold_s: {type: number, minimum: 0, maximum: 10, default: 0.5, description: hold before the force ramp}
      load_ramp_s: {type: number, exclusiveMinimum: 0, maximum: 20, default: 2.0, description: smoothstep force ramp 0 -> F}
      max_extra_s: {type: number, exclusiveMinimum: 0, maximum: 20, default: 3.0, description: "failed if not static this long after the ramp"}
      iap_include_ta:
        type: array
        uniqueItems: true
        items: {type: boolean}
        default: [true, false]
        description: model variants of the IAP-maximum activation (w/TA, w/oTA; Remus et al. 2023 Sect. 2.7)
      iap_levels:
        type: integer
        minimum: 2
        maximum: 101
        default: 21
        description: excitations of the IAP sweep (evenly 0..1), the crossing of the cap bisected in between
      workers: {type: integer, minimum: 1, maximum: 16, default: 2, description: runs in parallel processes}
  rhythm_test:
    type: object
    additionalProperties: false
    default: {}
    description: >
      rhythm calibration (Remus et al. 2023 Sect. 2.8); each run is a load case without load (the load_cases
      procedure without its load ramp)
    properties:
      rhythms:
        type: array
        minItems: 1
        uniqueItems: true
        items: {type: string, minLength: 1}
        default: [R1, R2, R3, R4, R5, R6, R7]
        description: rhythms of data/rhythms.csv to test (gaps are listed and skipped)
      tilts_deg:
        type: array
        minItems: 1
        uniqueItems: true
        items: {type: number, minimum: -30, maximum: 45, not: {const: 0}}
        default: [-10.0, 15.0, 30.0]
        description: thorax tilts alpha_y* (Remus et al. 2023 Sect. 2.8)
      specific_tension_N_per_cm2:
        $ref: "#/$defs/k_setting"
        default: auto
        description: >
          K of the rhythm runs [N/cm2]; auto = the calibrate_k selection (results/calibration/k_selection.json),
          a number overrides it
      rms_tie_tolerance_pct:
        type: number
        minimum: 0
        maximum: 10
        default: 0.0
        description: RMS deviations within this of the smallest are a tie (the rhythm listed first wins)
      workers: {type: integer, minimum: 1, maximum: 16, default: 2, description: runs in parallel processes}
