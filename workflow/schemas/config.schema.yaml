$schema: "https://json-schema.org/draft/2020-12/schema"
title: workflow config (config/*.yaml)
type: object
additionalProperties: false
required: [datasets, views, resolutions]
properties:
  datasets:
    type: array
    minItems: 1
    items:
      type: object
      additionalProperties: false
      required: [name]
      properties:
        name: {type: string, pattern: "^[A-Za-z0-9_-]+(?![\\s\\S])", description: "letters, digits, '_' and '-'"}
        spec: {type: string, description: a synthetic spec (datasets_synthetic/NAME.yaml)}
        path: {type: string, description: a dataset folder}
        views:
          description: this dataset's view counts (instead of the global list)
          type: array
          minItems: 1
          items: {type: integer, minimum: 1, maximum: 256}
        resolutions:
          description: this dataset's resolutions (instead of the global list)
          type: array
          minItems: 1
          items: {type: integer, minimum: 8, maximum: 1024}
        member:
          description: the subject of a population spec to render
          type: integer
          minimum: 0
        margin_px:
          description: grow the silhouettes by this many pixels before carving (rough calibrations)
          type: integer
          minimum: 0
          maximum: 20
      oneOf:
        - required: [spec]
        - required: [path]
  views:
    type: array
    minItems: 1
    items: {type: integer, minimum: 1, maximum: 256}
  resolutions:
    type: array
    minItems: 1
    items: {type: integer, minimum: 8, maximum: 1024}
  hull:
    type: object
    additionalProperties: false
    default: {}
    properties:
      backend: {enum: [octree, cpu, gl], default: octree}
      conservative: {type: boolean, default: false}
      margin_px: {type: integer, minimum: 0, maximum: 20, default: 0}
  segment:
    type: object
    additionalProperties: false
    default: {}
    properties:
      threshold: {type: number, exclusiveMinimum: 0, default: 12.0}
  reference:
    type: object
    additionalProperties: false
    default: {}
    properties:
      shape:
        description: Anny phenotype of the reference (gender, age, muscle, weight, height, proportions)
        type: [array, "null"]
        items: {type: number, minimum: 0, maximum: 1}
        minItems: 6
        maxItems: 6
      faces:
        description: decimate the reference to about this many triangles (the paper's Hiro had 8554)
        type: [integer, "null"]
        minimum: 500
  reshape:
    type: object
    additionalProperties: false
    default: {}
    properties:
      method:
        description: the avatar's shape (avatar.ply) by the body model fitted to the silhouettes (fit) or the paper's 2D mapping (paper); both are written
        enum: [fit, paper]
        default: fit
  figures:
    description: make each run's figures (pose, reference, avatar, animation); false for large sweeps
    type: boolean
    default: true
  fuse:
    description: run each run's stages after the silhouettes as one job (one process); a sweep's throughput, not the caching of single stages
    type: boolean
    default: false
  keep_failed:
    description: keep going past a run a stage refuses, recording it (sweeps)
    type: boolean
    default: false
  results: {type: string, default: results}
