"""avatar_steps: automatic 3D avatars from a few calibrated still images.

A reproduction, and extension, of Villa-Uriol, Sainz, Kuester and Bagherzadeh,
"Automatic Creation of Three-Dimensional Avatars". One module per stage of the
paper; each stage is a pure function on arrays and small dataclasses, with file
reading and writing kept in :mod:`avatar_steps.io` and :mod:`avatar_steps.cli`.
"""

__version__ = "0.1.0"
