"""The campaign folder: where each stage reads its input and writes its artifact (docs/design.md §2)."""

from __future__ import annotations

from pathlib import Path

SAMPLES = "samples.parquet"
INGEST_REPORT = "ingest.json"
GRID_DIR = "grid"
TRAIN_DIR = "train"
SWEEP_DIR = "sweep"
PLAN_DIR = "plan"
REPORT_DIR = "report"
REPORT_HTML = "index.html"  # the page in REPORT_DIR
#: The page across the sites of one run, beside their campaign folders.
INDEX_HTML = "index.html"

#: The bundled synthetic sample campaign, next to the package in a source checkout.
DATASETS_DIR = Path(__file__).resolve().parent.parent / "datasets"
SAMPLE_CAMPAIGN_DIR = DATASETS_DIR / "sample-campaign"
