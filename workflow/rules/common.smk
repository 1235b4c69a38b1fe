# Shared helpers: config validation and stage bookkeeping. Included first by the Snakefile.
from pathlib import Path

from preprocessing.core.configuration import validate_config

SCHEMAS = Path(workflow.basedir) / "workflow" / "schemas"
validate_config(config, SCHEMAS)

# The record written by the reference-data rule; every stage that reads input files depends on it.
REFERENCE_RECORD = "resources/reference_data.json"


# Stages whose outputs the PDF report collects: report section -> the rules that produce it
# (aggregate rules contribute their inputs, ordinary rules their outputs).
REPORT_STAGES = {
    "inventory": ("inventory", "skeleton_views"),
    "passive_validation": ("passive_validation",),
    "registration": ("registration",),
    "abdominal": ("abdominal",),
}


def report_stage_inputs(wildcards):
    """Files of every implemented stage, keyed by report section."""
    files = {}
    for section, rule_names in REPORT_STAGES.items():
        for name in rule_names:
            try:
                rule_ = getattr(rules, name)
            except Exception:  # Snakemake raises WorkflowError for an undefined rule
                continue
            files.setdefault(section, []).extend(list(rule_.output) or list(rule_.input))
    return files
