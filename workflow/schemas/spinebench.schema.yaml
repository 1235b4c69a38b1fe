$schema: "https://json-schema.org/draft/2020-12/schema"
description: >
  Section `spinebench:` of config/config.yaml: the SpineBench scorecard of the passive model
  (SpineBench, farghea/SpineBench, CC BY-NC 4.0; docs/spinebench.md). Model and solver options come
  from the `passive:` section unchanged.
type: object
additionalProperties: false
properties:
  categories:
    type: array
    minItems: 1
    uniqueItems: true
    items:
      enum: [fe_rom_lumbar_fsu, fe_rom_lumbar_multi, fe_idp_invitro, fe_facet, fe_compression_stiffness]
    default: [fe_rom_lumbar_fsu, fe_rom_lumbar_multi, fe_idp_invitro, fe_facet, fe_compression_stiffness]
    description: SpineBench categories read and scored (bench/tests/<category>/)
  tests:
    type: array
    uniqueItems: true
    items: {type: string}
    default: []
    description: test ids to score (empty = every test of the categories)
  max_increment_Nm:
    type: number
    exclusiveMinimum: 0
    maximum: 10
    default: 2.5
    description: >
      largest moment increment of a moment ramp [N m]; every moment a test asks for is a recorded
      increment, further increments are inserted so that no gap is larger
  max_increment_N:
    type: number
    exclusiveMinimum: 0
    maximum: 2000
    default: 300.0
    description: largest preload increment of a follower / compression ramp [N]
  max_range_levels:
    type: integer
    minimum: 1
    maximum: 5
    default: 5
    description: >
      largest multi-segment model simulated (levels); tests of longer specimens are not applicable
      (1 = isolated segments only)
  diagnosis_follower_N:
    type: array
    items: {type: number, exclusiveMinimum: 0, maximum: 3000}
    default: [500.0, 1200.0]
    description: >
      follower loads [N] applied alone to L1-S1 (the model's follower path) for the posture change and
      the facet forces per joint (follower_diagnosis.csv; a measurement, not a test); empty = none
  workers:
    type: integer
    minimum: 1
    maximum: 64
    default: 2
    description: simulations in parallel processes (also the rule's threads)
