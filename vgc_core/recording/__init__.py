"""Recording trials to MCAP and reading them back (format: docs/recording-format.md).

``TrialRecorder`` writes a running trial from its own thread; ``Recording`` opens any
file (complete or cut short), ``list_recordings`` summarises a folder, ``recover``
rewrites a damaged file, ``compare_recordings`` and ``comparison_figure`` give the
paper-style comparison of two trials.
"""

from .compare import (
    Comparison,
    TrialStats,
    compare_recordings,
    compare_series,
    comparison_figure,
    series_from_columns,
    trial_series,
)
from .format import FORMAT_NAME, FORMAT_VERSION, TOPIC_ARM, TOPIC_LOG, TOPIC_PATH, TOPIC_STATE
from .names import create_recording_file, resolve_recording
from .reader import Recording, RecordingSummary, list_recordings, recover
from .writer import TrialRecorder

__all__ = [
    "Comparison", "FORMAT_NAME", "FORMAT_VERSION", "Recording", "RecordingSummary",
    "TOPIC_ARM", "TOPIC_LOG", "TOPIC_PATH", "TOPIC_STATE", "TrialRecorder",
    "TrialStats", "compare_recordings", "compare_series", "comparison_figure", "create_recording_file",
    "list_recordings", "recover", "resolve_recording", "series_from_columns", "trial_series",
]  # fmt: skip
