"""Checks of user-given values shared by the core: an error that names the value and what is wrong."""
import math

import yaml


def positive(name, value, error=ValueError) -> float:
    """value as a float, or error(...) when it is not a positive finite number (a bool is not one)."""
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value) or value <= 0:
        raise error(f'{name}: expected a positive number, got {value!r}')
    return float(value)


def non_negative(name, value, error=ValueError) -> float:
    """value as a float, or error(...) when it is not a non-negative finite number (a bool is not one)."""
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value) or value < 0:
        raise error(f'{name} must be a non-negative finite number, got {value!r}')
    return float(value)


def read_yaml(path, what, error=ValueError):
    """The YAML document in file `path` (None when empty); error(...) naming the file when it cannot be
    read or parsed.  what: what the file is ('map', 'config'), for the message."""
    try:
        with open(path) as fh:
            return yaml.safe_load(fh)
    except OSError as e:
        raise error(f'{path}: cannot read {what}: {e.strerror}') from None
    except yaml.YAMLError as e:
        raise error(f'{path}: not valid YAML: {e}') from None
