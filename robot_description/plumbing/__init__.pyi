"""Shared plumbing of every ipmcal package: the error base class, atomic file output,
text and YAML read safely, numbers in files and messages."""

from robot_description.plumbing.errors import IpmcalError, close_names
from robot_description.plumbing.files import (
    OutputError,
    atomic_path,
    atomic_write_bytes,
    atomic_write_text,
    current_umask,
    output_error,
    output_folder,
    refuse_inputs,
    same_file,
)
from robot_description.plumbing.progress import Progress
from robot_description.plumbing.safe_yaml import parse_yaml, read_yaml, yaml_error_message
from robot_description.plumbing.signals import deferred_signals
from robot_description.plumbing.text import TextDecodeError, decode_text, read_text
from robot_description.plumbing.values import finite_number, shown_value, yaml_number

__all__ = [
    "IpmcalError",
    "OutputError",
    "Progress",
    "TextDecodeError",
    "atomic_path",
    "atomic_write_bytes",
    "atomic_write_text",
    "close_names",
    "current_umask",
    "decode_text",
    "deferred_signals",
    "finite_number",
    "output_error",
    "output_folder",
    "parse_yaml",
    "read_text",
    "read_yaml",
    "refuse_inputs",
    "same_file",
    "shown_value",
    "yaml_error_message",
    "yaml_number",
]
