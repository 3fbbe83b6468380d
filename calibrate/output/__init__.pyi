"""What a calibration gives the user: the summary, the report and its figures, the
comparison of calibrations, the recording plan."""

from calibrate.output.compare import (
    LIMIT_SE,
    CompareError,
    History,
    JointChange,
    OffsetChange,
    compare_calibrations,
    drift_figure,
    history_table,
    joint_change,
    offset_changes,
)
from calibrate.output.report import (
    Report,
    ReportAnalysis,
    ReportOptions,
    report_analysis,
    report_markdown,
    write_report,
)
from calibrate.output.report_figures import FigureData, build_figures, camera_figures
from calibrate.output.summary import (
    camera_table,
    joint_and_alone_lines,
    offset_labels,
    offset_rows,
    summary_table,
    table_value,
)

__all__ = [
    "LIMIT_SE",
    "CompareError",
    "FigureData",
    "History",
    "JointChange",
    "OffsetChange",
    "Report",
    "ReportAnalysis",
    "ReportOptions",
    "build_figures",
    "camera_figures",
    "camera_table",
    "compare_calibrations",
    "drift_figure",
    "history_table",
    "joint_and_alone_lines",
    "joint_change",
    "offset_changes",
    "offset_labels",
    "offset_rows",
    "report_analysis",
    "report_markdown",
    "summary_table",
    "table_value",
    "write_report",
]
