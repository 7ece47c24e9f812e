"""What the two batch recorders (a live run, :mod:`~cmacf_viz.record.batch`, and stored results,
:mod:`~cmacf_viz.record.from_results`) do alike per sample: the progress bar and a sample that
fails to load, noted and skipped so the run goes on."""

from __future__ import annotations

from typing import Any

from cmacf_viz.data.sample import DataError, Sample


def record_bar(total: int, progress: bool) -> Any:
    """The ``record`` progress bar, or None when not shown (tqdm is imported only then)."""
    if not progress:
        return None
    from tqdm.auto import tqdm

    return tqdm(total=total, desc="record", unit="sample", dynamic_ncols=True)


def load_or_skip(dataset: Any, index: int, rec: Any, skipped: list[dict[str, Any]]) -> Sample | None:
    """Sample ``index``, or None after noting in ``skipped`` and the recording why it did not load."""
    try:
        return dataset.load(index)
    except DataError as e:
        skipped.append({"index": index, "error": str(e)})
        rec.log_text(f"sample {index} skipped: {e}")
        return None
