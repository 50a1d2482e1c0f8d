$schema: "https://json-schema.org/draft/2020-12/schema"
title: cameras.json (docs/conventions.md)
# Unknown keys are errors, in the file and in each camera. Ids end with (?![\s\S]), the end of
# the text: a "$" would also match before a final newline.
type: object
additionalProperties: false
required: [views]
properties:
  views:
    type: array
    minItems: 1
    items:
      type: object
      additionalProperties: false
      required: [id, width, height, K, R, t]
      properties:
        id: {type: string, pattern: "^[A-Za-z0-9_-]+(?![\\s\\S])", description: "letters, digits, '_' and '-'"}
        width: {type: integer, minimum: 1, maximum: 16384}
        height: {type: integer, minimum: 1, maximum: 16384}
        K: {$ref: "#/$defs/mat3"}
        R: {$ref: "#/$defs/mat3"}
        t:
          type: array
          items: {type: number}
          minItems: 3
          maxItems: 3
        dist:
          type: array
          items: {type: number}
          minItems: 4
          maxItems: 5
$defs:
  mat3:
    type: array
    minItems: 3
    maxItems: 3
    items:
      type: array
      minItems: 3
      maxItems: 3
      items: {type: number}
