"""One small checker for every config dataclass, and the one rule of a run's state.

Each config dataclass (scenario, controller, sensors, wind, ...) has a method
`check(self, c: Checker, ...)` beside its definition that states its own rules with the
checker's verbs; a nested config is checked with `c.at("name")`. Every failure is one line,
`SOURCE: field 'a.b.c' MESSAGE`, raised as `ConfigError`.

`divergence_reason` is the rule by which a simulated state is a divergence (scenario field
`divergence_velocity`), for every place that tests it: the run's watch (`simulate.advance`) and
the sampled controller that tests the samples for it (`PflController(divergence_velocity=)`).
"""

import math

import numpy as np


class ConfigError(ValueError):
    """A config file or value that cannot be used; the message names the file and field."""


# The historical name of the same error (scenario files were the first configs).
ScenarioError = ConfigError


def divergence_reason(x, t: float, v_max: float, n: int) -> str:
    """Why the state x = (q, v) (n positions, then the joint speeds) at time t is a divergence:
    not finite, or a joint speed beyond +-v_max [rad/s] (`divergence_velocity`); "" if it is none."""
    values = x.tolist()
    if not math.isfinite(sum(values)):  # a sum of finite states this large is a divergence too
        return f"state not finite at t = {t:.4f} s"
    speed = max(map(abs, values[n:]))
    if speed > v_max:
        return f"joint speed {speed:.3g} rad/s above divergence_velocity = {v_max:g} rad/s at t = {t:.4f} s"
    return ""


def _is_number(value) -> bool:
    return isinstance(value, (int, float, np.floating, np.integer)) and not isinstance(value, bool)


class Checker:
    """The rules of config fields, each raising `ConfigError` with the field's path."""

    def __init__(self, source: str = "scenario", prefix: str = ""):
        self.source = source
        self._prefix = prefix

    def at(self, name: str) -> "Checker":
        """A checker for the nested config `name` (its fields are named `name.field`)."""
        return Checker(self.source, self.path(name))

    def path(self, name: str) -> str:
        if not name:
            return self._prefix
        if name.startswith("["):
            return f"{self._prefix}{name}"
        return f"{self._prefix}.{name}" if self._prefix else name

    def fail(self, name: str, message: str):
        raise ConfigError(f"{self.source}: field {self.path(name)!r} {message}")

    # Scalars.
    def number(self, name, value, *, low=None, high=None, low_open=False, unit=""):
        """A finite number within [low, high] (or (low, high] with low_open)."""
        if not (_is_number(value) and math.isfinite(value)):
            kind = "a positive finite number" if low == 0 and low_open else "a finite number"
            self.fail(name, f"must be {kind}, got {value!r}")
        if low is not None and (value <= low if low_open else value < low):
            if low == 0:
                bound = "a positive finite number" if low_open else "zero or positive"
            else:
                bound = f"greater than {low:g}{unit}" if low_open else f"at least {low:g}{unit}"
            self.fail(name, f"must be {bound}, got {value!r}")
        if high is not None and value > high:
            self.fail(name, f"must be at most {high:g}{unit}, got {value!r}")

    def positive(self, name, value, *, high=None, unit=""):
        self.number(name, value, low=0.0, low_open=True, high=high, unit=unit)

    def nonnegative(self, name, value, *, high=None, unit=""):
        self.number(name, value, low=0.0, high=high, unit=unit)

    def integer(self, name, value, *, low=None, high=None):
        if not (isinstance(value, (int, np.integer)) and not isinstance(value, bool)):
            self.fail(name, f"must be an integer, got {value!r}")
        if (low is not None and value < low) or (high is not None and value > high):
            span = f"from {low} to {high}" if high is not None else f"at least {low}"
            self.fail(name, f"must be an integer {span}, got {value}")

    def choice(self, name, value, allowed):
        if value not in allowed:
            self.fail(name, f"is {value!r}; allowed values: {', '.join(map(str, allowed))}")

    def require(self, name, condition: bool, message: str):
        if not condition:
            self.fail(name, message)

    # Vectors and matrices.
    def vector(self, name, values, length=None, *, low=None, high=None, low_open=False, what=""):
        """A list of finite numbers (None passes: unset), of `length` entries if given."""
        if values is None:
            return
        if length is not None and len(values) != length:
            self.fail(name, f"has {len(values)} entries; {what or 'it'} needs {length}")
        for x in values:
            if not (_is_number(x) and math.isfinite(x)):
                self.fail(name, f"has a non-finite entry {x!r}")
            if low is not None and (x <= low if low_open else x < low):
                self.fail(name, f"must be {'positive' if low == 0 and low_open else f'at least {low:g}'}, got {x!r}")
            if high is not None and x > high:
                self.fail(name, f"entries must be at most {high:g}, got {x!r}")

    def covariance(self, name, matrix, size: int):
        """A size x size symmetric positive-definite matrix (None passes: unset)."""
        if matrix is None:
            return
        if len(matrix) != size or any(len(row) != size for row in matrix):
            self.fail(name, f"must be a {size} x {size} matrix")
        M = np.asarray(matrix, dtype=float)
        if not np.isfinite(M).all():
            self.fail(name, "has a non-finite entry")
        if not np.allclose(M, M.T, rtol=1e-12, atol=1e-15):
            self.fail(name, "is not symmetric")
        try:
            np.linalg.cholesky(M)
        except np.linalg.LinAlgError:
            self.fail(name, f"is not positive definite (smallest eigenvalue {np.linalg.eigvalsh(M).min():.3g})")


