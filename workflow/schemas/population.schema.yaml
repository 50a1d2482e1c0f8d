$schema: "https://json-schema.org/draft/2020-12/schema"
title: population spec (datasets_synthetic/population.yaml)
description: >
  A population of synthetic subjects drawn from a seed. Each member is a synthetic spec
  (synthetic.schema.yaml) made of `base`, with its phenotype, pose and clothing drawn from
  `ranges` and, for some, garments from `outfits`; the member's spec is validated against
  synthetic.schema.yaml in turn.
type: object
additionalProperties: false
required: [population]
$defs:
  range:
    type: array
    items: {type: number}
    minItems: 2
    maxItems: 2
  unit_range:
    type: array
    items: {type: number, minimum: 0, maximum: 1}
    minItems: 2
    maxItems: 2
  rgb:
    type: array
    items: {type: number, minimum: 0, maximum: 255}
    minItems: 3
    maxItems: 3
  garment_draw:
    type: object
    description: >
      a garment of synthetic.schema.yaml's (kind, color, texture, the kind's parameters) whose
      numbers may be [lo, hi] ranges, whose colour may be a pair of RGB (lowest, highest), whose
      words may be lists to choose from; `probability` (0..1, default 1) that a member wears it
    required: [kind]
    properties:
      kind: {enum: [jacket, shirt, trousers, skirt, dress, hair, shoes]}
      probability: {type: number, minimum: 0, maximum: 1}
properties:
  description: {type: string}
  population:
    type: object
    additionalProperties: false
    properties:
      name: {type: string, pattern: "^[A-Za-z0-9_-]+(?![\\s\\S])", description: "letters, digits, '_' and '-'"}
      count: {type: integer, minimum: 1, maximum: 10000}
      seed: {type: integer, minimum: 0}
      split:
        enum: [parity, none]
        description: >
          the fixed rule that splits the members into a calibration half (thresholds may be set
          on it) and an evaluation half (reported only): parity (the default) puts even members
          in calibration and odd ones in evaluation; none puts every member in evaluation
      outfits:
        type: object
        additionalProperties: false
        description: >
          garments for some members, drawn from each member's own stream ([seed, member, 7]), so
          that a member drawn without garments is the member it was without this block
        properties:
          clothed: {type: number, minimum: 0, maximum: 1, description: "the share of members clothed (0.5 by default)"}
          choices:
            type: array
            description: the outfits; a clothed member wears one, drawn uniformly
            items:
              type: array
              maxItems: 7
              items: {$ref: "#/$defs/garment_draw"}
      base:
        type: object
        description: the spec every member starts from (everything of a synthetic spec but its name)
      ranges:
        type: object
        additionalProperties: false
        properties:
          shape:
            type: object
            additionalProperties: false
            properties:
              gender: {$ref: "#/$defs/unit_range"}
              age: {$ref: "#/$defs/unit_range"}
              muscle: {$ref: "#/$defs/unit_range"}
              weight: {$ref: "#/$defs/unit_range"}
              height: {$ref: "#/$defs/unit_range"}
              proportions: {$ref: "#/$defs/unit_range"}
          arm_abduction_deg: {$ref: "#/$defs/range", description: "each upper arm out (+) or in (-) from the rest A-pose, degrees, drawn per arm"}
          elbow_deg: {$ref: "#/$defs/range", description: "each elbow's bend, degrees"}
          elbow_forward: {type: number, minimum: 0, maximum: 1, description: "the probability that an elbow bends forwards rather than in the frontal plane"}
          hands_on_hips: {type: number, minimum: 0, maximum: 1, description: "the probability of both hands on the hips"}
          leg_abduction_deg: {$ref: "#/$defs/range"}
          leg_swing_deg: {$ref: "#/$defs/range", description: "one leg (left or right) forwards (+) or back (-), degrees"}
          knee_deg: {$ref: "#/$defs/range", description: "that leg's knee bend, degrees"}
          torso_turn_deg: {$ref: "#/$defs/range", description: "the torso turned about the spine over the hips, degrees"}
          torso_lean_deg: {$ref: "#/$defs/range", description: "the torso leant in a direction drawn uniformly, degrees"}
          yaw_deg: {$ref: "#/$defs/range"}
          cameras:
            type: object
            additionalProperties: false
            description: the ring of cameras; its distance follows the focal length and the image height
            properties:
              azimuth_jitter_deg: {type: number, minimum: 0, maximum: 45}
              height_m: {$ref: "#/$defs/range"}
              focal_px: {$ref: "#/$defs/range"}
          image:
            type: object
            additionalProperties: false
            properties:
              sizes:
                type: array
                minItems: 1
                items: {type: array, items: {type: integer, minimum: 64, maximum: 4096}, minItems: 2, maxItems: 2}
          clothing:
            type: object
            description: per group or body part, the lowest and the highest RGB
            additionalProperties: false
            patternProperties:
              "^(skin|top|bottom|shoes|head|neck|torso|[lr]_(upperarm|forearm|hand|thigh|shin|foot))(?![\\s\\S])":
                type: array
                items: {$ref: "#/$defs/rgb"}
                minItems: 2
                maxItems: 2
