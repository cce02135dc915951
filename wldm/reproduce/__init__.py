"""``wldm reproduce``: the paper's tables, each row trained per seed and evaluated, with a report and a
results JSON. :func:`reproduce` runs a table; ``--estimate`` (:func:`~wldm.reproduce.estimate.estimate`)
projects its wall time; ``--status`` (:func:`table_status`) says where it stands.

Modules: ``specs`` (what a table's rows are), ``rows`` (one row for one seed), ``pool`` (rows at once in
workers), ``status`` (progress and wall time), ``report`` (the table and its JSON), ``table`` (the
command), ``estimate`` (projected wall time)."""

from wldm.reproduce.pool import run_rows, shared_threads
from wldm.reproduce.rows import RowResult, run_row
from wldm.reproduce.specs import BINS, experiment_of, row_config, run_name, table_entries
from wldm.reproduce.status import CommandClock, status_line, table_status
from wldm.reproduce.table import main, reproduce

__all__ = ["BINS", "experiment_of", "CommandClock", "RowResult", "main", "reproduce", "row_config", "run_name",
           "run_row", "run_rows", "shared_threads", "status_line", "table_entries", "table_status"]
