# Shared helpers: config validation, project paths and stage bookkeeping. Included first by the Snakefile.
# Outputs (results/, resources/, logs/, benchmarks/) are relative to the working directory (the
# repository, or the folder given by --directory, e.g. .test); the project's own files are found
# from the repository root, so a run in another working directory reads the same data tables.
from pathlib import Path

from preprocessing.core.configuration import validate_config

PROJECT = Path(workflow.basedir)
SCHEMAS = PROJECT / "workflow" / "schemas"
# errors name the configuration file(s) in use (config/config.yaml, or --configfile)
validate_config(config, SCHEMAS, source=", ".join(str(f) for f in workflow.configfiles) or "config/config.yaml")


def project_path(path):
    """A path of the project configuration or data, relative paths taken from the repository root."""
    p = Path(path)
    return str(p if p.is_absolute() else PROJECT / p)


# Project data tables (data/), declared as inputs of the rules that read them.
DATA = {
    "manifest": project_path("data/reference_manifest.csv"),
    "reference_bodies": project_path("data/christophy_reference_bodies.csv"),
    "auxiliary": project_path("data/auxiliary_bodies.csv"),
    "transversus": project_path("data/transversus_abdominis.csv"),
    "sarcomere": project_path("data/muscle_sarcomere_lengths.csv"),
    "body_masses": project_path("data/body_masses.csv"),
    "invivo": project_path("data/invivo_reference.csv"),
    "invivo_gaps": project_path("data/invivo_gaps.csv"),
}

# The record written by the reference-data rule; every stage that reads input files depends on it.
REFERENCE_RECORD = "resources/reference_data.json"


# Stages whose outputs the PDF report collects: report section -> the rules that produce it
# (aggregate rules contribute their inputs, ordinary rules their outputs).
REPORT_STAGES = {
    "inventory": ("inventory", "skeleton_views"),
    "passive_validation": ("passive_validation",),
    "spinebench": ("spinebench",),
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