# Loading a config file: one line for every way a file can be unusable.

MAX_CONFIG_BYTES = 1 << 20  # config files larger than 1 MiB are refused before parsing


def _strict_loader():
    import yaml

    class StrictLoader(yaml.SafeLoader):
        """PyYAML's safe loader, refusing a key given twice in one mapping."""

        def construct_mapping(self, node, deep=False):
            seen = set()
            for key_node, _ in node.value:
                key = self.construct_object(key_node, deep=deep)
                if key in seen:
                    raise yaml.constructor.ConstructorError(
                        None, None, f"field {key!r} is given twice", key_node.start_mark
                    )
                seen.add(key)
            return super().construct_mapping(node, deep=deep)

    return StrictLoader


def read_config_text(path, *, what: str = "config") -> str:
    """The text of a config file, or ConfigError in one line (missing, unreadable, too large,
    not UTF-8 text)."""
    from pathlib import Path

    path = Path(path)
    if not path.exists():
        raise ConfigError(f"{what} file {path} not found")
    if not path.is_file():
        raise ConfigError(f"{what} file {path} is not a regular file")
    try:
        size = path.stat().st_size
        if size > MAX_CONFIG_BYTES:
            raise ConfigError(f"{path}: {size} bytes; {what} files are limited to {MAX_CONFIG_BYTES} bytes")
        data = path.read_bytes()
    except OSError as e:
        raise ConfigError(f"{path}: cannot be read ({e.strerror or e})") from None
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as e:
        raise ConfigError(f"{path}: not UTF-8 text (byte {e.start}); {what} files are YAML text") from None
    if "\x00" in text:
        raise ConfigError(f"{path}: contains NUL bytes; {what} files are YAML text")
    return text


def parse_yaml_mapping(text: str, source: str):
    """The top-level mapping of a YAML text, refusing duplicate keys; ConfigError in one
    line naming `source`, the line and the column."""
    import yaml

    try:
        raw = yaml.load(text, Loader=_strict_loader())
    except yaml.MarkedYAMLError as e:
        mark = e.problem_mark or e.context_mark
        where = f":{mark.line + 1}:{mark.column + 1}" if mark is not None else ""
        problem = " ".join(str(e.problem or e.context or "syntax error").split())
        raise ConfigError(f"{source}{where}: not valid YAML: {problem}") from None
    except yaml.YAMLError as e:
        raise ConfigError(f"{source}: not valid YAML: {' '.join(str(e).split())}") from None
    except RecursionError:
        raise ConfigError(f"{source}: nested too deeply to be a config file") from None
    if raw is None:
        return {}
    if not isinstance(raw, dict):
        raise ConfigError(f"{source}: expected a mapping of fields at the top level, got {type(raw).__name__}")
    return raw


