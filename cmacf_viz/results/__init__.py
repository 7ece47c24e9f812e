"""Evaluation results as data: the per-sample Parquet table + summary.json (schema, writer,
reader). Pure pyarrow + numpy so the viewer can open results without torch."""

from cmacf_viz.results.reader import Results, read_results, read_table
from cmacf_viz.results.schema import (
    GRASP_FIELDS,
    PASS_COLUMNS,
    PASS_THRESHOLDS,
    PER_SAMPLE,
    REASONS,
    SCHEMA,
    SUMMARY,
    file_hash,
    ids_hash,
    untrained_hash,
)
from cmacf_viz.results.writer import (
    ResultsError,
    concat_tables,
    duplicate_keys,
    rows_table,
    sort_table,
    top_k_structs,
    write_summary,
    write_table,
)

__all__ = ["GRASP_FIELDS", "PASS_COLUMNS", "PASS_THRESHOLDS", "PER_SAMPLE", "REASONS", "SCHEMA",
           "SUMMARY", "Results", "ResultsError", "concat_tables", "duplicate_keys", "file_hash",
           "ids_hash", "read_results", "read_table", "rows_table", "sort_table", "top_k_structs",
           "untrained_hash", "write_summary", "write_table"]
