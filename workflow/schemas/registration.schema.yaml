$schema: "https://json-schema.org/draft/2020-12/schema"
description: >
  Section `registration:` of config/config.yaml: landmark repeatability, per-bone REF -> TGT
  registration and surface projection of the muscle attachment points (docs/registration.md).
  SI units (m); angles named _deg.
type: object
additionalProperties: false
properties:
  seed:
    type: integer
    minimum: 0
    default: 20231223
    description: seed of every random perturbation (per bone a generator seeded from seed, skeleton and bone)
  n_perturbations:
    type: integer
    minimum: 1
    maximum: 100
    default: 4
    description: runs per perturbation kind (repose, jitter, decimate); subdivision runs once
  repose_rotation_deg:
    type: number
    minimum: 0
    maximum: 15
    default: 2.0
    description: rotation angle of the unannounced rigid re-posing (random axis, about the bone centroid)
  repose_translation_m:
    type: number
    minimum: 0
    maximum: 0.02
    default: 0.002
    description: translation magnitude of the rigid re-posing (random direction)
  jitter_fraction_of_edge:
    type: number
    minimum: 0
    maximum: 1
    default: 0.1
    description: standard deviation of the Gaussian vertex jitter per axis, as a fraction of the mean edge length of the mesh
  decimation_cell_fraction_of_edge:
    type: number
    exclusiveMinimum: 0
    maximum: 5
    default: 1.0
    description: vertex-clustering grid cell as a fraction of the mean edge length (random grid offset per run)
  repeatability_threshold_m:
    type: number
    exclusiveMinimum: 0
    maximum: 0.05
    default: 0.004
    description: landmarks whose RMS distance from the mean over the perturbed runs exceeds this (on either skeleton) are excluded from registration, in L/R pairs
  projection_flag_threshold_m:
    type: number
    exclusiveMinimum: 0
    maximum: 0.1
    default: 0.010
    description: attachment points moved farther than this by the surface projection are flagged
  pelvis_points_on_sacrum:
    type: boolean
    default: true
    description: points labelled pelvis that are closer to the REF sacrum than to the REF pelvis use the sacrum transform (MF_m3t.1-3, MF_m4t.2-3, MF_m5.laminar of ChristophyMuscle.txt)
  landmark_dir:
    type: string
    default: data/landmarks
    description: folder of optional user landmark files <skeleton>_<bone>.csv (name,x_m,y_m,z_m; TGT axes) overriding or adding landmarks
  models:
    type: object
    additionalProperties: false
    description: transform model per bone (affine = 12 parameters, similarity = 7)
    properties:
      L1: {enum: [affine, similarity], default: affine}
      L2: {enum: [affine, similarity], default: affine}
      L3: {enum: [affine, similarity], default: affine}
      L4: {enum: [affine, similarity], default: affine}
      L5: {enum: [affine, similarity], default: affine}
      sacrum: {enum: [affine, similarity], default: similarity}
      pelvis: {enum: [affine, similarity], default: affine}
      humerus_r: {enum: [affine, similarity], default: similarity}
      humerus_l: {enum: [affine, similarity], default: similarity}
    default: {}
