$schema: "https://json-schema.org/draft/2020-12/schema"
title: synthetic dataset spec (datasets_synthetic/NAME.yaml)
type: object
additionalProperties: false
required: [name, cameras, image]
$defs:
  rgb:
    type: array
    items: {type: number, minimum: 0, maximum: 255}
    minItems: 3
    maxItems: 3
  unit: {type: number, minimum: 0, maximum: 1}
  thickness: {type: number, minimum: 0.002, maximum: 0.1, description: "metres off the body"}
  sleeves: {enum: [none, short, long], description: "none, to the middle of the upper arm, to the wrist"}
  hem_height: {type: number, minimum: 0.05, maximum: 1.2, description: "the hem's height above the floor, metres"}
  garment:
    type: object
    description: >
      a garment as geometry over the body (docs/method.md, "Clothed subjects"): its kind, its own
      colour (RGB 0..255) and texture amplitude (as the subject's), and the kind's parameters
    required: [kind]
    properties:
      kind: {enum: [jacket, shirt, trousers, skirt, dress, hair, shoes]}
    allOf:
      - if: {properties: {kind: {enum: [jacket, shirt]}}}
        then:
          additionalProperties: false
          properties:
            kind: true
            color: {$ref: "#/$defs/rgb"}
            texture: {$ref: "#/$defs/unit"}
            thickness_m: {$ref: "#/$defs/thickness"}
            sleeves: {$ref: "#/$defs/sleeves"}
            hem_m: {type: number, minimum: -0.3, maximum: 0.6, description: "how far below the crotch the hem reaches (negative: above it), metres"}
      - if: {properties: {kind: {const: trousers}}}
        then:
          additionalProperties: false
          properties:
            kind: true
            color: {$ref: "#/$defs/rgb"}
            texture: {$ref: "#/$defs/unit"}
            thickness_m: {$ref: "#/$defs/thickness"}
            flare_m: {type: number, minimum: 0, maximum: 0.1, description: "extra at the ankles, growing linearly from the knee down"}
      - if: {properties: {kind: {const: skirt}}}
        then:
          additionalProperties: false
          properties:
            kind: true
            color: {$ref: "#/$defs/rgb"}
            texture: {$ref: "#/$defs/unit"}
            thickness_m: {$ref: "#/$defs/thickness"}
            hem_height_m: {$ref: "#/$defs/hem_height"}
      - if: {properties: {kind: {const: dress}}}
        then:
          additionalProperties: false
          properties:
            kind: true
            color: {$ref: "#/$defs/rgb"}
            texture: {$ref: "#/$defs/unit"}
            thickness_m: {$ref: "#/$defs/thickness"}
            hem_height_m: {$ref: "#/$defs/hem_height"}
            sleeves: {$ref: "#/$defs/sleeves"}
      - if: {properties: {kind: {const: shoes}}}
        then:
          additionalProperties: false
          properties:
            kind: true
            color: {$ref: "#/$defs/rgb"}
            texture: {$ref: "#/$defs/unit"}
            thickness_m: {$ref: "#/$defs/thickness"}
      - if: {properties: {kind: {const: hair}}}
        then:
          additionalProperties: false
          properties:
            kind: true
            color: {$ref: "#/$defs/rgb"}
            texture: {$ref: "#/$defs/unit"}
            cap_m: {$ref: "#/$defs/thickness"}
            ears: {enum: [free, covered], description: "the hairline above the ears, or below them (a bob)"}
            long_m: {type: number, minimum: 0, maximum: 0.6, description: "hair hanging behind the head and neck to this far below the skull base, metres"}
            bun:
              type: object
              additionalProperties: false
              required: [radius_m]
              properties:
                radius_m: {type: number, minimum: 0.02, maximum: 0.12}
            ponytail:
              type: object
              additionalProperties: false
              required: [length_m]
              properties:
                length_m: {type: number, minimum: 0.05, maximum: 0.6}
                radius_m: {type: number, minimum: 0.01, maximum: 0.08}
properties:
  name: {type: string, pattern: "^[A-Za-z0-9_-]+(?![\\s\\S])", description: "letters, digits, '_' and '-'"}
  description: {type: string}
  seed: {type: integer, minimum: 0}
  subject:
    type: object
    additionalProperties: false
    properties:
      shape:
        type: object
        additionalProperties: false
        description: Anny phenotype, each 0..1 (0.5 by default)
        properties:
          gender: {$ref: "#/$defs/unit"}
          age: {$ref: "#/$defs/unit"}
          muscle: {$ref: "#/$defs/unit"}
          weight: {$ref: "#/$defs/unit"}
          height: {$ref: "#/$defs/unit"}
          proportions: {$ref: "#/$defs/unit"}
      pose:
        type: object
        description: MakeHuman bone name -> rotation vector in degrees, world axes (Y up, subject facing +Z), parents first
        additionalProperties:
          type: array
          items: {type: number}
          minItems: 3
          maxItems: 3
      yaw_deg: {type: number}
      clothing:
        type: object
        description: RGB 0..255 per group (skin, top, bottom, shoes) or per body part
        additionalProperties: false
        patternProperties:
          "^(skin|top|bottom|shoes|head|neck|torso|[lr]_(upperarm|forearm|hand|thigh|shin|foot))(?![\\s\\S])": {$ref: "#/$defs/rgb"}
      texture: {type: number, minimum: 0, maximum: 1}
      patterns:
        type: array
        description: fine prints on the subject (avatar_steps/patterns.py), at most one of each
        uniqueItems: true
        items: {enum: [stripes, checks, logo, face]}
      garments:
        type: array
        description: clothes and hair as geometry over the body, at most one of each kind
        maxItems: 7
        items: {$ref: "#/$defs/garment"}
  cameras:
    type: object
    additionalProperties: false
    required: [distance_m, height_m, focal_px]
    properties:
      count: {type: integer, minimum: 1, maximum: 64}
      start_deg: {type: number}
      angles_deg:
        type: array
        items: {type: number}
        minItems: 1
      distance_m: {type: number, exclusiveMinimum: 0}
      height_m: {type: number}
      target_height_m: {type: number}
      focal_px: {type: number, exclusiveMinimum: 0}
      principal_point:
        type: array
        items: {type: number}
        minItems: 2
        maxItems: 2
    oneOf:
      - required: [count]
      - required: [angles_deg]
  image:
    type: object
    additionalProperties: false
    required: [width, height]
    properties:
      width: {type: integer, minimum: 16, maximum: 4096}
      height: {type: integer, minimum: 16, maximum: 4096}
  background:
    type: object
    additionalProperties: false
    properties:
      kind: {enum: [uniform, gradient, texture, clutter]}
      floor: {$ref: "#/$defs/rgb"}
      objects: {type: integer, minimum: 0, maximum: 100}
      color: {$ref: "#/$defs/rgb"}
      color2: {$ref: "#/$defs/rgb"}
  noise:
    type: object
    additionalProperties: false
    properties:
      sigma: {type: number, minimum: 0, maximum: 50}
  capture:
    type: object
    description: render what a turntable capture gives (docs/conventions.md's turntable block, no cameras.json)
    additionalProperties: false
    properties:
      jitter:
        type: object
        additionalProperties: false
        properties:
          distance_m: {type: number, minimum: 0}
          height_m: {type: number, minimum: 0}
          angle_deg: {type: number, minimum: 0}
          focal: {type: number, minimum: 0}
      exposure: {type: number, exclusiveMinimum: 0}
      shadow: {type: number, minimum: 0, maximum: 1}
      shadow_blur_px: {type: number, exclusiveMinimum: 0}
      jpeg_quality: {type: integer, minimum: 0, maximum: 100}
      report_focal: {type: boolean}
  lighting:
    type: object
    additionalProperties: false
    properties:
      direction:
        type: array
        items: {type: number}
        minItems: 3
        maxItems: 3
      ambient: {$ref: "#/$defs/unit"}