def _fields_of(schema):
    """Field name -> type of a dataclass or a Drake serializable struct, else None."""
    import dataclasses
    import typing

    if dataclasses.is_dataclass(schema):
        hints = typing.get_type_hints(schema)
        return {f.name: hints[f.name] for f in dataclasses.fields(schema)}
    if hasattr(schema, "__fields__") and isinstance(schema.__fields__, tuple):
        return {f.name: f.type for f in schema.__fields__}
    return None


_KIND_NAMES = {float: "a number", int: "an integer", bool: "true or false", str: "a string"}


def _kind_name(kind) -> str:
    import typing

    if typing.get_origin(kind) is list:
        (item,) = typing.get_args(kind)
        return f"a list of {_kind_name(item).removeprefix('a ').removeprefix('an ')}s"
    if _fields_of(kind) is not None:
        return "a mapping"
    return _KIND_NAMES.get(kind, str(kind))


def check_shape(raw, schema, c: Checker) -> None:
    """Unknown keys and values of the wrong kind, named by their field path (Drake's
    `yaml_load_typed` says less), before the typed load. Knows no domain rules: those are
    each config's own `check`."""

    fields = _fields_of(schema)
    for key, value in raw.items():
        if key not in fields:
            where = f" of {c.path('')!r}" if c.path("") else ""
            raise ConfigError(
                f"{c.source}: unknown field {c.path(str(key))!r}; allowed fields{where}: {', '.join(fields)}"
            )
        _check_value(value, fields[key], c, str(key))


def _check_value(value, kind, c: Checker, name: str) -> None:
    import typing

    args = typing.get_args(kind)
    if type(None) in args:
        if value is None:
            return
        (kind,) = [a for a in args if a is not type(None)]
    if _fields_of(kind) is not None:
        if not isinstance(value, dict):
            c.fail(name, f"must be a mapping of fields, got {value!r:.60}")
        check_shape(value, kind, c.at(name))
        return
    if typing.get_origin(kind) is list:
        if not isinstance(value, list):
            c.fail(name, f"must be {_kind_name(kind)}, got {value!r:.60}")
        (item,) = typing.get_args(kind)
        for i, v in enumerate(value):
            _check_value(v, item, c, f"{name}[{i}]")
        return
    if not _is_kind(value, kind):
        hint = (
            " (YAML reads yes/no/on/off as true/false: quote the word)"
            if kind is str and isinstance(value, bool)
            else ""
        )
        c.fail(name, f"must be {_kind_name(kind)}, got {value!r:.60}{hint}")


def _is_kind(value, kind) -> bool:
    if kind is float:
        if isinstance(value, str):  # YAML 1.1 reads 1e-4 (no dot) as a string; Drake parses it
            try:
                float(value)
            except ValueError:
                return False
            return True
        return isinstance(value, (int, float)) and not isinstance(value, bool)
    if kind is int:
        return isinstance(value, int) and not isinstance(value, bool)
    if kind in (bool, str):
        return isinstance(value, kind)
    return True


def load_config(path, schema, *, what: str = "config", text: str | None = None):
    """A `schema` dataclass from a YAML file with Drake's `yaml_load_typed`, after the checks
    above; the config's own `check` is the caller's (it may need context)."""
    from pydrake.common.yaml import yaml_load_typed

    source = str(path)
    text = read_config_text(path, what=what) if text is None else text
    raw = parse_yaml_mapping(text, source)
    check_shape(raw, schema, Checker(source))
    if not raw:
        return schema()
    try:
        return yaml_load_typed(schema=schema, data=text)
    except (RuntimeError, ValueError, TypeError, AssertionError, OverflowError) as e:
        raise ConfigError(f"{source}: {' '.join(str(e).split())}") from None
