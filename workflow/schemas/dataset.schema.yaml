$schema: "https://json-schema.org/draft/2020-12/schema"
title: dataset.yaml of a dataset folder (docs/conventions.md)
type: object
required: [name, views]
properties:
  name: {type: string, minLength: 1}
  kind: {enum: [synthetic, captured]}
  views:
    type: array
    minItems: 1
    items: {type: string, pattern: "^[A-Za-z0-9_-]+$"}
    uniqueItems: true
  notes: {type: string}
  turntable:
    type: object
    required: [distance_m, camera_height_m, subject_height_m, angles_deg]
    properties:
      distance_m: {type: number, exclusiveMinimum: 0}
      camera_height_m: {type: number}
      subject_height_m: {type: number, exclusiveMinimum: 0}
      angles_deg: {type: array, items: {type: number}}
      focal_px: {type: number, exclusiveMinimum: 0}
      fov_deg: {type: number, exclusiveMinimum: 0, exclusiveMaximum: 180}
      image_size:
        type: array
        items: {type: integer, minimum: 1}
        minItems: 2
        maxItems: 2
