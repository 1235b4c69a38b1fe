$schema: "https://json-schema.org/draft/2020-12/schema"
description: >
  Section `muscle_model:` of config/config.yaml: completion of the registered muscle set,
  transversus abdominis, musculotendon parameters (Remus et al. 2023, §2.3, Eq. 1) and outputs
  (docs/muscle_model.md). SI units unless the key names its unit.
type: object
additionalProperties: false
properties:
  include_ta:
    type: boolean
    default: true
    description: build transversus abdominis (10 fascicles per side); false gives the w/oTA model (119 per side)
  specific_tension_N_per_cm2:
    type: number
    minimum: 10
    maximum: 100
    default: 100
    description: model specific muscle tension K (F0_ref = PCSA x K); chosen later by the calibration stage (Remus et al. 2023, §2.7 tests 46, 73, 100)
  reference_specific_tension_N_per_cm2:
    type: number
    minimum: 10
    maximum: 100
    default: 46
    description: specific tension behind the reference max_force values (PCSA = max_force / this); Remus et al. 2023, §2.7 lists Christophy et al. 2012 with 46 N/cm2
  optimal_sarcomere_length_um:
    type: number
    minimum: 2.0
    maximum: 3.5
    default: 2.8
    description: sarcomere length taken as optimal (Remus et al. 2023, §2.3, 2.8 um)
  body_mass_kg:
    type: ["number", "null"]
    minimum: 30
    maximum: 200
    default: null
    description: target (Visible Human male) body mass b of Eq. 1; null = not sourced, mass ratio 1 (data/body_masses.csv)
  reference_body_mass_kg:
    type: object
    additionalProperties: false
    default: {}
    properties:
      christophy_2012:
        type: ["number", "null"]
        minimum: 30
        maximum: 200
        default: null
        description: b_ref of the Christophy 2012 data set; null = not sourced
      bayoglu_2017:
        type: ["number", "null"]
        minimum: 30
        maximum: 200
        default: null
        description: b_ref of the Bayoglu 2017 (TA) data set; null = not sourced
  ta_pcsa_per_side_cm2:
    type: ["number", "null"]
    exclusiveMinimum: 0
    maximum: 50
    default: null
    description: TA PCSA per side; null = data/transversus_abdominis.csv (not sourced placeholder)
  ta_fibre_ratio:
    type: ["number", "null"]
    exclusiveMinimum: 0
    maximum: 1
    default: null
    description: TA fascicle / musculotendon length ratio; null = data/transversus_abdominis.csv
  figure_seed:
    type: integer
    minimum: 0
    default: 0
    description: seed of the bone-vertex subsampling in the QA figures
