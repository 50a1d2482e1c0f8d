# avatar_steps: automatic 3D avatars from calibrated still images (Villa-Uriol et al.).
from snakemake.utils import min_version, validate

min_version("9.0")


configfile: "config/config.yaml"


# One clear line for a bad config first (our validator: the schema, and unique dataset names,
# which common.smk keys its datasets by), exit status 2; then Snakemake's, which fills defaults.
import sys

from avatar_steps.errors import InputError
from avatar_steps.io import validate as check_config

try:
    # FILE: the config files merged, --configfile first (it overrides config/config.yaml).
    check_config(config, "config.schema.yaml", ", ".join(map(str, workflow.configfiles)) or "workflow config")
except InputError as e:
    print(f"error: {e}", file=sys.stderr)
    sys.exit(2)
validate(config, "workflow/schemas/config.schema.yaml")


report: "workflow/report/workflow.rst"


include: "workflow/rules/common.smk"
include: "workflow/rules/datasets.smk"
include: "workflow/rules/check.smk"
include: "workflow/rules/hull.smk"
include: "workflow/rules/pose.smk"
include: "workflow/rules/reference.smk"
include: "workflow/rules/reshape.smk"
include: "workflow/rules/color.smk"
include: "workflow/rules/evaluate.smk"
include: "workflow/rules/report.smk"


if config.get("fuse", False):

    include: "workflow/rules/fused.smk"


rule all:
    input:
        all_targets(),
