$schema: "https://json-schema.org/draft/2020-12/schema"
title: dataset.yaml of a dataset folder (docs/conventions.md)
# Unknown keys are errors (a misspelt `turntabel:` is not ignored). Ids end with (?![\s\S]), the
# end of the text: a "$" would also match before a final newline.
type: object
additionalProperties: false
required: [name, views]
properties:
  name: {type: string, minLength: 1}
  kind: {enum: [synthetic, captured]}
  views:
    type: array
    minItems: 1
    items: {type: string, pattern: "^[A-Za-z0-9_-]+(?![\\s\\S])", description: "letters, digits, '_' and '-'"}
    uniqueItems: true
  notes: {type: string}
  turntable:
    type: object
    additionalProperties: false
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
